"""The parts of parallel autograding (grader/autograde.py) that need no kernel: shares of the
class (``--shard``, read by grader/course.py), the one transaction that records a grade,
recovery after a kill, progress."""

from __future__ import annotations

import io
import json
import os
import shutil
import sqlite3
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st
from nbgrader.api import Gradebook
from rich.console import Console
from sqlalchemy.exc import IntegrityError

from grader import autograde
from grader.autograde import (
    MARKER,
    Places,
    Progress,
    install,
    make_template,
    merge_submission,
    recorded_submission_id,
    recover,
    shard_of,
)
from grader.course import alembic_head_in_this_process, engine_for, parse_shard

COURSE = "test-course"
# nbgrader's own add_submission warns about its ORM session; not ours to fix
pytestmark = pytest.mark.filterwarnings("ignore::sqlalchemy.exc.SAWarning")


@pytest.fixture(autouse=True)
def alembic_on_path(monkeypatch) -> None:
    """nbgrader's Gradebook runs ``alembic``: the one next to this interpreter."""
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")


@pytest.mark.parametrize("text, shard", [("1/1", (1, 1)), ("2/3", (2, 3)), ("3/3", (3, 3))])
def test_parse_shard_reads_k_of_n(text: str, shard: tuple[int, int]) -> None:
    assert parse_shard(text) == shard


@pytest.mark.parametrize("text", ["0/2", "3/2", "1", "a/b", "1/2/3", "-1/2"])
def test_parse_shard_refuses_what_is_not_k_of_n(text: str) -> None:
    with pytest.raises(ValueError, match="--shard"):
        parse_shard(text)


@given(
    st.lists(st.text("abcdefgh_", min_size=1, max_size=6), unique=True, max_size=40),
    st.integers(1, 7),
)
def test_the_shards_split_the_class_into_disjoint_shares(students: list[str], n: int) -> None:
    shares = [shard_of(students, (k, n)) for k in range(1, n + 1)]
    assert sorted(s for share in shares for s in share) == sorted(students)
    # the same share whatever order a machine lists the folders in
    assert shares == [shard_of(list(reversed(students)), (k, n)) for k in range(1, n + 1)]
    sizes = [len(share) for share in shares]
    assert max(sizes) - min(sizes) <= 1


@pytest.fixture(scope="module")
def one_cell_gradebook(tmp_path_factory) -> Path:
    """An SQLite gradebook with assignment a (notebook nb, grade cells g1 of 2 points and g2 of
    1) and student s, made once by nbgrader and copied by the tests."""
    path = tmp_path_factory.mktemp("gradebook") / "one-cell.db"
    alembic_head_in_this_process()  # nbgrader's schema version without its alembic process
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
        with Gradebook(f"sqlite:///{path}", COURSE) as gb:
            gb.add_assignment("a")
            gb.add_notebook("nb", "a")
            gb.add_grade_cell("g1", "nb", "a", max_score=2, cell_type="code")
            gb.add_grade_cell("g2", "nb", "a", max_score=1, cell_type="code")
            gb.add_student("s")
    return path


def gradebook_with_one_cell(made: Path, path: Path) -> str:
    """A copy of the gradebook ``made`` (``one_cell_gradebook``) at ``path``; returns its URL."""
    shutil.copyfile(made, path)
    return f"sqlite:///{path}"


def graded_copy(template: Path, path: Path, scores: dict[str, float]) -> str:
    """A private gradebook (a copy of ``template``) with a submission of s graded ``scores``."""
    shutil.copyfile(template, path)
    url = f"sqlite:///{path}"
    with Gradebook(url, COURSE) as gb:
        gb.add_submission("a", "s")
        for cell, score in scores.items():
            grade = gb.find_grade(cell, "nb", "a", "s")
            grade.auto_score = score
        gb.db.commit()
    return url


def scores_of(url: str) -> dict[str, tuple]:
    with Gradebook(url, COURSE) as gb:
        return {
            cell: (
                gb.find_grade(cell, "nb", "a", "s").auto_score,
                gb.find_grade(cell, "nb", "a", "s").manual_score,
            )
            for cell in ("g1", "g2")
        }


def test_the_private_template_has_the_courses_schema_version_without_a_subprocess(
    one_cell_gradebook: Path, tmp_path: Path, monkeypatch
) -> None:
    """A worker's private gradebook: nbgrader's schema, the course gradebook's alembic version
    (nbgrader would run ``alembic heads`` to find it), the structure rows, no submission."""
    import nbgrader.api

    main_url = gradebook_with_one_cell(one_cell_gradebook, tmp_path / "main.db")
    main = engine_for(main_url)

    def no_subprocess(*args, **kwargs):
        raise AssertionError("make_template ran a subprocess")

    monkeypatch.setattr(nbgrader.api.sp, "check_output", no_subprocess)
    template = tmp_path / "template.db"
    make_template(main, template, COURSE)
    with sqlite3.connect(template) as db, sqlite3.connect(tmp_path / "main.db") as original:
        query = "SELECT version_num FROM alembic_version"
        assert db.execute(query).fetchall() == original.execute(query).fetchall()
        assert len(db.execute(query).fetchall()) == 1
        assert db.execute("SELECT count(*) FROM submitted_assignment").fetchone() == (0,)
    with Gradebook(f"sqlite:///{template}", COURSE) as gb:
        assert [c.name for c in gb.find_notebook("nb", "a").grade_cells] == ["g1", "g2"]
        assert [s.id for s in gb.students] == ["s"]


def test_a_new_gradebook_gets_the_alembic_head_of_nbgraders_migrations_without_a_subprocess(
    tmp_path: Path, monkeypatch
) -> None:
    """Course.gradebook() on a new database: the head of nbgrader's migration scripts (the one
    revision no other revises, read from the scripts' text here; what ``alembic heads``
    prints), found without nbgrader's ``alembic`` process (course.alembic_head_in_this_process)."""
    import re

    import nbgrader.api

    from grader.course import Course, alembic_head_in_this_process

    versions = Path(nbgrader.api.__file__).parent / "alembic" / "versions"
    revision, revises = set(), set()
    for script in versions.glob("*.py"):
        text = script.read_text()
        revision |= set(re.findall(r"^revision = '(\w+)'", text, re.M))
        revises |= set(re.findall(r"^down_revision = '(\w+)'", text, re.M))
    (head,) = revision - revises

    def no_subprocess(*args, **kwargs):
        raise AssertionError("a subprocess was run for the alembic head")

    monkeypatch.setattr(nbgrader.api.sp, "check_output", no_subprocess)
    alembic_head_in_this_process()
    assert nbgrader.api.get_alembic_version() == head
    course = Course()
    course.coursedir.db_url = f"sqlite:///{tmp_path / 'gradebook.db'}"
    course.gradebook().close()
    with sqlite3.connect(tmp_path / "gradebook.db") as db:
        assert db.execute("SELECT version_num FROM alembic_version").fetchall() == [(head,)]


def test_merge_replaces_the_submission_in_one_transaction_and_keeps_manual_marks(
    one_cell_gradebook: Path, tmp_path: Path
) -> None:
    main_url = gradebook_with_one_cell(one_cell_gradebook, tmp_path / "main.db")
    main = engine_for(main_url)
    template = tmp_path / "template.db"
    make_template(main, template, COURSE)
    first = engine_for(graded_copy(template, tmp_path / "w1.db", {"g1": 2, "g2": 0}))
    first_id = merge_submission(main, first, "a", "s")
    assert recorded_submission_id(main, "a", "s") == first_id
    assert scores_of(main_url) == {"g1": (2, None), "g2": (0, None)}
    with Gradebook(main_url, COURSE) as gb:  # a human's mark on g2
        gb.find_grade("g2", "nb", "a", "s").manual_score = 0.5
        gb.db.commit()
    second = engine_for(graded_copy(template, tmp_path / "w2.db", {"g1": 0, "g2": 1}))
    second_id = merge_submission(main, second, "a", "s")
    assert second_id != first_id
    assert recorded_submission_id(main, "a", "s") == second_id
    assert scores_of(main_url) == {"g1": (0, None), "g2": (1, 0.5)}
    with Gradebook(main_url, COURSE) as gb:
        assert len(gb.find_assignment("a").submissions) == 1
        assert gb.find_submission("a", "s").score == 0.5  # the manual score counts


def test_a_merge_that_fails_half_way_leaves_the_old_grade(
    one_cell_gradebook: Path, tmp_path: Path, monkeypatch
) -> None:
    main_url = gradebook_with_one_cell(one_cell_gradebook, tmp_path / "main.db")
    main = engine_for(main_url)
    template = tmp_path / "template.db"
    make_template(main, template, COURSE)
    old_id = merge_submission(
        main, engine_for(graded_copy(template, tmp_path / "w1.db", {"g1": 2})), "a", "s"
    )
    new = engine_for(graded_copy(template, tmp_path / "w2.db", {"g1": 0}))
    real, calls = autograde._submission_rows, []

    def twice_the_same_grade(conn, assignment_id: str, student: str) -> dict:
        rows = real(conn, assignment_id, student)
        if not calls:  # the worker's rows: one grade row twice, so the last insert fails
            rows["grade"].append(dict(rows["grade"][0]))
        calls.append(student)
        return rows

    monkeypatch.setattr(autograde, "_submission_rows", twice_the_same_grade)
    with pytest.raises(IntegrityError):
        merge_submission(main, new, "a", "s")
    assert len(calls) == 2  # it got as far as the course gradebook's rows
    assert recorded_submission_id(main, "a", "s") == old_id
    assert scores_of(main_url)["g1"] == (2, None)


def course_stub(root: Path) -> SimpleNamespace:
    folders = {"autograded": root / "autograded", "submitted": root / "submitted"}
    return SimpleNamespace(
        folder=lambda name: folders[name], record_directory=lambda: root / "records"
    )


def pending_results(place: Places, submission_id: str, text: str) -> None:
    pending = place.pending(submission_id)
    pending.autograded.mkdir(parents=True)
    (pending.autograded / "nb.ipynb").write_text(text)
    (pending.autograded / MARKER).write_text(json.dumps({"submission_id": submission_id}))
    pending.records.mkdir(parents=True)
    (pending.records / "nb.json").write_text(text)


def test_recovery_finishes_a_recorded_commit_and_drops_an_unrecorded_one(
    one_cell_gradebook: Path, tmp_path: Path
) -> None:
    main_url = gradebook_with_one_cell(one_cell_gradebook, tmp_path / "main.db")
    main = engine_for(main_url)
    template = tmp_path / "template.db"
    make_template(main, template, COURSE)
    course = course_stub(tmp_path)
    place = autograde.places(course, "a", "s")
    # graded once, completely
    first = merge_submission(
        main, engine_for(graded_copy(template, tmp_path / "w1.db", {})), "a", "s"
    )
    pending_results(place, first, "first")
    install(place, first)
    assert (place.autograded / "nb.ipynb").read_text() == "first"
    # killed after its results were staged, before the transaction: dropped, old ones stay
    pending_results(place, "never-recorded", "lost")
    recover(course, main, "a", ["s"])
    assert (place.autograded / "nb.ipynb").read_text() == "first"
    assert (place.records / "nb.json").read_text() == "first"
    assert not list(place.autograded.parent.glob(".pending-*"))
    assert not list(place.records.parent.glob(".pending-*"))
    # killed after the transaction, before the renames: finished
    second = merge_submission(
        main, engine_for(graded_copy(template, tmp_path / "w2.db", {})), "a", "s"
    )
    pending_results(place, second, "second")
    recover(course, main, "a", ["s"])
    assert (place.autograded / "nb.ipynb").read_text() == "second"
    assert (place.records / "nb.json").read_text() == "second"
    assert json.loads((place.autograded / MARKER).read_text())["submission_id"] == second
    # killed between the two renames of install (records moved, autograded not yet)
    third = merge_submission(
        main, engine_for(graded_copy(template, tmp_path / "w3.db", {})), "a", "s"
    )
    pending_results(place, third, "third")
    shutil.rmtree(place.records)
    place.pending(third).records.rename(place.records)
    recover(course, main, "a", ["s"])
    assert (place.autograded / "nb.ipynb").read_text() == "third"
    assert (place.records / "nb.json").read_text() == "third"
    leftovers = [p.name for p in tmp_path.rglob(".*") if p.name.startswith((".pending", ".old"))]
    assert not leftovers


def test_progress_in_a_log_is_one_plain_line_per_submission(capsys) -> None:
    progress = Progress(3, 2, live=False)
    progress.finished("alice: graded", ["    detail"], 2.0, failed=False)
    progress.finished("bob: COULD NOT BE GRADED", [], 4.0, failed=True)
    progress.close()
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "[1/3] alice: graded"
    assert lines[1] == "    detail"
    assert lines[2] == "    progress: 1 of 3 done, 0 failed, about 2 s left"
    assert lines[3] == "[2/3] bob: COULD NOT BE GRADED"
    # 2 done in a mean 3 s each, 1 left for up to 2 workers
    assert lines[4] == "    progress: 2 of 3 done, 1 failed, about 3 s left"


def test_progress_on_a_terminal_is_a_live_bar() -> None:
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=120, color_system=None)
    progress = Progress(4, 2, live=True, console=console)
    progress.finished("alice: graded", [], 2.0, failed=False)
    progress.finished("bob: COULD NOT BE GRADED", [], 2.0, failed=True)
    progress.close()
    text = out.getvalue()
    assert "[1/4] alice: graded" in text and "[2/4] bob: COULD NOT BE GRADED" in text
    assert "2/4" in text and "1 failed" in text and "grading" in text


# A worker that answers at once (its grading failed) and, told to end (stdin closed), would
# take half a minute to exit.
FAKE_WORKER = """
import json, sys, time
for line in sys.stdin:
    job = json.loads(line)
    open(job["result"], "w").write(json.dumps({"success": False, "reason": "fake grading"}))
    print(json.dumps({"done": job["student"]}), flush=True)
time.sleep(30)
"""


def bare_run(course, stage: Path, jobs: int, started, keep_workers: bool, on_done):
    """``autograde.Run`` without a gradebook (nothing is committed)."""
    import threading

    run = autograde.Run.__new__(autograde.Run)
    run.course, run.assignment, run.jobs, run.on_done = course, "a", jobs, on_done
    run.idle, run.keep_workers = list(started), keep_workers
    run.main = SimpleNamespace(dispose=lambda: None)
    run.lock, run.report_lock, run.ready = threading.Lock(), threading.Lock(), threading.Event()
    run.ready.set()
    run.grading, run.stage = "hash", stage
    stage.mkdir()
    run.template = stage / "template.db"
    run.template.write_bytes(b"")
    return run


def test_a_run_reports_no_outcome_before_its_meanwhile_and_ends_its_idle_worker(
    tmp_path: Path,
) -> None:
    import subprocess
    import time

    course = course_stub(tmp_path)
    for student in ("s1", "s2"):
        (tmp_path / "submitted" / student / "a").mkdir(parents=True)
    worker = subprocess.Popen(
        [sys.executable, "-c", FAKE_WORKER],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        bufsize=1,
    )
    happened: list[str] = []
    run = bare_run(
        course,
        tmp_path / "stage",
        1,
        [worker],
        False,
        lambda outcome: happened.append(f"{outcome.student}: {outcome.reason}"),
    )

    def meanwhile() -> None:
        time.sleep(1.0)  # the worker has answered for s1 long before this returns
        happened.append("meanwhile")

    start = time.monotonic()
    run.grade_all(["s1", "s2"], meanwhile=meanwhile)
    assert happened == ["meanwhile", "s1: fake grading", "s2: fake grading"]
    assert worker.returncode is not None  # ended, not left behind
    assert time.monotonic() - start < 15  # not waited for (it would take 30 s)
    assert not run.stage.exists()


# The fake worker as the real one starts (grader.autograde._end_with_parent): SIGKILL when the
# thread that started it ends.
LINKED_FAKE_WORKER = (
    "import ctypes, signal\nctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)\n" + FAKE_WORKER
)


def test_the_workers_of_one_run_grade_the_next_runs_submissions(
    tmp_path: Path, monkeypatch
) -> None:
    """A run told to keep its workers (the next assignment's run will take them) leaves them
    running and idle, although its slots' threads have ended; the next run grades with them
    and starts no worker; a run not told to keep them ends them all."""
    import subprocess
    import time

    course = course_stub(tmp_path)
    course.root = tmp_path
    for student in ("s1", "s2", "s3"):
        (tmp_path / "submitted" / student / "a").mkdir(parents=True)
    started: list[subprocess.Popen] = []

    def start_worker(root: Path, log) -> subprocess.Popen:
        worker = subprocess.Popen(
            [sys.executable, "-c", LINKED_FAKE_WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        started.append(worker)
        return worker

    monkeypatch.setattr(autograde, "start_worker", start_worker)
    graded: list[str] = []
    first = bare_run(course, tmp_path / "one", 2, [], True, lambda o: graded.append(o.student))
    first.grade_all(["s1", "s2", "s3"])
    assert sorted(graded) == ["s1", "s2", "s3"] and len(started) == 2
    time.sleep(0.5)  # a worker linked to an ended thread would be dead by now
    assert sorted(first.idle, key=id) == sorted(started, key=id)
    assert all(worker.poll() is None for worker in started), [w.poll() for w in started]
    second = bare_run(
        course, tmp_path / "two", 2, first.idle, False, lambda o: graded.append(o.student)
    )
    second.grade_all(["s1", "s2"])
    assert len(graded) == 5 and len(started) == 2  # graded by the kept workers
    assert second.idle == [] and all(worker.poll() is not None for worker in started)
