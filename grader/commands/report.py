"""``course.py report [assignment]``: the class report, grader/reports/class-<assignment>.html
and .json (``grader/report.py``), from the ledger."""

from __future__ import annotations

import sys

from grader import report as class_report
from grader.commands import shown
from grader.course import Course
from grader.ledger import Ledger


def run(course: Course, assignment: str, ledger: Ledger | None = None) -> int:
    """The class report of ``assignment`` (from ``ledger`` when the caller has it)."""
    from nbgrader.api import MissingEntry

    if ledger is None:
        try:
            ledger = Ledger.build(course, assignment)
        except MissingEntry:
            print(f"{assignment} is not in the gradebook: no report", file=sys.stderr)
            return 1
    paths = class_report.write(ledger.class_data(), course.reports)
    print(f"class report: {', '.join(shown(p, course.root) for p in paths)}")
    return 0
