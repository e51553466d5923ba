"""Autograding several submissions at a time (``autograde --jobs N``): the grades of one at a
time, hostile submissions beside honest ones, and runs killed in the middle.

One course copy; the submissions below (three honest, two hostile), graded two at a time. Then
the honest ones hand in each other's notebooks; a run two at a time has a worker killed while it
grades and is killed as a whole once it has recorded a grade; its rerun, one at a time, grades
what is left, and the notebooks it grades (at least one of them loses points) must get the grades
they got two at a time. (The correct one must have every point: its grades need no run to
compare with.)"""

from __future__ import annotations

import json
import os
import shutil
import signal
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
STUDENTS = (*HONEST, *HOSTILE)
# whose notebook each honest student hands in after the first run: every grade of theirs changes;
# the student queued first (on the worker started first, the one killed) and the last (still
# being graded when the run is killed) get the two that lose points: the rerun one at a time
# grades both
ROTATION = {"b_correct": "f_hat_transposed", "d_textbook_log": "b_correct"}
ROTATION["f_hat_transposed"] = "d_textbook_log"


def of(rows: dict, student: str) -> dict[str, float]:
    return {grade_id: score for (s, grade_id), score in rows.items() if s == student}


def interval(root: Path, student: str) -> tuple[float, float]:
    """When the student's last grading ran (start, end), from its commit marker."""
    marker = root / "grader" / "autograded" / student / ASSIGNMENT / ".grading-run.json"
    data = json.loads(marker.read_text())
    end = datetime.fromisoformat(data["finished"]).timestamp()
    return end - data["seconds"], end


def gradebook_scores(root: Path) -> dict[tuple[str, str], float]:
    """(student, grade id) -> score, as the course gradebook holds them."""
    with Gradebook(f"sqlite:///{root / 'grader' / 'gradebook.db'}") as gradebook:
        return {
            (submission.student_id, grade.name): grade.score
            for submission in gradebook.assignment_submissions(ASSIGNMENT)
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


def busy_workers(pid: int) -> list[int]:
    """The workers of the grading process ``pid`` that are grading: each has a kernel running
    in its sandbox (the sandbox's launcher, the worker's child, has started it: the launcher
    is past its start, when it arranges to end with its worker)."""
    return [w for w in workers_of(pid) if any(children_of(k) for k in children_of(w))]


def leftovers(tmp: Path, staged: bool = True) -> list[str]:
    """What a run must not leave: processes, pending results, (with ``staged``) staged work
    (a killed run's is swept by the next run)."""
    found = host_processes(MARK, str(tmp))
    found += [str(p) for p in (tmp / "grader" / "autograded").rglob(".pending-*")]
    staging = tmp / "grader" / "staging"
    if staged and staging.is_dir():
        found += [str(p) for p in staging.iterdir()]
    return found


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Every submission graded two at a time: the run, the gradebook's scores, the report, when
    each was graded."""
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
    side_by_side = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2")
    parallel_seconds = time.monotonic() - start
    assert side_by_side.returncode == 0, side_by_side.stdout + side_by_side.stderr
    report = json.loads((tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())
    print(f"\ntwo at a time {parallel_seconds:.0f} s")
    return {
        "tmp": tmp,
        "parallel": side_by_side,
        "scores": gradebook_scores(tmp),
        "report": report,
        "intervals": {s: interval(tmp, s) for s in STUDENTS},
    }


def rotate(batch: dict) -> dict[tuple[str, str], float]:
    """The honest students hand in each other's notebooks (ROTATION); returns the scores once
    each is graded: those the notebook it now has got two at a time."""
    submitted = batch["tmp"] / "grader" / "submitted"
    paths = {s: submitted / s / ASSIGNMENT / f"{NOTEBOOK}.ipynb" for s in ROTATION}
    texts = {s: path.read_text() for s, path in paths.items()}
    for student, other in ROTATION.items():
        paths[student].write_text(texts[other])
    expected = dict(batch["scores"])
    for student, owner in ROTATION.items():
        for grade_id, score in of(batch["scores"], owner).items():
            expected[(student, grade_id)] = score
        assert of(expected, student) != of(batch["scores"], student)  # every one changes
    return expected


@pytest.fixture(scope="module")
def killed(batch: dict) -> dict:
    """After ``rotate``: 1. a run two at a time; its first worker to grade (its kernel runs) is
    stopped (SIGSTOP) until the other grades too, then SIGKILLed (its slot's next submission
    goes to a new worker, well behind the other); once the run has recorded a grade after that
    (its line printed) and that next submission is being graded (its kernel runs), SIGKILL of
    the whole run; what it left (the gradebook's scores, processes, pending results). 2. Its
    rerun, one at a time, and what that left."""
    tmp = batch["tmp"]
    expected = rotate(batch)
    process = start_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2", until="to grade")
    try:
        busy: list[int] = []

        def grading(count: int) -> bool:
            busy[:] = busy_workers(process.pid)
            return len(busy) >= count

        assert wait_until(lambda: grading(1), 300), busy
        first = busy[0]
        os.kill(first, signal.SIGSTOP)
        assert wait_until(lambda: grading(2), 300), busy
        os.kill(first, signal.SIGKILL)
        lines, died = [], False
        for line in process.stdout:  # until a grade is recorded after the worker's death
            lines.append(line)
            died = died or "COULD NOT BE GRADED" in line
            if died and ": graded, " in line:
                break
        wait_until(lambda: grading(1), 300)
        at_work = list(busy)
        os.kill(process.pid, signal.SIGKILL)
        out = "".join(lines) + process.stdout.read()
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    wait_until(lambda: not leftovers(tmp, staged=False), 60)
    left_by_kill = leftovers(tmp, staged=False)
    after_kill = gradebook_scores(tmp)
    rerun = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "1")
    report = json.loads((tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())
    wait_until(lambda: not leftovers(tmp), 60)
    result = {
        "expected": expected,
        "killed_out": out,
        "at_work": at_work,
        "left_by_kill": left_by_kill,
        "after_kill": after_kill,
        "rerun": rerun,
        "final": gradebook_scores(tmp),
        "report": report,
        "left_by_rerun": leftovers(tmp),
    }
    shutil.rmtree(tmp / "grader" / "backups", ignore_errors=True)
    return result


def regraded(batch: dict, killed: dict) -> list[str]:
    """The rotated students the killed run left ungraded: their gradebook rows after the kill
    are still those of the first run."""
    after = killed["after_kill"]
    return [s for s in ROTATION if of(after, s) == of(batch["scores"], s)]


def test_two_at_a_time_gives_the_grades_of_one_at_a_time(batch, killed) -> None:
    # the notebooks the rerun graded one at a time got the scores they got two at a time,
    # score by score as the gradebook holds them; at least one of them loses points
    alone = regraded(batch, killed)
    assert alone and "1 at a time" in killed["rerun"].stdout, killed["rerun"].stdout
    for student in alone:
        assert of(killed["final"], student) == of(batch["scores"], ROTATION[student]), student
    assert {ROTATION[s] for s in alone} - {"b_correct"}, alone
    # and the grades are the ones the answers deserve (not two runs agreeing on a wrong one):
    # the correct one, two at a time, every point of every graded cell (what one at a time
    # gives the solution: tests/test_grading_e2e.py, the batch graded with --jobs 1), the
    # others what their mistakes cost
    points = {t.grade_id: float(t.points) for t in Assignment.load(SOURCE).tests}
    full = of(batch["scores"], "b_correct")
    assert {g: s for g, s in full.items() if g in points} == points  # full marks
    for student in STUDENTS:
        assert set(of(batch["scores"], student)) == set(full)  # the same cells graded

    def lost(student: str) -> set[str]:
        return {g for g, score in of(batch["scores"], student).items() if score != full[g]}

    assert lost("d_textbook_log") == {
        "log_so3_tiny",
        "log_so3_near_pi",
        "log_so3_at_pi",
        "log_so3_rounding",
    }
    assert {"hat_generic", "hat_special"} <= lost("f_hat_transposed")
    assert not any(g.startswith("log") for g in lost("f_hat_transposed"))
    assert "2 at a time" in batch["parallel"].stdout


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


def test_a_killed_run_or_worker_loses_nothing_and_a_rerun_grades_what_is_left(
    batch, killed
) -> None:
    """1. The worker killed: its submission fails, named with the signal, and the run goes on
    grading. 2. The run killed once it has recorded a grade, before it has finished: every
    recorded grade stays, what was not graded to the end keeps its rows of before in the
    gradebook (the one writer, the grading process, never got it; a worker never writes there)
    and is not credited, no process or pending result is left. 3. The rerun grades exactly
    what is left, and then every grade is the one its notebook deserves."""
    out, expected = killed["killed_out"], killed["expected"]
    failed = [s for s in ROTATION if f"{s}: COULD NOT BE GRADED" in out]
    assert len(failed) == 1 and "the grading worker was killed by signal 9" in out, out
    graded = [s for s in ROTATION if f"{s}: graded, " in out]
    assert graded and out.index(" COULD NOT BE GRADED") < out.rindex(": graded, "), out
    assert killed["at_work"], "the run was killed while a submission was being graded"
    after = killed["after_kill"]
    left = regraded(batch, killed)
    for student in ROTATION:  # the old rows or the new ones, nothing in between
        if student not in left:
            assert of(after, student) == of(expected, student), student
    assert set(graded) <= set(ROTATION) - set(left) and failed[0] in left
    assert len(left) > len(failed), "the run was killed before it had handled all"
    for hostile in HOSTILE:
        assert of(after, hostile) == of(batch["scores"], hostile)  # still graded
    assert not killed["left_by_kill"]

    rerun = killed["rerun"]
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    todo = f"{len(left)} submission(s) to grade, 1 at a time; "
    todo += f"{len(STUDENTS) - len(left)} already graded as submitted"
    assert todo in rerun.stdout, rerun.stdout
    assert [s for s in STUDENTS if f"{s}: graded, " in rerun.stdout] == left, rerun.stdout
    assert killed["final"] == expected
    statuses = {s: e["status"] for s, e in killed["report"]["students"].items()}
    assert statuses == dict.fromkeys(STUDENTS, "graded")
    assert not killed["left_by_rerun"]
