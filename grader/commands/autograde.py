"""``course.py autograde [assignment] [--student NAME ...] [--jobs N] [--shard K/N] [--regrade]``.

Grades the submissions not yet graded as they are, ``--jobs`` at a time, in the sandbox, through
``grader/autograde.py`` (workers, the one writer, the commit markers, recovery after a kill).
Before grading it backs up the gradebook (``grader/backups.py``); it prints a line per student
with its findings and the progress, and at the end every submission that could not be graded
(exit status 1 if there is one). It writes the run's report for the instructor,
``grader/reports/autograde-<assignment>.txt`` and its machine-readable twin ``.json``, from the
ledger (``grader/ledger.py``): built once at the start, each student's entry read again when
it has been graded, and the whole read again at the end (other grading processes, ``--shard``,
may have recorded grades since), keeping the findings of files that did not change.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from subprocess import Popen
from typing import TYPE_CHECKING

from grader import autograde as engine
from grader.commands import shown, write_atomically
from grader.course import GRADER, Course, default_jobs
from grader.verdicts import Status

if TYPE_CHECKING:
    from grader.ledger import Ledger

# Idle grading workers: the first, started before the course is read (``prepare``), and those
# a run of one assignment leaves for the next assignment's (``run(..., keep_workers=True)``).
_started: list[Popen] = []


def prepare() -> None:
    """Start the first grading worker now: it imports nbgrader while this process reads the
    configuration and the state of the class (the run takes it, or ends it)."""
    if not _started:
        _started.append(engine.start_worker(GRADER.parent, tempfile.TemporaryFile("w")))


def _take_started() -> list[Popen]:
    workers = _started[:]
    _started.clear()
    return workers


def stop_workers() -> None:
    """End the idle workers that are left (``prepare``, ``keep_workers``)."""
    for worker in _take_started():
        engine.stop_worker(worker)


def finding_lines(entry: dict, limit: int | None = 6) -> list[str]:
    """The findings of one student as lines: problems, tampering, faults, suspicious code."""
    lines = [f"problem: {p}" for p in entry.get("problems", [])]
    tampering = entry.get("tampering", [])
    shown_ = tampering if limit is None else tampering[:limit]
    lines += [f"tampering: {t}" for t in shown_]
    if len(tampering) > len(shown_):
        lines.append(f"tampering: ... and {len(tampering) - len(shown_)} more (see the report)")
    lines += [f"fault: {fault['text']}" for fault in entry.get("faults", [])]
    lines += [f"suspicious: {s}" for s in entry.get("suspicious", [])]
    return lines


def unknown_assignments(course: Course, assignments: set[str]) -> list[tuple[str, str]]:
    """(student, folder) for every submitted folder that is not an assignment of the course."""
    submitted = course.folder("submitted")
    if not submitted.is_dir():
        return []
    return [
        (student.name, folder.name)
        for student in sorted(submitted.iterdir())
        if student.is_dir()
        for folder in sorted(student.iterdir())
        if folder.is_dir() and folder.name not in assignments
    ]


class Report:
    """The autograde report of one run: a header and the entry of every submitted student."""

    def __init__(
        self,
        course: Course,
        ledger: Ledger,
        sandboxed: bool,
        backup: Path | None,
        read: bool = True,
    ) -> None:
        """The header, and with ``read`` the entry of every submitted student (else
        ``read_students`` reads them)."""
        self.course, self.ledger = course, ledger
        with course.gradebook() as gb:
            assignments = {a.name for a in gb.assignments}
        self.data: dict = {
            "assignment": ledger.assignment,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "sandbox": sandboxed,
            "backup": str(backup) if backup else None,
            "unknown_assignments": unknown_assignments(course, assignments),
            "students": {},
        }
        if read:
            self.read_students()

    def read_students(self) -> None:
        """The entry of every submitted student, as the ledger has it (its files inspected)."""
        self.data["students"] = {s: self.ledger.report_entry(s) for s in self.ledger.submitted()}

    def update(self, student: str) -> dict:
        entry = self.ledger.report_entry(student)
        self.data["students"][student] = entry
        return entry

    def finish(self) -> None:
        """Everything as recorded now (also what other grading processes recorded)."""
        self.ledger.reload()
        students = {s: self.ledger.report_entry(s) for s in self.ledger.submitted()}
        self.data["students"] = students
        self.data["finished"] = datetime.now(UTC).isoformat(timespec="seconds")

    def write(self) -> list[Path]:
        """grader/reports/autograde-<assignment>.json and .txt."""
        report = self.data
        folder = self.course.reports
        folder.mkdir(exist_ok=True)
        base = folder / f"autograde-{report['assignment']}"
        json_path, text_path = base.with_suffix(".json"), base.with_suffix(".txt")
        write_atomically(json_path, json.dumps(report, indent=1) + "\n")
        lines = [
            f"autograde {report['assignment']}, started {report['started']}, "
            f"sandbox {'on' if report['sandbox'] else 'OFF'}",
        ]
        for student, folder_name in report["unknown_assignments"]:
            lines.append(f"{student}: folder {folder_name!r} is not an assignment of the course")
        for student, entry in report["students"].items():
            if entry["status"] == Status.GRADED:
                head = f"{entry['score']:g}/{entry['max_score']:g} points"
            else:
                head = f"COULD NOT BE GRADED: {entry.get('reason', '')}"
            lines.append(f"{student}: {head}")
            lines += [f"    {line}" for line in finding_lines(entry, limit=None)]
        write_atomically(text_path, "\n".join(lines) + "\n")
        return [json_path, text_path]


def _ready(course: Course, assignment: str, students: list[str]) -> bool:
    """The assignment can be graded: in the gradebook, released, its catalogue usable and
    matching the student version. Unknown students are added to the gradebook."""
    import nbformat
    from nbgrader.api import MissingEntry

    from grader.catalogue import CatalogueError

    with course.gradebook() as gb:
        try:
            gb.find_assignment(assignment)
        except MissingEntry:
            print(
                f"{assignment} is not in the gradebook: run `course.py release` first",
                file=sys.stderr,
            )
            return False
        known = {student.id for student in gb.students}
        for student in students:
            if student not in known:
                print(f"warning: unknown student {student!r}: adding to the gradebook")
                gb.update_or_create_student(student)
    released = course.folder("release") / assignment
    if not released.is_dir():
        print(f"no student version {released}: run `course.py release` first", file=sys.stderr)
        return False
    try:
        catalogue = course.assignment(assignment)
        student_version = nbformat.read(released / f"{catalogue.notebook}.ipynb", 4)
        catalogue.check_inputs()
    except (CatalogueError, OSError) as error:
        print(f"cannot grade {assignment}: {error}", file=sys.stderr)
        return False
    if catalogue.mismatches(student_version, calls=False):
        print(
            f"the student version of {assignment} does not match its catalogue.toml "
            "(changed after the release?): release the assignment again",
            file=sys.stderr,
        )
        return False
    return True


def run(
    course: Course,
    assignment: str,
    only: list[str] | None = None,
    *,
    jobs: int | None = None,
    shard: tuple[int, int] | None = None,
    regrade: bool = False,
    live: bool | None = None,
    keep_workers: bool = False,
) -> int:
    """Grade the submissions of the assignment (those of ``only``; of shard K of N) that are
    not graded as they are (all with ``regrade``), ``jobs`` at a time (default: the cores).
    ``keep_workers``: the grading workers left idle stay for the next assignment's run (which
    then imports no nbgrader of its own); the caller ends them (``stop_workers``)."""
    kept = False
    try:
        status = _run(course, assignment, only, jobs, shard, regrade, live, keep_workers)
        kept = keep_workers
        return status
    finally:
        if not kept:
            stop_workers()


def _run(course, assignment, only, jobs, shard, regrade, live, keep_workers) -> int:
    from grader.backups import backup_gradebook
    from grader.ledger import Ledger

    students = course.submitted_students(assignment)
    if only:
        students = [s for s in students if s in only]
    students = engine.shard_of(students, shard)
    if not _ready(course, assignment, students):
        return 1
    sandboxed = os.environ.get("SO3_SANDBOX", "1") != "0"
    print(
        "sandbox: on (grader/sandbox)"
        if sandboxed
        else "sandbox: OFF (SO3_SANDBOX=0): student code runs with your rights",
        flush=True,
    )
    backup = backup_gradebook(course)
    if backup is not None:
        print(f"gradebook backed up to {shown(backup, course.root)}", flush=True)
    engine.recover(course, course.engine(), assignment, students)
    ledger = Ledger.build(course, assignment)
    current = engine.grading_hash(course, assignment)
    todo = []
    for student in students:
        entry = ledger.entries[student]
        if regrade or not entry.graded or entry.marker.get("grading_hash") != current:
            todo.append(student)
    jobs = max(1, min(jobs or default_jobs(), len(todo) or 1))
    report = Report(course, ledger, sandboxed, backup, read=False)

    def first_report() -> None:
        """The report before any grade of this run (while the first is graded)."""
        report.read_students()
        report.write()

    for student, folder in report.data["unknown_assignments"]:
        print(f"warning: {student}: folder {folder!r} is not an assignment of the course")
    if not students:
        print(f"no submissions under {course.folder('submitted')}/<student>/{assignment}/")
        first_report()
        return 0
    skipped = len(students) - len(todo)
    print(
        f"{len(todo)} submission(s) to grade, {jobs} at a time"
        + (
            f"; {skipped} already graded as submitted (--regrade grades them again)"
            if skipped
            else ""
        ),  # fmt: skip
        flush=True,
    )
    if not todo:
        first_report()
    broken: list[tuple[str, str]] = []
    progress = engine.Progress(len(todo), jobs, live=live)

    def done(outcome: engine.Outcome) -> None:
        ledger.record_outcome(outcome)
        entry = report.update(outcome.student)
        if outcome.graded:
            head = (
                f"{outcome.student}: graded, {entry['score']:g}/{entry['max_score']:g} "
                f"points ({outcome.seconds:.1f} s)"
            )
        else:
            broken.append((outcome.student, outcome.reason))
            stands = " (the earlier grade stands)" if entry["status"] == Status.GRADED else ""
            head = (
                f"{outcome.student}: COULD NOT BE GRADED ({outcome.seconds:.1f} s): "
                f"{outcome.reason}{stands}"
            )
        details = [f"    {line}" for line in finding_lines(entry)]
        progress.finished(head, details, outcome.seconds, failed=not outcome.graded)
        report.write()

    try:
        if todo:
            run = engine.Run(
                course, assignment, jobs, done, _take_started(), keep_workers=keep_workers
            )
            run.grade_all(todo, meanwhile=first_report)
            _started.extend(run.idle)
    finally:
        progress.close()
    report.finish()
    paths = report.write()
    print(f"graded {len(todo) - len(broken)} of {len(todo)} submissions")
    print(f"report: {', '.join(shown(p, course.root) for p in paths)}")
    entries = report.data["students"]
    flagged = [s for s in students if finding_lines(entries.get(s, {}))]
    if flagged:
        print(f"{len(flagged)} submission(s) with findings: {', '.join(flagged)}")
    if broken:
        print(f"{len(broken)} submission(s) could not be graded:")
        for student, reason in broken:
            print(f"  {student}: {reason}")
        return 1
    return 0
