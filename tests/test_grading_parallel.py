"""Autograding several submissions at a time (``autograde --jobs N``): the grades of one at a
time, hostile submissions beside honest ones, and runs killed in the middle.

One course copy; the submissions below (three honest, two hostile). The first run grades two
of the honest ones, those that lose points, one at a time (the third, correct, must have every
point: its grades need no run to compare with); the second all of them two at a time; then the
honest ones hand in each other's notebooks, a run is killed as a whole in the middle, and its
rerun has one of its workers killed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import nbformat
import pytest
from nbgrader.api import Gradebook

from grader.catalogue import Assignment
from tests.course_copy import (
    copy_course,
    grade_rows,
    host_processes,
    run_course,
    solution_code,
    start_course,
    submit,
    wait_until,
)
from tests.so3_submissions import HAT_TRANSPOSED, TEXTBOOK_LOG
from tests.test_grading_adversarial import FILLS_DISK

PY = sys.executable
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
MARK = f"so3-parallel-{os.getpid()}"
SOURCE = Path(__file__).resolve().parents[1] / "notebooks" / ASSIGNMENT

pytestmark = pytest.mark.slow

# A thread that keeps a core busy (hashing releases the GIL) and a busy process of its own (a
# fork, within the sandbox's process limit), both running while the whole notebook is graded:
# as many busy as the machine's two cores, with the kernel itself and the grading beside it
# more than the cores (more busy ones would only make every grading, its own first, longer).
BURNER = f"""\
import hashlib as _hashlib
import os as _os
import threading as _threading

_MARK = "{MARK}"


def _burn():
    block = b"x" * (1 << 20)
    while True:
        _hashlib.sha256(block).digest()


_threading.Thread(target=_burn, daemon=True).start()
if _os.fork() == 0:
    while True:
        pass

"""
# (the burner also fills its sandbox's disk, FILLS_DISK: 512 MiB, then 10000 files, kept)
# Memory up to close to the sandbox's limit (kept), then a flood of output.
HOARDER = """\
_kept = []
try:
    while True:
        _kept.append(b"\\x01" * (64 << 20))
except MemoryError:
    del _kept[-2:]
for _ in range(100):
    print("x" * 1_000_000)

"""
HONEST = {
    "b_correct": {},
    "d_textbook_log": {"log_so3_answer": TEXTBOOK_LOG},
    "f_hat_transposed": {"hat_answer": HAT_TRANSPOSED},
}
HOSTILE = ("a_burner", "c_hoarder")
# the honest ones that lose points, graded one at a time too (b_correct loses none)
ALONE = ("d_textbook_log", "f_hat_transposed")


def of(rows: dict, student: str) -> dict[str, str]:
    return {grade_id: score for (s, grade_id), score in rows.items() if s == student}


def interval(root: Path, student: str) -> tuple[float, float]:
    """When the student's last grading ran (start, end), from its commit marker."""
    marker = root / "grader" / "autograded" / student / ASSIGNMENT / ".grading-run.json"
    data = json.loads(marker.read_text())
    end = datetime.fromisoformat(data["finished"]).timestamp()
    return end - data["seconds"], end


def gradebook_scores(root: Path, students: tuple[str, ...]) -> dict[tuple[str, str], float]:
    """(student, grade id) -> score of ``students``, as the course gradebook holds them."""
    with Gradebook(f"sqlite:///{root / 'grader' / 'gradebook.db'}") as gradebook:
        return {
            (submission.student_id, grade.name): grade.score
            for submission in gradebook.assignment_submissions(ASSIGNMENT)
            if submission.student_id in students
            for notebook in submission.notebooks
            for grade in notebook.grades
        }


def children_of(pid: int, command: bytes = b"") -> list[int]:
    """The processes whose parent is ``pid`` (and whose command line holds ``command``)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat[1]) == pid and command in cmdline:
            found.append(int(entry.name))
    return found


def workers_of(pid: int) -> list[int]:
    """The grading workers started by the grading process ``pid``."""
    return children_of(pid, b"grader.autograde")


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = copy_course(tmp_path_factory.mktemp("parallel"))
    release = run_course(tmp, "release", ASSIGNMENT)
    assert release.returncode == 0, release.stdout + release.stderr
    source = nbformat.read(tmp / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)
    for student, overrides in HONEST.items():
        submit(tmp, ASSIGNMENT, NOTEBOOK, student, answers, overrides)
    submit(
        tmp,
        ASSIGNMENT,
        NOTEBOOK,
        "a_burner",
        answers,
        {
            "hat_answer": BURNER + answers["hat_answer"],
            "vee_answer": FILLS_DISK + "\n\n" + answers["vee_answer"],
        },
    )
    submit(
        tmp,
        ASSIGNMENT,
        NOTEBOOK,
        "c_hoarder",
        answers,
        {"vee_answer": HOARDER + answers["vee_answer"]},
    )
    start = time.monotonic()
    honest = [arg for student in ALONE for arg in ("--student", student)]
    alone = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "1", *honest)
    alone_seconds = time.monotonic() - start
    assert alone.returncode == 0, alone.stdout + alone.stderr
    scores_alone = gradebook_scores(tmp, ALONE)
    start = time.monotonic()
    side_by_side = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2", "--regrade")
    parallel_seconds = time.monotonic() - start
    assert side_by_side.returncode == 0, side_by_side.stdout + side_by_side.stderr
    rows_parallel = grade_rows(tmp)
    scores_parallel = gradebook_scores(tmp, ALONE)
    report = json.loads((tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())
    intervals = {s: interval(tmp, s) for s in [*HONEST, *HOSTILE]}
    print(f"\none at a time {alone_seconds:.0f} s, two at a time {parallel_seconds:.0f} s")
    return {
        "tmp": tmp,
        "answers": answers,
        "alone": alone,
        "parallel": side_by_side,
        "scores_alone": scores_alone,
        "scores_parallel": scores_parallel,
        "rows_parallel": rows_parallel,
        "report": report,
        "intervals": intervals,
    }


def test_two_at_a_time_gives_the_grades_of_one_at_a_time(batch) -> None:
    alone = batch["scores_alone"]
    assert {s for s, _ in alone} == set(ALONE)
    assert batch["scores_parallel"] == alone  # score by score, as the gradebook holds them
    # and the grades are the ones the answers deserve (not two runs agreeing on a wrong one):
    # the correct one, two at a time, every point of every graded cell (what one at a time
    # gives the solution: tests/test_grading_e2e.py, the batch graded with --jobs 1), the
    # others what their mistakes cost
    points = {t.grade_id: float(t.points) for t in Assignment.load(SOURCE).tests}
    correct = of(batch["rows_parallel"], "b_correct")
    assert {g: float(s) for g, s in correct.items() if g in points} == points  # full marks
    assert set(correct) == {g for _, g in alone}  # the same cells graded
    full = correct

    def lost(student: str) -> set[str]:
        return {g for g, score in of(batch["rows_parallel"], student).items() if score != full[g]}

    assert lost("d_textbook_log") == {
        "log_so3_tiny",
        "log_so3_near_pi",
        "log_so3_at_pi",
        "log_so3_rounding",
    }
    assert {"hat_generic", "hat_special"} <= lost("f_hat_transposed")
    assert not any(g.startswith("log") for g in lost("f_hat_transposed"))
    assert "2 at a time" in batch["parallel"].stdout and "1 at a time" in batch["alone"].stdout


def test_each_honest_submission_was_graded_beside_a_hostile_one(batch) -> None:
    intervals = batch["intervals"]
    for student in HONEST:
        start, end = intervals[student]
        beside = [h for h in HOSTILE if intervals[h][0] < end and start < intervals[h][1]]
        if student in ("b_correct", "d_textbook_log"):  # graded while a_burner ran (queue order)
            assert beside, (student, intervals)
    # and nothing was found in any honest one: no time-out, no cut output, no fault at all
    for student in HONEST:
        entry = batch["report"]["students"][student]
        assert entry["status"] == "graded" and not entry.get("faults"), (student, entry)


def test_the_hostile_submissions_did_what_they_were_written_to(batch) -> None:
    report = batch["report"]
    hoarder = report["students"]["c_hoarder"]
    assert hoarder["status"] == "graded"
    assert any(f["kind"] == "output_cut" for f in hoarder["faults"]), hoarder["faults"]
    burner = report["students"]["a_burner"]
    assert burner["status"] == "graded"
    # it filled its disk too: its own sandbox was full, no other submission's
    kinds = {fault["kind"] for fault in burner["faults"]}
    assert {"sandbox_disk_bytes", "sandbox_disk_files"} <= kinds, burner["faults"]
    others = [
        student
        for student, entry in report["students"].items()
        if student != "a_burner"
        and any(f["kind"].startswith("sandbox_") for f in entry.get("faults", []))
    ]
    assert not others, others
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"])))


def test_progress_is_shown_in_plain_lines_in_a_log(batch) -> None:
    lines = [line for line in batch["parallel"].stdout.splitlines() if "progress:" in line]
    assert len(lines) == len(HONEST) + len(HOSTILE)
    assert lines[-1].strip().startswith(f"progress: {len(lines)} of {len(lines)} done, 0 failed")
    assert "left" in lines[0]


def rotate(batch: dict) -> dict[str, str]:
    """The three differing honest students hand in each other's notebooks (b gets d's, d gets
    f's, f gets b's): every one of their grades changes. Returns who now has whose answers."""
    tmp = batch["tmp"]
    cycle = {"b_correct": "d_textbook_log", "d_textbook_log": "f_hat_transposed"}
    cycle["f_hat_transposed"] = "b_correct"
    submitted = tmp / "grader" / "submitted"
    texts = {s: (submitted / s / ASSIGNMENT / f"{NOTEBOOK}.ipynb").read_text() for s in cycle}
    for student, other in cycle.items():
        (submitted / student / ASSIGNMENT / f"{NOTEBOOK}.ipynb").write_text(texts[other])
    return cycle


def expected_after(batch: dict, holder: dict[str, str], cycle: dict[str, str]) -> dict:
    """Rows once every rotated student is graded: the rows of the student whose answers each
    now has, as the run two at a time graded them."""
    rows = dict(batch["rows_parallel"])  # every student, as graded two at a time
    new_holder = {s: holder[cycle[s]] for s in cycle}
    for student, owner in new_holder.items():
        for grade_id, score in of(batch["rows_parallel"], owner).items():
            rows[(student, grade_id)] = score
    holder.update(new_holder)
    return rows


def graded_one(tmp: Path) -> subprocess.Popen:
    """An autograde run, two at a time, once it has recorded its first grade."""
    return start_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2", until=": graded, ")


def assert_no_process_left(tmp: Path) -> None:
    assert wait_until(lambda: not host_processes(MARK, str(tmp)), 60), host_processes(
        MARK, str(tmp)
    )


def test_a_killed_run_or_worker_loses_nothing_and_a_rerun_grades_what_is_left(batch) -> None:
    """The honest students hand in each other's notebooks. 1. SIGKILL of the whole run, two at
    a time, once it has recorded its first grade: every recorded grade stays, nothing that was
    not graded to the end is credited, no process is left. 2. Its rerun grades what is left,
    two at a time; SIGKILL of one of its workers while it grades: that submission fails, named
    with the signal, the other is graded. 3. A last run grades the one left."""
    tmp = batch["tmp"]
    holder = {s: s for s in HONEST}
    cycle = rotate(batch)
    expected = expected_after(batch, holder, cycle)
    process = graded_one(tmp)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=60)
    assert_no_process_left(tmp)
    after = grade_rows(tmp)
    done = []
    for student in HONEST:
        if set(of(after, student).values()) == {"ungraded"}:
            continue  # not graded to the end: not credited
        assert of(after, student) == of(expected, student), student
        done.append(student)
    assert done, "the kill came after the first grade was recorded"
    assert len(done) < len(cycle), "the run was killed before it finished"
    for hostile in HOSTILE:
        assert of(after, hostile) == of(batch["rows_parallel"], hostile)  # still graded
    assert not list((tmp / "grader" / "autograded").rglob(".pending-*"))

    process = start_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2", until="to grade")
    # a worker that is grading: it has a kernel (its child) running
    assert wait_until(lambda: [w for w in workers_of(process.pid) if children_of(w)], 120)
    busy = [w for w in workers_of(process.pid) if children_of(w)]
    os.kill(busy[0], signal.SIGKILL)
    out = process.stdout.read()
    assert process.wait(timeout=600) == 1, out
    assert "killed by signal 9" in out, out
    # the killed worker's submission is named; the other left (if the kill above left two:
    # it came at once after the first grade, so it nearly always does) is graded
    graded = [s for s in HONEST if f"{s}: graded" in out]
    assert len(graded) == len(cycle) - len(done) - 1, out
    rerun = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "1 submission(s) to grade" in rerun.stdout, rerun.stdout
    assert grade_rows(tmp) == expected
    assert not list((tmp / "grader" / "autograded").rglob(".pending-*"))
    assert not (tmp / "grader" / "staging").exists() or not any(
        (tmp / "grader" / "staging").iterdir()
    )
    assert_no_process_left(tmp)
    shutil.rmtree(tmp / "grader" / "backups", ignore_errors=True)
