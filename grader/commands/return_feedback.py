"""``course.py return-feedback [assignment]``: the feedback of every graded submission that came
through nbgrader's exchange back into it (``release_feedback``), where each student fetches
their own.

nbgrader hands a student the HTML page alone, not the MathJax copy next to it, so the page
returned is the same page with MathJax inside it (``feedback.self_contained``): its math renders
offline wherever the student opens it. Those pages are written to
grader/feedback-exchange/<student>/<assignment>/ and released from there.
"""

from __future__ import annotations

import shutil

from grader.commands import last_error, shown
from grader.course import Course
from grader.feedback import self_contained
from grader.ledger import Ledger


def run(course: Course, assignment: str, ledger: Ledger | None = None) -> int:
    """Return the feedback of ``assignment`` through the exchange."""
    from nbgrader.api import MissingEntry
    from nbgrader.utils import temp_attrs

    try:
        ledger = ledger or Ledger.build(course, assignment)
    except MissingEntry:
        ledger = None
    feedback, staging = course.folder("feedback"), course.grader / "feedback-exchange"
    returned, by_hand = [], []
    for student in course.submitted_students(assignment):
        source = feedback / student / assignment
        if ledger is None or not ledger.entries[student].graded or not source.is_dir():
            continue
        if not (source / "submission_secret.txt").is_file():
            by_hand.append(student)  # copied into submitted/ by hand: no one to return to
            continue
        target = staging / student / assignment
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        for name in ("timestamp.txt", "submission_secret.txt"):
            shutil.copy(source / name, target / name)
        for page in sorted(source.glob("*.html")):
            (target / page.name).write_text(self_contained(page.read_text()))
        returned.append(student)
    if not returned:
        print(f"no feedback of {assignment} to return: run `course.py feedback` first?")
        return 0
    with temp_attrs(course.coursedir, feedback_directory=shown(staging, course.root)):
        failed = []
        for student in returned:
            result = course.api.release_feedback(assignment, student)
            if result["success"]:
                print(f"{student}: feedback returned")
            else:
                failed.append(student)
                print(f"{student}: return of the feedback FAILED: {last_error(result)}")
    if by_hand:
        print(f"not through the exchange (no submission secret): {', '.join(by_hand)}")
    print(f"feedback of {len(returned) - len(failed)} student(s) in the exchange")
    return 1 if failed else 0
