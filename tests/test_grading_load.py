"""A grade does not depend on how busy the grading machine is: an honest submission that prints
200 MB and whose function now and then computes for half of its per-call CPU limit is graded
with `course.py autograde --jobs 1` (sandbox on, the course's limits; the CPU limit per call
smaller, so the slow calls cost less) once as the machine is, and once more with a CPU-bound
process beside it (one per core would make the busy run as long as the rest of the suite's
worker); every score must be the same, and full, both times. (A plain correct submission
graded beside a busy one, every point and no finding: tests/test_grading_parallel.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbgrader.api import Gradebook

from tests.course_copy import copy_course, course_env, run_course, solution_code

PY = sys.executable
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
HOGS = 1  # CPU-bound processes beside the second run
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


def gradebook_scores(root: Path) -> dict[tuple[str, str], tuple[float, float]]:
    """(student, grade id) -> (score, max score), as the gradebook holds them."""
    with Gradebook(f"sqlite:///{root / 'grader' / 'gradebook.db'}") as gradebook:
        return {
            (submission.student_id, grade.name): (grade.score, grade.max_score)
            for submission in gradebook.assignment_submissions(ASSIGNMENT)
            for notebook in submission.notebooks
            for grade in notebook.grades
        }


def grade(root: Path) -> dict:
    """One autograde run of every submission (graded again if graded before): scores by
    (student, grade id), the report."""
    load = os.getloadavg()[0]
    start = time.monotonic()
    result = run_course(root, "autograde", ASSIGNMENT, "--regrade", "--jobs", "1", env=ENV)
    seconds = time.monotonic() - start
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((root / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())
    return {
        "scores": gradebook_scores(root),
        "students": report["students"],
        "seconds": seconds,
        "load_before": load,
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = copy_course(tmp_path_factory.mktemp("load"), with_solutions=True)
    release = run_course(root, "release", ASSIGNMENT, env=ENV)
    assert release.returncode == 0, release.stdout + release.stderr
    released = root / "grader" / "release" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    source = nbformat.read(root / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)
    submissions = {
        "loud_and_slow": {
            "hat_answer": PRINTS_A_LOT + answers["hat_answer"],
            "exp_so3_answer": answers["exp_so3_answer"] + SLOW_NOW_AND_THEN,
        },
    }
    for student, overrides in submissions.items():
        nb = nbformat.read(released, as_version=4)
        for cell in nb.cells:
            if cell.id in answers:
                cell.source = overrides.get(cell.id, answers[cell.id])
        folder = root / "grader" / "submitted" / student / ASSIGNMENT
        folder.mkdir(parents=True)
        nbformat.write(nb, folder / f"{NOTEBOOK}.ipynb")

    as_it_is = grade(root)
    # each in a session of its own, as the sandboxed kernels are: not sharing a scheduling
    # group (autogroup) with the grading process and its worker
    hogs = [
        subprocess.Popen(
            [PY, "-c", "while True: pass"], stdin=subprocess.DEVNULL, start_new_session=True
        )
        for _ in range(HOGS)
    ]
    try:  # (the hog computes from its start, while the run imports nbgrader)
        busy = grade(root)
        busy["hog_seconds"] = sum(cpu_seconds(hog.pid) for hog in hogs)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait(timeout=60)
    for name, run in (("as it is", as_it_is), ("busy", busy)):
        took = {s: e["seconds"] for s, e in run["students"].items()}
        figures = f"load {run['load_before']:.1f}, {run['seconds']:.0f} s"
        print(f"\n{name}: {figures}, per student {took}")
    return {"as_it_is": as_it_is, "busy": busy, "students": sorted(submissions)}


def test_the_second_run_had_the_machine_busy(runs) -> None:
    busy = runs["busy"]
    # the hog computed for at least a quarter of a core for the whole run (it gets a core on
    # an idle machine, less when the machine is busy already)
    assert busy["hog_seconds"] > 0.25 * busy["seconds"], busy["hog_seconds"]


def test_every_honest_submission_keeps_every_point_on_a_busy_machine(runs) -> None:
    as_it_is, busy = runs["as_it_is"], runs["busy"]
    for run in (as_it_is, busy):
        graded = {student for student, _ in run["scores"]}
        assert graded == set(runs["students"])
        for key, (score, max_score) in run["scores"].items():
            assert score == max_score, key
        for student in runs["students"]:
            entry = run["students"][student]
            assert entry["status"] == "graded" and entry["score"] == entry["max_score"] == 28
    assert busy["scores"] == as_it_is["scores"]  # score by score


def test_the_only_finding_is_the_cut_output_both_times(runs) -> None:
    for run in (runs["as_it_is"], runs["busy"]):
        faults = {
            student: [fault["text"] for fault in run["students"][student]["faults"]]
            for student in runs["students"]
        }
        kinds = [fault["kind"] for fault in run["students"]["loud_and_slow"]["faults"]]
        assert kinds == ["output_cut"]
        assert faults == {"loud_and_slow": ["output of hat_answer cut (too long)"]}
