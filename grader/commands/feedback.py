"""``course.py feedback [assignment]``: feedback HTML of every graded submission into
grader/feedback/<student>/<assignment>/ (nbgrader's ``GenerateFeedback`` with the course's
preprocessors and template: no hidden tests, no expected values, a summary at the top), with
MathJax copied beside it."""

from __future__ import annotations

from grader.commands import last_error
from grader.course import Course
from grader.feedback import copy_mathjax
from grader.ledger import Ledger


def generate_feedback(course: Course, assignment: str, student: str) -> dict:
    """nbgrader's GenerateFeedback for one student, with the configuration as it is.

    ``NbGraderAPI.generate_feedback`` would do the same but resets the HTML exporter's
    template to nbgrader's own; the course's (``HTMLExporter.template_file``) extends it
    with the summary."""
    from nbgrader.converters import GenerateFeedback
    from nbgrader.utils import capture_log, temp_attrs

    with temp_attrs(course.coursedir, assignment_id=assignment, student_id=student):
        app = GenerateFeedback(coursedir=course.coursedir, parent=course.api)
        app.force = True
        return capture_log(app)


def lateness(ledger: Ledger, students: list[str]) -> dict[str, str]:
    """Per student with a due date, how late the submission was and what it cost, in words
    (e.g. "2 h 5 min late: 3 point(s) off", "on time")."""
    found = {}
    for student in students:
        late = ledger.entries[student].late
        if late is None or late.due is None:
            continue
        text = late.words()
        if late.penalty and not late.error:
            text += f": {late.penalty:g} point(s) off"
        found[student] = text
    return found


def run(course: Course, assignment: str, ledger: Ledger | None = None) -> int:
    """Feedback HTML for every graded submission (hidden tests stripped by the config)."""
    from nbgrader.api import MissingEntry

    try:
        ledger = ledger or Ledger.build(course, assignment)
        students = [s for s in ledger.submitted() if ledger.entries[s].graded]
    except MissingEntry:
        students = []
    if students:  # the penalties into the gradebook (nbgrader's line), the lateness in words
        with course.gradebook() as gb:
            ledger.apply_deadlines(gb)
        course.config.FeedbackSummary.lateness = lateness(ledger, students)
    failed = []
    for student in students:
        result = generate_feedback(course, assignment, student)
        if result["success"]:
            copy_mathjax(course.folder("feedback") / student / assignment)
            print(f"{student}: feedback written")
        else:
            failed.append(student)
            print(f"{student}: feedback FAILED: {last_error(result)}")
    out = course.folder("feedback")
    print(
        f"feedback for {len(students) - len(failed)} student(s) under "
        f"{out.relative_to(course.root)}/<student>/{assignment}/"
    )
    return 1 if failed else 0
