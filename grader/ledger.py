"""The ledger: one record of each student's state in an assignment, built once per command.

From the gradebook (the assignment's structure, its students, every submission and grade: a
fixed number of queries for the whole class, not one per student), the course folders (the
submitted files' hash, autograde's commit marker, the last failed run) and the grading records
(``grader/records.py``), per student: its ``Status`` (graded, ungraded, missing), the hash of
its submission, the verdicts and faults the grader recorded, its grades and, read once when a
command needs them, the findings of its files (``grader/inspection.py``).

``grades``, ``report``, ``feedback``, ``return-feedback``, the CSV files' ``status`` and
``review`` columns and autograde's report read the ledger; nothing recomputes a status per row.
A graded submission is one whose autograded folder carries a marker (``.grading-run.json``)
with the id of the gradebook's submission row and the hash of the submitted files as they are
now (``grader/autograde.py`` says why).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from grader import deadlines, records, similarity
from grader.autograde import Outcome, read_json, read_marker, submission_hash
from grader.inspection import Findings, inspect
from grader.verdicts import Status, Verdict

if TYPE_CHECKING:
    from grader.course import Course
    from grader.report import ClassData

NOT_YET = "not graded yet (run autograde)"


@dataclass
class Question:
    """A graded cell of the gradebook: its notebook, grade id and points."""

    notebook: str
    grade_id: str
    max_score: float


@dataclass
class Entry:
    """One student's state in the assignment."""

    student: str
    status: Status
    submitted: bool = False
    submission_hash: str | None = None
    submission_id: str | None = None  # the gradebook's submission row, if any
    marker: dict = field(default_factory=dict)  # autograde's commit marker, if it stands
    grades: dict[tuple[str, str], float] = field(default_factory=dict)  # (notebook, grade id)
    verdicts: dict[str, Verdict] = field(default_factory=dict)  # by (prefixed) grade id
    verdict_notebooks: dict[str, str] = field(default_factory=dict)
    faults: list[dict] = field(default_factory=list)
    reason: str | None = None  # why it is not graded
    seconds: float | None = None
    last_run_failed: str | None = None  # a later run failed; the earlier grade stands
    late: deadlines.Late | None = None  # when it was submitted, and what lateness costs

    @property
    def graded(self) -> bool:
        return self.status == Status.GRADED


class Ledger:
    """The state of every student of the gradebook (and every submitter) in one assignment."""

    def __init__(self, course: Course, assignment: str) -> None:
        self.course, self.assignment = course, assignment
        self.questions: list[Question] = []
        self.notebooks: list[str] = []
        self.entries: dict[str, Entry] = {}
        self.known: set[str] = set()  # the students of the gradebook
        self._findings: dict[tuple[str, str | None], Findings] = {}
        self.deadlines = deadlines.load(course.grader / deadlines.FILE)

    @classmethod
    def build(cls, course: Course, assignment: str) -> Ledger:
        """The ledger of ``assignment`` as things stand (MissingEntry if it is not in the
        gradebook)."""
        ledger = cls(course, assignment)
        ledger.reload()
        return ledger

    # -- reading -----------------------------------------------------------------------------

    def reload(self, only: list[str] | None = None) -> None:
        """Read the state again (of the students ``only``, else of all); the findings of files
        that did not change are kept."""
        from nbgrader.api import (
            Grade,
            GradeCell,
            Notebook,
            SubmittedAssignment,
            SubmittedNotebook,
        )

        with self.course.gradebook() as gb:
            found = gb.find_assignment(self.assignment)
            if not self.questions:
                for notebook in found.notebooks:
                    self.notebooks.append(notebook.name)
                    for cell in notebook.grade_cells:
                        self.questions.append(
                            Question(notebook.name, cell.name, float(cell.max_score or 0))
                        )
            submissions = gb.db.query(SubmittedAssignment.id, SubmittedAssignment.student_id)
            submissions = submissions.filter(SubmittedAssignment.assignment_id == found.id)
            sa, sn = SubmittedAssignment, SubmittedNotebook
            grades = (
                gb.db.query(sa.student_id, Notebook.name, GradeCell.name, Grade.score)
                .join(sn, Grade.notebook_id == sn.id)
                .join(sa, sn.assignment_id == sa.id)
                .join(GradeCell, Grade.cell_id == GradeCell.id)
                .join(Notebook, GradeCell.notebook_id == Notebook.id)
                .filter(sa.assignment_id == found.id)
            )
            if only is not None:
                submissions = submissions.filter(SubmittedAssignment.student_id.in_(only))
                grades = grades.filter(SubmittedAssignment.student_id.in_(only))
            ids = dict(submissions.all())
            ids = {student: row_id for row_id, student in ids.items()}
            by_student: dict[str, dict[tuple[str, str], float]] = {}
            for student, notebook, cell, score in grades.all():
                by_student.setdefault(student, {})[(notebook, cell)] = float(score or 0)
            if only is None:
                self.known = {s.id for s in gb.students}
            else:
                self.known |= {s.id for s in gb.students if s.id in only}
            students = set(only) & self.known if only is not None else self.known
        submitted = set(self.course.submitted_students(self.assignment))
        if only is not None:
            submitted &= set(only)
        for student in sorted(students | submitted):
            self.entries[student] = self._entry(
                student, student in submitted, ids.get(student), by_student.get(student, {})
            )
        if only is None:
            self.entries = dict(sorted(self.entries.items()))

    def _entry(self, student: str, submitted: bool, row_id: str | None, grades: dict) -> Entry:
        if not submitted:
            return Entry(student, Status.MISSING, grades=grades, submission_id=row_id)
        hashed = submission_hash(self.course, self.assignment, student)
        entry = Entry(student, Status.UNGRADED, True, hashed, row_id, grades=grades)
        marker = read_marker(self.course.folder("autograded") / student / self.assignment)
        stands = (
            bool(marker)
            and row_id is not None
            and marker.get("submission_id") == row_id
            and marker.get("submission_hash") == hashed
        )
        failed = read_json(self.course.failure_path(self.assignment, student))
        if failed.get("submission_hash") != hashed:
            failed = {}  # about files submitted before
        if stands:
            if failed and failed.get("at", "") < marker.get("finished", ""):
                failed = {}  # graded since
            entry.status, entry.marker = Status.GRADED, marker
            entry.seconds = marker.get("seconds")
            entry.last_run_failed = failed.get("reason") if failed else None
            self._read_records(entry)
            folder = self.course.folder("submitted") / student / self.assignment
            raw = sum(grades.values())
            entry.late = deadlines.lateness(self.deadlines, self.assignment, student, folder, raw)
        elif failed:
            entry.reason, entry.seconds = failed["reason"], failed.get("seconds")
        else:
            entry.reason = NOT_YET
        return entry

    def _read_records(self, entry: Entry) -> None:
        """The verdicts and faults the grader recorded (grade ids prefixed by the notebook's
        name when the assignment has several)."""
        for name in self.notebooks:
            path = records.record_path(
                self.course.record_directory(), self.assignment, entry.student, name
            )
            record = records.read_record(path) or records.Record()
            prefix = self.prefix(name)
            for fault in record.faults:
                entry.faults.append({**fault, "text": prefix + fault["text"], "notebook": name})
            for grade_id, verdict in record.verdicts.items():
                entry.verdicts[prefix + grade_id] = verdict
                entry.verdict_notebooks[prefix + grade_id] = name

    def prefix(self, notebook: str) -> str:
        return "" if len(self.notebooks) == 1 else f"{notebook}: "

    def findings(self, student: str) -> Findings:
        """What inspecting the student's submitted files found (read once per version)."""
        entry = self.entries.get(student)
        if entry is None or not entry.submitted:
            return Findings()
        key = (student, entry.submission_hash)
        if key not in self._findings:
            folder = self.course.folder("submitted") / student / self.assignment
            released = lambda name: self.course.released_notebook(self.assignment, name)  # noqa: E731
            self._findings[key] = inspect(folder, self.notebooks, released)
        return self._findings[key]

    def answers(self, student: str) -> dict[str, str] | None:
        """The student's answer cells (cell id, prefixed as grade ids are, -> code), None
        when no submitted notebook can be read."""
        import nbformat

        cells: dict[str, str] = {}
        folder = self.course.folder("submitted") / student / self.assignment
        for name in self.notebooks:
            try:
                nb = nbformat.read(folder / f"{name}.ipynb", as_version=4)
            except Exception:  # noqa: BLE001 (a broken notebook has no answers to compare)
                continue
            for cell in nb.cells:
                meta = cell.get("metadata", {}).get("nbgrader", {})
                if cell.get("cell_type") == "code" and meta.get("solution"):
                    key = meta.get("grade_id") or cell.get("id") or ""
                    cells[self.prefix(name) + key] = cell.get("source", "")
        return cells or None

    def skeleton(self) -> dict[str, str]:
        """The released answer cells (cell id, prefixed -> code): boilerplate when comparing."""
        cells: dict[str, str] = {}
        for name in self.notebooks:
            try:
                nb = self.course.released_notebook(self.assignment, f"{name}.ipynb")
            except FileNotFoundError:
                continue
            for cell in nb.cells:
                meta = cell.metadata.get("nbgrader", {})
                if cell.cell_type == "code" and meta.get("solution"):
                    cells[self.prefix(name) + (meta.get("grade_id") or cell.id)] = cell.source
        return cells

    def similar(self) -> list[similarity.Pair]:
        """The pairs of submissions with similar answer cells (``grader/similarity.py``)."""
        found = [
            similarity.Answers(student, cells)
            for student in self.submitted()
            if (cells := self.answers(student)) is not None
        ]
        return similarity.similar(self.assignment, found, self.skeleton())

    def submitted(self) -> list[str]:
        return [s for s, e in self.entries.items() if e.submitted]

    # -- what a grading run changes ----------------------------------------------------------

    def record_outcome(self, outcome: Outcome) -> Entry:
        """After a grading run of one student: its failure noted (or cleared), its state read
        again."""
        student = outcome.student
        failure = self.course.failure_path(self.assignment, student)
        if outcome.graded:
            failure.unlink(missing_ok=True)
        else:
            from grader.commands import write_atomically

            failure.parent.mkdir(parents=True, exist_ok=True)
            record = {
                "reason": outcome.reason,
                "seconds": round(outcome.seconds, 1),
                "submission_hash": submission_hash(self.course, self.assignment, student),
                "at": datetime.now(UTC).isoformat(timespec="microseconds"),
            }
            write_atomically(failure, json.dumps(record) + "\n")
        self.reload(only=[student])
        return self.entries[student]

    # -- what the commands read --------------------------------------------------------------

    def apply_deadlines(self, gb) -> int:
        """The assignment's due date, and each graded submission's extension, time and penalty,
        into the gradebook ``gb`` (``grades`` and ``feedback`` do it before nbgrader reads
        it); a warning or an error per student printed (1 if there is an error)."""
        lates = {s: e.late for s, e in self.entries.items() if e.graded and e.late is not None}
        due = self.deadlines.due.get(self.assignment)
        if due is None:
            return 0  # no due date in grader/deadlines.toml: the gradebook is left as it is
        deadlines.to_gradebook(gb, self.assignment, due, lates)
        status = 0
        for student, late in sorted(lates.items()):
            if late.error:
                print(
                    f"error: {self.assignment}: {late.error}; no late penalty applied",
                    file=sys.stderr,
                )
                status = 1
            elif late.warning:
                print(f"warning: {self.assignment}: {late.warning}", file=sys.stderr)
            if late.penalty:
                print(
                    f"{student}: {self.assignment}: {late.words()}, {late.penalty:g} point(s) off"
                )
        return status

    def score(self, student: str) -> float:
        """The raw score: the sum of the student's grades, before any late penalty."""
        return sum(self.entries[student].grades.values())

    def penalty(self, student: str) -> float:
        """The late penalty of a graded submission (0 when on time or without a due date)."""
        late = self.entries[student].late
        return late.penalty if late is not None else 0.0

    def final_score(self, student: str) -> float:
        """The score that counts: raw score - late penalty (never below 0)."""
        return max(0.0, self.score(student) - self.penalty(student))

    @property
    def max_score(self) -> float:
        return sum(q.max_score for q in self.questions)

    def report_entry(self, student: str) -> dict:
        """What autograde's report says of one submitted student: the findings of its files,
        and either its grade with what the grader recorded or why it is not graded."""
        entry, found = self.entries[student], self.findings(student)
        report: dict = {
            "problems": list(found.problems),
            "tampering": list(found.tampering),
            "suspicious": list(found.suspicious),
        }
        if entry.graded:
            report.update(
                status=Status.GRADED,
                seconds=entry.seconds,
                score=self.score(student),
                max_score=self.max_score,
                faults=entry.faults,
                cells={
                    g: {**v.to_dict(), "notebook": entry.verdict_notebooks[g]}
                    for g, v in entry.verdicts.items()
                },
            )
            if entry.last_run_failed:
                report["last_run_failed"] = entry.last_run_failed
            return report
        report.update(
            status=Status.UNGRADED, seconds=entry.seconds, score=None, reason=entry.reason
        )
        return report

    def review(self, student: str) -> str:
        """Why a human should read this submission before the grade stands, or "": tampering
        with locked cells, rejected results, suspicious code (counts; details in the report)."""
        entry = self.entries.get(student)
        if entry is None or not entry.graded:
            return ""
        found = self.findings(student)
        rejected = sum(1 for v in entry.verdicts.values() if v.status == Status.REJECTED)
        reasons = [
            (len(found.tampering), "tampering"),
            (rejected, "results rejected"),
            (len(found.suspicious), "suspicious code"),
        ]
        found_reasons = [f"{what} ({count})" for count, what in reasons if count]
        if entry.late is not None and entry.late.error:
            found_reasons.append("submission time unreadable")
        elif entry.late is not None and entry.late.warning:
            found_reasons.append("no submission time from the exchange")
        return "; ".join(found_reasons)

    def class_data(self) -> ClassData:
        """What the class report reads: the graded questions (gradebook and catalogue) and,
        for every student of the gradebook, the status, the scores and what was recorded."""
        from grader import report
        from grader.catalogue import CatalogueError

        try:
            catalogue = self.course.assignment(self.assignment)
        except CatalogueError:
            catalogue = None
        questions = []
        for q in self.questions:
            if not q.max_score:
                continue
            test = catalogue.test(q.grade_id) if catalogue else None
            questions.append(
                report.Question(
                    grade_id=self.prefix(q.notebook) + q.grade_id,
                    max_score=q.max_score,
                    function=test.function if test else "",
                    regime=test.regime if test else "",
                    book=test.book if test else None,
                    book_page=test.book_page if test else None,
                )
            )
        students = []
        for student, entry in self.entries.items():
            if student not in self.known:
                continue
            scores = {self.prefix(nb) + g: s for (nb, g), s in entry.grades.items()}
            found = self.findings(student)
            students.append(
                report.Student(
                    student_id=student,
                    status=entry.status,
                    scores=scores,
                    verdicts=entry.verdicts if entry.graded else {},
                    faults=entry.faults if entry.graded else [],
                    problems=found.problems,
                    tampering=found.tampering,
                    suspicious=found.suspicious,
                    reason=entry.reason,
                )
            )
        late = {
            student: {
                "raw_score": self.score(student),
                "penalty": self.penalty(student),
                "final_score": self.final_score(student),
                **entry.late.to_dict(),
            }
            for student, entry in self.entries.items()
            if student in self.known and entry.graded and entry.late is not None
            if entry.late.due is not None
        }
        similar = [pair.to_dict() for pair in self.similar()]
        return report.ClassData(self.assignment, questions, students, similar=similar, late=late)
