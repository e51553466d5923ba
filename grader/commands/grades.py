"""``course.py grades [assignment]``: grader/grades.csv and grader/grades-by-question.csv, then
the class report of each assignment.

``grades.csv`` is nbgrader's CSV export plus a ``status`` column, a ``late`` column (how late,
``grader/deadlines.py``) and a ``review`` column (why a human should read the submission before
the grade stands); the scores of a submission that is not graded read its status, not 0.
``grades-by-question.csv`` has a row per student and graded cell: ``student, assignment,
notebook, grade_id, score, max_score, status`` and the assignment's ``raw_score``,
``late_penalty`` and ``final_score``. Both read the ledger of each assignment, built once and
handed to the report. Before the export the due dates, extensions, submission times and late
penalties are written into the gradebook (nbgrader's fields), so nbgrader's ``raw_score``,
``late_submission_penalty`` and ``score`` columns carry them. With a roster
(``grader/roster.csv``, ``grader/lms.py``) it also writes ``grader/grades-canvas.csv`` and
``grader/grades-moodle.csv`` and names every student the roster and the gradebook disagree on.
"""

from __future__ import annotations

import csv
from pathlib import Path

from grader.commands import report
from grader.course import Course
from grader.ledger import Ledger
from grader.verdicts import Status

BY_QUESTION = [
    "student",
    "assignment",
    "notebook",
    "grade_id",
    "score",
    "max_score",
    "status",
    "raw_score",
    "late_penalty",
    "final_score",
]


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
        assignments = [a.name for a in gb.assignments if assignment in (None, a.name)]
    ledgers = {name: Ledger.build(course, name) for name in assignments}
    status = 0
    with course.gradebook() as gb:
        for ledger in ledgers.values():
            status |= ledger.apply_deadlines(gb)
        exporter = CsvExportPlugin(config=course.config)
        exporter.to = str(totals)
        if assignment:
            exporter.assignment = [assignment]
        exporter.export(gb)
        status |= export_lms(course, gb, ledgers, assignment)
    rows = question_rows(ledgers)
    _add_status_column(totals, ledgers)
    with by_question.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(BY_QUESTION)
        writer.writerows(rows)
    print(f"wrote {totals.relative_to(course.root)} and {by_question.relative_to(course.root)}")
    for name, ledger in ledgers.items():
        status |= report.run(course, name, ledger)
    return status


def question_rows(ledgers: dict[str, Ledger]) -> list[list[str]]:
    """The rows of grades-by-question.csv (BY_QUESTION), per assignment, student and cell."""
    rows = []
    for name, ledger in ledgers.items():
        for student in sorted(ledger.known):
            entry = ledger.entries[student]
            totals = [
                _score(ledger.score(student), entry.status),
                _score(ledger.penalty(student), entry.status),
                _score(ledger.final_score(student), entry.status),
            ]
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
                        *totals,
                    ]
                )
    return rows


def export_lms(course: Course, gb, ledgers: dict[str, Ledger], assignment: str | None) -> int:
    """Canvas's and Moodle's CSV files from the roster, if there is one; every student the
    roster and the gradebook disagree on named."""
    from grader import lms

    roster = course.grader / lms.ROSTER
    if not roster.is_file():
        print(f"no roster ({roster.relative_to(course.root)}): no Canvas or Moodle file")
        return 0
    graded = {n: {s for s, e in led.entries.items() if e.graded} for n, led in ledgers.items()}
    status = 0
    for plugin, file in (
        (lms.CanvasExport, "grades-canvas.csv"),
        (lms.MoodleExport, "grades-moodle.csv"),
    ):
        exporter = plugin(config=course.config, roster=str(roster), to=str(course.grader / file))
        exporter.graded = graded
        if assignment:
            exporter.assignment = [assignment]
        try:
            exporter.export(gb)
        except lms.RosterError as error:
            print(f"error: {error}")
            return 1
        print(f"wrote {(course.grader / file).relative_to(course.root)}")
    for problem in exporter.mismatches(gb):
        print(f"roster: {problem}")
    return status


def _add_status_column(path: Path, ledgers: dict[str, Ledger]) -> None:
    """Add status and review columns to nbgrader's export; scores of ungraded submissions become
    text."""
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    fields = [*rows[0].keys(), "status", "late", "review"]
    for row in rows:
        ledger = ledgers[row["assignment"]]
        entry = ledger.entries.get(row["student_id"])
        status = entry.status if entry is not None else Status.MISSING
        row["status"] = str(status)
        late = entry.late if entry is not None and entry.graded else None
        row["late"] = late.words() if late is not None and late.due is not None else ""
        row["review"] = ledger.review(row["student_id"])
        if status != Status.GRADED:
            for key in ("raw_score", "late_submission_penalty", "score"):
                row[key] = str(status)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
