"""Due dates, late penalties and extensions (grader/deadlines.py), in this process: the policy
at every step, the cut-off, an extension, a resubmission, missing and invalid times, and the
gradebook nbgrader's CSV export then reads (one small gradebook for the module)."""

from __future__ import annotations

import csv
import os
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from grader import deadlines
from grader.course import alembic_head_in_this_process, put_own_scripts_on_path

DUE = datetime(2027, 3, 1, 22, 59, tzinfo=UTC)
FILE = """
[policy]
step = "hour"
points_per_step = 2
cap = 6
cutoff_hours = 48

[assignments.a1]
due = 2027-03-01T23:59:00+01:00

[[extensions]]
student = "ext"
assignment = "a1"
days = 1
"""


@pytest.fixture(scope="module")
def course_deadlines(tmp_path_factory) -> deadlines.Deadlines:
    path = tmp_path_factory.mktemp("deadlines") / "deadlines.toml"
    path.write_text(FILE)
    return deadlines.load(path)


def submission(tmp_path: Path, student: str, when: datetime | str | None) -> Path:
    """A submitted folder with nbgrader's timestamp.txt (None: copied in by hand)."""
    folder = tmp_path / student / "a1"
    folder.mkdir(parents=True)
    (folder / "a1.ipynb").write_text("{}")
    if isinstance(when, datetime):
        # as nbgrader's exchange writes it
        text = when.astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S.%f %Z")
        (folder / deadlines.TIMESTAMP).write_text(text)
    elif isinstance(when, str):
        (folder / deadlines.TIMESTAMP).write_text(when)
    return folder


def late(course_deadlines, tmp_path, student, when, score=20.0) -> deadlines.Late:
    folder = submission(tmp_path, student, when)
    return deadlines.lateness(course_deadlines, "a1", student, folder, score)


def test_the_file_reads_as_written(course_deadlines) -> None:
    assert course_deadlines.due["a1"] == DUE  # 23:59 at +01:00
    assert course_deadlines.policy == deadlines.Policy("hour", 2.0, 6.0, 48.0, "latest")
    assert course_deadlines.due_of("a1", "ext") == DUE + timedelta(days=1)
    assert course_deadlines.due_of("a2", "x") is None


def test_on_time(course_deadlines, tmp_path) -> None:
    found = late(course_deadlines, tmp_path, "ontime", DUE - timedelta(minutes=1))
    assert (found.penalty, found.steps, found.words()) == (0.0, 0, "on time")
    exactly = late(course_deadlines, tmp_path, "exactly", DUE)
    assert exactly.penalty == 0.0


@pytest.mark.parametrize(
    ("after", "steps", "penalty"),
    [
        (timedelta(seconds=1), 1, 2.0),  # a started hour
        (timedelta(minutes=59), 1, 2.0),
        (timedelta(hours=1, seconds=1), 2, 4.0),
        (timedelta(hours=2, minutes=30), 3, 6.0),
        (timedelta(hours=10), 10, 6.0),  # capped at 6
        (timedelta(hours=48), 48, 6.0),  # at the cut-off, not past it
    ],
)
def test_late_within_each_step(course_deadlines, tmp_path, after, steps, penalty) -> None:
    found = late(course_deadlines, tmp_path, "late", DUE + after)
    assert found.steps == steps
    assert found.penalty == penalty
    assert found.seconds_late == after.total_seconds()
    assert not found.cut_off and found.words().endswith("late")


def test_the_penalty_never_exceeds_the_score(course_deadlines, tmp_path) -> None:
    found = late(course_deadlines, tmp_path, "low", DUE + timedelta(hours=3), score=1.5)
    assert found.penalty == 1.5


def test_past_the_cutoff_scores_zero(course_deadlines, tmp_path) -> None:
    found = late(course_deadlines, tmp_path, "gone", DUE + timedelta(hours=48, seconds=1))
    assert found.cut_off and found.penalty == 20.0
    assert "past the cut-off: 0 points" in found.words()
    assert found.words().startswith("2 d 0 min late")


def test_an_extension_moves_the_due_date(course_deadlines, tmp_path) -> None:
    found = late(course_deadlines, tmp_path, "ext", DUE + timedelta(hours=20))
    assert found.penalty == 0.0 and found.extension == timedelta(days=1)
    later = deadlines.lateness(
        course_deadlines,
        "a1",
        "ext",
        submission(tmp_path / "b", "ext", DUE + timedelta(hours=25)),
        20.0,
    )
    assert (later.steps, later.penalty) == (1, 2.0)


def test_a_resubmission_after_the_deadline_counts_and_is_late(course_deadlines, tmp_path) -> None:
    # on time first; collect then brings the newer submission, with its own timestamp.txt
    folder = submission(tmp_path, "again", DUE - timedelta(hours=2))
    assert deadlines.lateness(course_deadlines, "a1", "again", folder, 20.0).penalty == 0.0
    newer = DUE + timedelta(minutes=90)
    (folder / deadlines.TIMESTAMP).write_text(newer.strftime("%Y-%m-%d %H:%M:%S.%f UTC"))
    found = deadlines.lateness(course_deadlines, "a1", "again", folder, 20.0)
    assert (found.steps, found.penalty, found.submitted_at) == (2, 4.0, newer)


def test_a_submission_copied_by_hand_is_timed_by_its_files(course_deadlines, tmp_path) -> None:
    folder = submission(tmp_path, "byhand", None)
    when = (DUE + timedelta(hours=1, minutes=30)).timestamp()
    os.utime(folder / "a1.ipynb", (when, when))
    found = deadlines.lateness(course_deadlines, "a1", "byhand", folder, 20.0)
    assert found.source == "file time" and found.steps == 2 and found.penalty == 4.0
    assert found.warning.startswith("byhand: no timestamp.txt")


def test_an_invalid_timestamp_names_the_student(course_deadlines, tmp_path) -> None:
    found = late(course_deadlines, tmp_path, "broken", "next tuesday, maybe")
    assert found.error.startswith("broken: the submission time in")
    assert found.penalty == 0.0 and found.words() == found.error
    # the others are still timed
    assert late(course_deadlines, tmp_path, "fine", DUE + timedelta(minutes=5)).penalty == 2.0


def test_an_assignment_without_due_date_is_never_late(course_deadlines, tmp_path) -> None:
    folder = submission(tmp_path, "x", DUE + timedelta(days=30))
    found = deadlines.lateness(course_deadlines, "a2", "x", folder, 20.0)
    assert found.due is None and found.penalty == 0.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[policy]\nstep = 'week'", "step must be one of"),
        ("[policy]\ncap = -1", "cap must be a number"),
        ("[policy]\nresubmission = 'best'", "resubmission must be one of"),
        ("[assignments.a1]\ndue = 2027-03-01T23:59:00", "has no UTC offset"),
        ("[assignments.a1]\ndue = 'tomorrow'", "a date and time"),
        ("[[extensions]]\nstudent = 'x'\nassignment = 'a9'\ndays = 1", "has no due date"),
        ("[policy]\nunknown = 1", "unknown keys"),
    ],
)
def test_a_bad_file_is_refused_by_name(tmp_path, text, message) -> None:
    path = tmp_path / "deadlines.toml"
    path.write_text(text)
    with pytest.raises(deadlines.DeadlineError, match=message):
        deadlines.load(path)


def test_the_course_file_and_its_example_load() -> None:
    grader = Path(deadlines.__file__).parent
    assert deadlines.load(grader / deadlines.FILE).due == {}  # nothing is late by default
    example = deadlines.load(grader / "deadlines.example.toml")
    assert set(example.due) == {"so3-exp-log", "se3-exp-log"}
    assert example.policy_of("se3-exp-log").step == "day"


def test_nbgrader_plugin_interface() -> None:
    plugin = deadlines.LatePolicy.of(deadlines.Policy("day", 1.0, None, None))
    assert plugin.late_submission_penalty("s", 10.0, 0) is None
    assert plugin.late_submission_penalty("s", 10.0, 86400 * 2 + 1) == 3.0


def test_gradebook_and_nbgrader_export(course_deadlines, tmp_path) -> None:
    from nbgrader.api import Gradebook
    from nbgrader.plugins.export import CsvExportPlugin

    alembic_head_in_this_process()  # nbgrader's schema version without its alembic process
    put_own_scripts_on_path()
    with Gradebook(f"sqlite:///{tmp_path / 'gradebook.db'}") as gb:
        gb.add_assignment("a1")
        gb.add_notebook("a1", "a1")
        gb.add_grade_cell("q1", "a1", "a1", max_score=20, cell_type="code")
        for student, score in (("late", 15.0), ("ontime", 20.0)):
            gb.add_student(student)
            gb.add_submission("a1", student)
            grade = gb.find_grade("q1", "a1", "a1", student)
            grade.auto_score = score
        gb.db.commit()
        lates = {
            "late": late(course_deadlines, tmp_path, "late", DUE + timedelta(hours=2), 15.0),
            "ontime": late(course_deadlines, tmp_path, "ontime", DUE, 20.0),
        }
        deadlines.to_gradebook(gb, "a1", DUE, lates)
        assert gb.find_submission("a1", "late").total_seconds_late == 7200
        out = tmp_path / "grades.csv"
        CsvExportPlugin(to=str(out)).export(gb)
    rows = {r["student_id"]: r for r in csv.DictReader(out.open())}
    assert rows["late"]["raw_score"] == "15.0"
    assert rows["late"]["late_submission_penalty"] == "4.0"
    assert rows["late"]["score"] == "11.0"
    assert rows["ontime"]["late_submission_penalty"] == "0.0"
    assert rows["ontime"]["score"] == "20.0"
    assert rows["late"]["duedate"] == "2027-03-01 22:59:00"


def test_the_feedback_says_how_late_and_what_it_cost(course_deadlines, tmp_path) -> None:
    """The feedback command's words per student (``lateness``) reach the summary of each
    student's page (``FeedbackSummary``), and only that student's."""
    from types import SimpleNamespace

    from nbformat.v4 import new_notebook

    from grader.commands.feedback import lateness
    from grader.preprocessors import FeedbackSummary

    entries = {
        "late": SimpleNamespace(
            late=late(course_deadlines, tmp_path, "late", DUE + timedelta(hours=2))
        ),
        "ontime": SimpleNamespace(late=late(course_deadlines, tmp_path, "ontime", DUE)),
        "nodue": SimpleNamespace(late=None),
    }
    words = lateness(SimpleNamespace(entries=entries), ["late", "ontime", "nodue"])
    assert words == {"late": "2 h 0 min late: 4 point(s) off", "ontime": "on time"}
    summary = FeedbackSummary(lateness=words, record_directory=str(tmp_path / "records"))
    for student, said in (("late", words["late"]), ("nodue", "")):
        resources = {"nbgrader": {"student": student, "assignment": "a1", "notebook": "a1"}}
        _nb, found = summary.preprocess(new_notebook(), resources)
        assert found["course_summary"]["late"] == said
