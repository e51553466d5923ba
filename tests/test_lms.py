"""Canvas and Moodle grade files (grader/lms.py) from a roster, on a small gradebook made here
(one for the module): the documented columns, the final scores, the mismatches by name."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from grader import lms
from grader.course import alembic_head_in_this_process, put_own_scripts_on_path

ROSTER = """student_id,lms_id,name,section
alice,10231,Alice Martin,Lab A
bob,10232,Bob Nguyen,Lab B
dora,10234,Dora Diaz,Lab A
"""


@pytest.fixture(scope="module")
def gradebook(tmp_path_factory):
    """Two assignments; alice graded in both (a late penalty of 2 in a1), bob in a1 only, carol
    graded but not on the roster, dora on the roster without a submission."""
    from nbgrader.api import Gradebook

    alembic_head_in_this_process()  # nbgrader's schema version without its alembic process
    put_own_scripts_on_path()
    folder = tmp_path_factory.mktemp("lms")
    (folder / "roster.csv").write_text(ROSTER)
    gb = Gradebook(f"sqlite:///{folder / 'gradebook.db'}")
    for name, points in (("a1", 10), ("a2", 5)):
        gb.add_assignment(name)
        gb.add_notebook(name, name)
        gb.add_grade_cell("q", name, name, max_score=points, cell_type="code")
    for student in ("alice", "bob", "carol", "dora"):
        gb.add_student(student)
    for student, name, score in (("alice", "a1", 9), ("alice", "a2", 5), ("bob", "a1", 7.5),
                                 ("carol", "a1", 3)):  # fmt: skip
        gb.add_submission(name, student)
        gb.find_grade("q", name, name, student).auto_score = score
    gb.db.commit()
    gb.find_submission_notebook("a1", "a1", "alice").late_submission_penalty = 2.0
    gb.db.commit()
    yield gb, folder
    gb.close()


def written(plugin, gb, folder: Path, **traits) -> list[list[str]]:
    out = folder / f"{plugin.__name__}.csv"
    plugin(roster=str(folder / "roster.csv"), to=str(out), **traits).export(gb)
    return list(csv.reader(out.open()))


def test_canvas_file(gradebook) -> None:
    gb, folder = gradebook
    rows = written(lms.CanvasExport, gb, folder)
    assert rows[0] == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", "a1", "a2"]
    assert rows[1] == ["Points Possible", "", "", "", "", "10", "5"]
    assert rows[2:] == [
        ["Alice Martin", "10231", "", "alice", "Lab A", "7", "5"],  # 9 - 2 late
        ["Bob Nguyen", "10232", "", "bob", "Lab B", "7.5", ""],
        ["Dora Diaz", "10234", "", "dora", "Lab A", "", ""],
    ]


def test_moodle_file(gradebook) -> None:
    gb, folder = gradebook
    rows = written(lms.MoodleExport, gb, folder, assignment=["a1"])
    assert rows == [
        ["ID number", "Full name", "a1"],
        ["10231", "Alice Martin", "7"],
        ["10232", "Bob Nguyen", "7.5"],
        ["10234", "Dora Diaz", ""],
    ]


def test_only_graded_submissions_count(gradebook) -> None:
    gb, folder = gradebook
    plugin = lms.MoodleExport(roster=str(folder / "roster.csv"), to=str(folder / "m.csv"))
    plugin.graded = {"a1": {"alice"}, "a2": set()}  # bob's a1 is no longer graded as it is
    plugin.export(gb)
    rows = list(csv.reader((folder / "m.csv").open()))
    assert [r[2:] for r in rows[1:]] == [["7", ""], ["", ""], ["", ""]]


def test_mismatches_are_named(gradebook) -> None:
    gb, folder = gradebook
    plugin = lms.CanvasExport(roster=str(folder / "roster.csv"))
    problems = plugin.mismatches(gb)
    assert len(problems) == 2
    assert problems[0].startswith("carol: in the gradebook but not on the roster")
    assert problems[1] == "Dora Diaz (dora): on the roster, no graded submission"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("student_id,name\nalice,A\n", "missing columns"),
        ("student_id,lms_id,name,section\nalice,,A,S\n", "line 2: student_id and lms_id"),
        ("student_id,lms_id,name,section\na,1,A,S\na,2,A,S\n", "a appears twice"),
    ],
)
def test_a_bad_roster_is_refused(tmp_path, text, message) -> None:
    (tmp_path / "roster.csv").write_text(text)
    with pytest.raises(lms.RosterError, match=message):
        lms.read_roster(tmp_path / "roster.csv")


def test_the_example_roster_reads() -> None:
    example = Path(lms.__file__).parent / "roster.example.csv"
    assert list(lms.read_roster(example)) == ["alice", "bob"]
