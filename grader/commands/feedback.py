"""``course.py feedback [assignment]``: feedback HTML of every graded submission into
grader/feedback/<student>/<assignment>/ (nbgrader's ``GenerateFeedback`` with the course's
preprocessors and template: no hidden tests, no expected values, a summary at the top), with
MathJax copied beside it."""

from __future__ import annotations

from grader.commands import last_error
from grader.course import Course
from grader.feedback import copy_mathjax
from grader.ledger import Ledger


def feedback_app(course: Course):
    """nbgrader's GenerateFeedback on the course's configuration, made once per command and
    started once per student (``generate_feedback``).

    nbgrader's ``BaseConverter.start`` (0.9.6) makes a new HTML exporter at every start, and
    each new exporter compiles the feedback page's Jinja templates again (about 0.2 s of CPU
    per student). This app makes its exporter, with the app's preprocessors registered, at its
    first start and keeps it for the next students, as one nbgrader run over several students
    does; the rest of ``start`` is nbgrader's.

    ``NbGraderAPI.generate_feedback`` would do the same but resets the HTML exporter's
    template to nbgrader's own; the course's (``HTMLExporter.template_file``) extends it
    with the summary."""
    import os

    from nbconvert.writers import FilesWriter
    from nbgrader.converters import GenerateFeedback

    class GenerateFeedbackKeepingItsExporter(GenerateFeedback):
        kept = None  # the exporter, once made

        def start(self) -> None:
            self.init_notebooks()
            self.writer = FilesWriter(parent=self, config=self.config)
            if self.kept is None:
                self.kept = self.exporter_class(parent=self, config=self.config)
                for preprocessor in self.preprocessors:
                    self.kept.register_preprocessor(preprocessor)
            self.exporter = self.kept
            here = os.getcwd()
            os.chdir(self.coursedir.root)
            try:
                self.convert_notebooks()
            finally:
                os.chdir(here)

    app = GenerateFeedbackKeepingItsExporter(coursedir=course.coursedir, parent=course.api)
    app.force = True
    return app


def generate_feedback(app, assignment: str, student: str) -> dict:
    """The feedback of one student by ``app`` (``feedback_app``): nbgrader's result dict
    (success, log, error)."""
    from nbgrader.utils import capture_log, temp_attrs

    with temp_attrs(app.coursedir, assignment_id=assignment, student_id=student):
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
    app = feedback_app(course) if students else None
    for student in students:
        result = generate_feedback(app, assignment, student)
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
