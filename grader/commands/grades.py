"""``course.py grades [assignment]``: grader/grades.csv and grader/grades-by-question.csv, then
the class report of each assignment.

``grades.csv`` is nbgrader's CSV export plus a ``status`` column and a ``review`` column (why a
human should read the submission before the grade stands); the scores of a submission that is
not graded read its status, not 0. ``grades-by-question.csv`` has a row per student and graded
cell: ``student, assignment, notebook, grade_id, score, max_score, status``. Both read the
ledger of each assignment, built once and handed to the report.
"""

from __future__ import annotations

import csv
from pathlib import Path

from grader.commands import report
from grader.course import Course
from grader.ledger import Ledger
from grader.verdicts import Status

BY_QUESTION = ["student", "assignment", "notebook", "grade_id", "score", "max_score", "status"]


def _score(score: float | None, status: Status) -> str:
    """A score as written in the CSV files: the number only for a graded submission."""
    if status != Status.GRADED:
        return str(status)
    return f"{score or 0:g}"


def run(course: Course, assignment: str | None) -> int:
    """grades.csv (nbgrader's CSV export, plus status and review) and grades-by-question.csv
    for ``assignment`` (None: every assignment of the gradebook), then the class reports."""
    from nbgrader.plugins.export import CsvExportPlugin

    totals = course.grader / "grades.csv"
    by_question = course.grader / "grades-by-question.csv"
    with course.gradebook() as gb:
        exporter = CsvExportPlugin(config=course.config)
        exporter.to = str(totals)
        if assignment:
            exporter.assignment = [assignment]
        exporter.export(gb)
        assignments = [a.name for a in gb.assignments if assignment in (None, a.name)]
    ledgers = {name: Ledger.build(course, name) for name in assignments}
    rows = []
    for name, ledger in ledgers.items():
        for student in sorted(ledger.known):
            entry = ledger.entries[student]
            for q in ledger.questions:
                score = entry.grades.get((q.notebook, q.grade_id))
                rows.append(
                    [
                        student,
                        name,
                        q.notebook,
                        q.grade_id,
                        _score(score, entry.status),
                        f"{q.max_score:g}",
                        str(entry.status),
                    ]
                )
    _add_status_column(totals, ledgers)
    with by_question.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(BY_QUESTION)
        writer.writerows(rows)
    print(f"wrote {totals.relative_to(course.root)} and {by_question.relative_to(course.root)}")
    status = 0
    for name, ledger in ledgers.items():
        status |= report.run(course, name, ledger)
    return status


def _add_status_column(path: Path, ledgers: dict[str, Ledger]) -> None:
    """Add status and review columns to nbgrader's export; scores of ungraded submissions become
    text."""
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    fields = [*rows[0].keys(), "status", "review"]
    for row in rows:
        ledger = ledgers[row["assignment"]]
        entry = ledger.entries.get(row["student_id"])
        status = entry.status if entry is not None else Status.MISSING
        row["status"] = str(status)
        row["review"] = ledger.review(row["student_id"])
        if status != Status.GRADED:
            for key in ("raw_score", "late_submission_penalty", "score"):
                row[key] = str(status)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
