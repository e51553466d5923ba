"""Cost of the class report (`course.py report`) for a generated class.

A copy of the course is released (``grading_cost.released_course``); then a class of n
students is generated into its gradebook with nbgrader's ``Gradebook`` API (a submission per
student, a score per graded cell drawn at random: each student has an ability, each cell a
difficulty), the folders the status is read from (submitted/, autograded/) and autograde's
report with a verdict per graded cell (failed ones with a kind of failure drawn from a few).
A few students are left without submission (missing) or ungraded. The report command then
runs in the copy, as ``make report`` does, and is timed on the clock.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.grading_cost import ASSIGNMENT, COURSE_ID, _course_py, released_course

KINDS = ("error above tolerance", "NaN or infinity", "raised ZeroDivisionError", "timed out")


@dataclass
class ReportCost:
    students: int
    questions: int
    generate: float  # seconds to generate the gradebook data (not part of the report)
    report: float  # seconds of `course.py report`, the whole command
    html_bytes: int
    json_bytes: int


def generate(course: Path, n: int, rng: np.random.Generator) -> int:
    """n students in the copy's gradebook, folders and grading records; returns the number
    of graded questions."""
    from nbgrader.api import Gradebook

    from grader.autograde import MARKER, tree_hash

    url = f"sqlite:///{course / 'grader' / 'gradebook.db'}"
    submitted, autograded = course / "grader" / "submitted", course / "grader" / "autograded"
    records = course / "grader" / "reports" / "records" / ASSIGNMENT
    with Gradebook(url, COURSE_ID) as gb:
        notebook = gb.find_assignment(ASSIGNMENT).notebooks[0]
        cells = [(c.name, float(c.max_score)) for c in notebook.grade_cells if c.max_score]
        difficulty = rng.uniform(-1.5, 1.5, len(cells))
        for k in range(n):
            student = f"s{k:04d}"
            gb.update_or_create_student(student)
            if k % 50 == 7:  # missing: in the gradebook, nothing submitted
                continue
            (submitted / student / ASSIGNMENT).mkdir(parents=True)
            if k % 50 == 13:  # ungraded: submitted, not graded
                continue
            folder = autograded / student / ASSIGNMENT
            folder.mkdir(parents=True)
            (folder / f"{notebook.name}.ipynb").write_text("{}")
            submission = gb.add_submission(ASSIGNMENT, student)
            ability = rng.normal(0.5, 1.0)
            verdicts = {}
            by_name = {g.name: g for g in submission.notebooks[0].grades}
            for (name, points), hard in zip(cells, difficulty, strict=True):
                passed = rng.random() < 1 / (1 + np.exp(hard - ability))
                by_name[name].auto_score = points if passed else 0.0
                failure = None if passed else KINDS[int(rng.integers(len(KINDS)))]
                verdicts[name] = {
                    "grade_id": name,
                    "function": name.rsplit("_", 1)[0],
                    "regime": name,
                    "status": "passed" if passed else "failed",
                    "failure": failure,
                    "public_message": None if passed else f"{name}: {failure}",
                }
            gb.db.commit()
            marker = {
                "submission_id": submission.id,
                "submission_hash": tree_hash([submitted / student / ASSIGNMENT]),
                "grading_hash": "",
                "finished": "2026-01-01T00:00:00+00:00",
            }
            (folder / MARKER).write_text(json.dumps(marker))
            record = {"cells": verdicts, "faults": [], "grader_outputs": []}
            (records / student).mkdir(parents=True)
            (records / student / f"{notebook.name}.json").write_text(json.dumps(record))
    return len(cells)


def report_cost(n: int, seed: int = 20261215) -> ReportCost:
    """Generate a class of n in a copy of the course and time `course.py report` on it."""
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        course = released_course(Path(tmp))
        start = time.perf_counter()
        questions = generate(course, n, np.random.default_rng(seed))
        generated = time.perf_counter() - start
        start = time.perf_counter()
        result = _course_py(course, "report", ASSIGNMENT)
        seconds = time.perf_counter() - start
        if result.returncode != 0:
            raise RuntimeError(f"report failed:\n{result.stdout}\n{result.stderr}")
        reports = course / "grader" / "reports"
        return ReportCost(
            students=n,
            questions=questions,
            generate=generated,
            report=seconds,
            html_bytes=(reports / f"class-{ASSIGNMENT}.html").stat().st_size,
            json_bytes=(reports / f"class-{ASSIGNMENT}.json").stat().st_size,
        )
