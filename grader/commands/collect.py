"""``course.py collect [assignment]``: the newest submission of every student from nbgrader's
exchange (``collect``) into grader/submitted/<student>/<assignment>/, where autograde reads
them; a submission already collected is replaced by a newer one."""

from __future__ import annotations

import sys

from grader.commands import last_error, shown
from grader.commands.publish import close
from grader.course import Course


def submission_times(course: Course, assignment: str) -> dict[str, str]:
    """{student: the time of its submission as nbgrader wrote it} (empty for a submission
    copied by hand without one)."""
    times = {}
    for student in course.submitted_students(assignment):
        stamp = course.folder("submitted") / student / assignment / "timestamp.txt"
        times[student] = stamp.read_text().strip() if stamp.is_file() else ""
    return times


def run(course: Course, assignment: str) -> int:
    """Collect the exchange's submissions of ``assignment``."""
    close(course)
    before = submission_times(course, assignment)
    result = course.api.collect(assignment, update=True)
    if not result["success"]:
        print(f"collect of {assignment} failed: {last_error(result)}", file=sys.stderr)
        return 1
    after = submission_times(course, assignment)
    changed = [s for s in after if before.get(s) != after[s]]
    for student in changed:
        what = "updated" if student in before else "collected"
        print(f"{student}: {what} (submitted {after[student]})")
    folder = shown(course.folder("submitted"), course.root)
    print(f"{len(changed)} new or newer submission(s) of {assignment} under {folder}/")
    return 0
