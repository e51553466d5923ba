"""Grades in the files Canvas and Moodle import, through nbgrader's export plugin interface.

The roster (``grader/roster.csv``, the instructor's; example ``grader/roster.example.csv``) has
a row per student: ``student_id`` (as in the gradebook: the hub login), ``lms_id`` (the LMS's
id of the student), ``name``, ``section``. The score of an assignment is the final score
(raw score - late penalty, as nbgrader's own CSV export computes it); a submission that is not
graded, or none, leaves the cell empty (the LMS then changes nothing).

- Canvas (its gradebook import): ``Student, ID, SIS User ID, SIS Login ID, Section``, then a
  column per assignment; the second row is ``Points Possible`` with each assignment's points.
  ``ID`` is the roster's ``lms_id``, ``SIS Login ID`` the gradebook's student id.
- Moodle (grade import from CSV): ``ID number`` (map it to the user field "ID number" when
  importing: the roster's ``lms_id``), ``Full name``, then a column per assignment.

A student in the gradebook but not on the roster, and one on the roster without a submission,
are reported by name (``Export.mismatches``), never dropped silently.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from nbgrader.plugins import ExportPlugin
from traitlets import Unicode

ROSTER = "roster.csv"
ROSTER_COLUMNS = ("student_id", "lms_id", "name", "section")


class RosterError(ValueError):
    """A roster that cannot be read (the message names the file and the row)."""


@dataclass(frozen=True)
class Member:
    student_id: str
    lms_id: str
    name: str
    section: str


def read_roster(path: Path) -> dict[str, Member]:
    """The roster by gradebook student id."""
    with path.open(newline="", encoding="utf-8-sig") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in ROSTER_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise RosterError(f"{path}: missing columns {missing} (needs {list(ROSTER_COLUMNS)})")
        found: dict[str, Member] = {}
        for line, row in enumerate(reader, start=2):
            member = Member(*(str(row[c] or "").strip() for c in ROSTER_COLUMNS))
            if not member.student_id or not member.lms_id:
                raise RosterError(f"{path}, line {line}: student_id and lms_id are needed")
            if member.student_id in found:
                raise RosterError(f"{path}, line {line}: {member.student_id} appears twice")
            found[member.student_id] = member
    return found


class _LmsExport(ExportPlugin):
    """Common part: final scores per (student, assignment) from the gradebook, the roster."""

    roster = Unicode("", help="the roster CSV (student_id, lms_id, name, section)").tag(config=True)
    # {assignment: the students whose submission is graded as it is} (the ledger's; None: every
    # submission of the gradebook counts)
    graded: dict[str, set[str]] | None = None

    def scores(self, gradebook) -> tuple[list[tuple[str, float]], dict[str, dict[str, float]]]:
        """([(assignment, max score)], {student: {assignment: final score}}) of the graded
        submissions (``graded``: students whose submission is graded, by assignment)."""
        assignments = [
            (a.name, float(a.max_score or 0))
            for a in gradebook.assignments
            if not self.assignment or a.name in self.assignment
        ]
        found: dict[str, dict[str, float]] = {}
        for name, _ in assignments:
            for submission in gradebook.assignment_submissions(name):
                student = submission.student.id
                if self.student and student not in self.student:
                    continue
                if self.graded is not None and student not in self.graded.get(name, set()):
                    continue
                final = max(0.0, submission.score - submission.late_submission_penalty)
                found.setdefault(student, {})[name] = final
        return assignments, found

    def mismatches(self, gradebook) -> list[str]:
        """Students in the gradebook not on the roster, and on the roster without a submission,
        by name."""
        members = read_roster(Path(self.roster))
        known = {s.id for s in gradebook.students}
        _, scores = self.scores(gradebook)
        problems = [
            f"{student}: in the gradebook but not on the roster ({self.roster}): no LMS row"
            for student in sorted(known - set(members))
        ]
        problems += [
            f"{m.name or m.student_id} ({m.student_id}): on the roster, no graded submission"
            for m in members.values()
            if m.student_id not in scores
        ]
        return problems

    def rows(self, gradebook) -> tuple[list[tuple[str, float]], list[tuple[Member, dict]]]:
        members = read_roster(Path(self.roster))
        assignments, scores = self.scores(gradebook)
        return assignments, [(m, scores.get(m.student_id, {})) for m in members.values()]


def _score(scores: dict[str, float], name: str) -> str:
    return f"{scores[name]:g}" if name in scores else ""


class CanvasExport(_LmsExport):
    """Canvas's gradebook CSV."""

    def export(self, gradebook) -> None:
        assignments, rows = self.rows(gradebook)
        with open(self.to or "grades-canvas.csv", "w", newline="") as handle:
            writer = csv.writer(handle)
            head = ["Student", "ID", "SIS User ID", "SIS Login ID", "Section"]
            writer.writerow(head + [name for name, _ in assignments])
            writer.writerow(
                ["Points Possible", "", "", "", ""] + [f"{p:g}" for _, p in assignments]
            )
            for member, scores in rows:
                writer.writerow(
                    [member.name, member.lms_id, "", member.student_id, member.section]
                    + [_score(scores, name) for name, _ in assignments]
                )


class MoodleExport(_LmsExport):
    """Moodle's grade import CSV (matched on the ID number)."""

    def export(self, gradebook) -> None:
        assignments, rows = self.rows(gradebook)
        with open(self.to or "grades-moodle.csv", "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["ID number", "Full name"] + [name for name, _ in assignments])
            for member, scores in rows:
                writer.writerow(
                    [member.lms_id, member.name] + [_score(scores, name) for name, _ in assignments]
                )
