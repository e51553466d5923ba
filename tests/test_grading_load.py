"""A grade does not depend on how busy the grading machine is: an honest submission that prints
200 MB and whose function now and then computes for half of its per-call CPU limit is graded
with `course.py autograde --jobs 1` (sandbox on, the course's limits; the CPU limit per call
smaller, so the slow calls cost less) with a CPU-bound process beside it (one per core would make
the run as long as the rest of the suite's worker), and must get every point of the catalogue,
as at rest (what a correct submission earns there: the solution graded in the batch of
tests/test_grading_e2e.py). (A plain correct submission graded beside a busy one, every point
and no finding: tests/test_grading_parallel.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import nbformat
import pytest
from nbgrader.api import Gradebook

from grader.catalogue import Assignment
from tests.course_copy import copy_course, course_env, run_course, solution_code, submit

PY = sys.executable
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
SOURCE = Path(__file__).resolve().parents[1] / "notebooks" / ASSIGNMENT
STUDENT = "loud_and_slow"
CALL_LIMIT = 0.5  # seconds of CPU time per call (the course's default is 2)
ENV = course_env(SO3_CALL_TIME_LIMIT=str(CALL_LIMIT))

pytestmark = pytest.mark.slow

PRINTS_A_LOT = "for _ in range(200):\n    print('x' * 1_000_000)\n\n"
# right, and slow now and then: every tenth call computes for half the limit per call (on a
# busy machine such a call takes several times as long on the clock)
SLOW_NOW_AND_THEN = f"""

import time as _time

_calls = [0]
_quick_exp_so3 = exp_so3


def exp_so3(w):
    _calls[0] += 1
    if _calls[0] % 10 == 1:
        start = _time.process_time()
        while _time.process_time() - start < {CALL_LIMIT / 2}:
            pass
    return _quick_exp_so3(w)
"""


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (/proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Runnable(threading.Thread):
    """Counts the machine's runnable processes (/proc/stat's procs_running, this one's own
    read not counted) every quarter of a second until stopped."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.counts: list[int] = []
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.wait(0.25):
            for line in Path("/proc/stat").read_text().splitlines():
                if line.startswith("procs_running "):
                    self.counts.append(max(1, int(line.split()[1]) - 1))

    def mean(self) -> float:
        self.stopped.set()
        self.join()
        return sum(self.counts) / max(1, len(self.counts))


def gradebook_scores(root: Path) -> dict[tuple[str, str], tuple[float, float]]:
    """(student, grade id) -> (score, max score), as the gradebook holds them."""
    with Gradebook(f"sqlite:///{root / 'grader' / 'gradebook.db'}") as gradebook:
        return {
            (submission.student_id, grade.name): (grade.score, grade.max_score)
            for submission in gradebook.assignment_submissions(ASSIGNMENT)
            for notebook in submission.notebooks
            for grade in notebook.grades
        }


@pytest.fixture(scope="module")
def busy(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The submission graded once, a CPU-bound process beside it: its scores and report entry,
    the run's seconds, the hog's CPU seconds and whether it lasted, the runnable processes."""
    root = copy_course(tmp_path_factory.mktemp("load"), with_solutions=True)
    release = run_course(root, "release", ASSIGNMENT, env=ENV)
    assert release.returncode == 0, release.stdout + release.stderr
    source = nbformat.read(root / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)
    overrides = {
        "hat_answer": PRINTS_A_LOT + answers["hat_answer"],
        "exp_so3_answer": answers["exp_so3_answer"] + SLOW_NOW_AND_THEN,
    }
    submit(root, ASSIGNMENT, NOTEBOOK, STUDENT, answers, overrides)
    load = os.getloadavg()[0]
    # in a session of its own, as the sandboxed kernels are: not sharing a scheduling group
    # (autogroup) with the grading process and its worker; it computes from its start, while
    # the run imports nbgrader
    hog = subprocess.Popen(
        [PY, "-c", "while True: pass"], stdin=subprocess.DEVNULL, start_new_session=True
    )
    runnable = Runnable()
    runnable.start()
    try:
        start = time.monotonic()
        result = run_course(root, "autograde", ASSIGNMENT, "--jobs", "1", env=ENV)
        seconds = time.monotonic() - start
        hog_seconds = cpu_seconds(hog.pid)
        hog_lasted = hog.poll() is None
    finally:
        hog.kill()
        hog.wait(timeout=60)
        mean_runnable = runnable.mean()
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((root / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())
    entry = report["students"][STUDENT]
    print(
        f"\nbusy: load {load:.1f} before, {mean_runnable:.1f} runnable, {seconds:.0f} s "
        f"({entry.get('seconds')} s grading), the hog {hog_seconds:.1f} s of CPU"
    )
    return {
        "scores": gradebook_scores(root),
        "entry": entry,
        "seconds": seconds,
        "hog_seconds": hog_seconds,
        "hog_lasted": hog_lasted,
        "runnable": mean_runnable,
    }


def test_the_run_had_the_machine_busy(busy) -> None:
    # the hog computed all through the run and got at least a quarter of what a fair share of
    # the two cores among the runnable processes gives a process that is always runnable (a
    # core on an idle machine, a fraction on a busy one; a hog stopped, niced down or started
    # late gets far less)
    assert busy["hog_lasted"]
    cores = os.cpu_count() or 1
    share = min(1.0, cores / busy["runnable"])
    assert busy["hog_seconds"] > 0.25 * share * busy["seconds"], busy


def test_an_honest_submission_keeps_every_point_on_a_busy_machine(busy) -> None:
    points = {t.grade_id: float(t.points) for t in Assignment.load(SOURCE).tests}
    scores = {g: s for (student, g), s in busy["scores"].items() if student == STUDENT}
    assert {student for student, _ in busy["scores"]} == {STUDENT}
    assert all(score == max_score for score, max_score in scores.values()), scores
    assert {g: score for g, (score, _) in scores.items() if g in points} == points  # full marks
    entry = busy["entry"]
    assert entry["status"] == "graded"
    assert entry["score"] == entry["max_score"] == sum(points.values()) == 28


def test_the_only_finding_is_the_cut_output(busy) -> None:
    faults = busy["entry"]["faults"]
    assert [fault["kind"] for fault in faults] == ["output_cut"]
    assert [fault["text"] for fault in faults] == ["output of hat_answer cut (too long)"]
