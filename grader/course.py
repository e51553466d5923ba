"""Instructor commands of the course, on top of nbgrader's API (instructors only).

    python -m grader.course release   [assignment]  student version -> grader/release/<a>/
    python -m grader.course autograde [assignment]  grade grader/submitted/<student>/<a>/
                         [--jobs N] [--shard K/N] [--regrade] [--student NAME ...]
    python -m grader.course feedback  [assignment]  HTML -> grader/feedback/<student>/<a>/
    python -m grader.course grades    [assignment]  grader/grades.csv, grades-by-question.csv
                                                    (then the class reports)
    python -m grader.course report    [assignment]  grader/reports/class-<a>.html and .json

nbgrader's exchange (JupyterHub; root from SO3_EXCHANGE, see nbgrader_config.py):

    python -m grader.course publish   [assignment]  grader/release/<a>/ into the exchange
    python -m grader.course collect   [assignment]  the exchange's submissions ->
                                                    grader/submitted/<student>/<a>/
    python -m grader.course return-feedback [assignment]  feedback into the exchange

Without an assignment, each command acts on every assignment: every folder under
``notebooks/`` with a ``catalogue.toml`` (``grader.catalogue``).

The configuration (folders, gradebook URL, kernel, timeouts) is read from
``grader/nbgrader_config.py`` next to this file; nothing here overrides it (the workers only point
gradebook, autograded folder and records at their private copies), so a different
kernel or kernel manager (for instance a sandbox) is set there alone. ``autograde`` grades the
submissions not yet graded as they are, ``--jobs`` at a time in worker processes, each
submission by its own call of nbgrader's autograder, and records each grade in one transaction
(``grader.autograde``: what a kill leaves, sharing a class between machines with ``--shard``);
a broken submission costs only itself. It prints a line per student (with the progress) and, at
the end, every submission that could not be graded (exit status 1 if there is one). Before
grading it backs up the gradebook (``grader/backups/``); for each student it names tampering
with read-only or test cells, faults (kernel death, time-outs, cut output, errors outside the
tests) and library shortcuts, and writes all of it to ``grader/reports/autograde-<assignment>.json``
and ``.txt`` (rebuilt from what is recorded after every student), with the verdict of every
graded cell as the grader recorded it (``records.record_path``). ``grades`` and ``report``
read the same records; nothing re-inspects a submission's results after autograde.
``--student NAME`` (repeatable) grades only those students.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import re
import shutil
import sqlite3
import stat
import subprocess
import sys
import threading
import warnings
from datetime import UTC, datetime
from pathlib import Path

import nbformat
from nbgrader.api import Gradebook, MissingEntry
from nbgrader.apps.api import NbGraderAPI
from nbgrader.converters import GenerateFeedback
from nbgrader.coursedir import CourseDirectory
from nbgrader.plugins.export import CsvExportPlugin
from nbgrader.utils import capture_log, temp_attrs
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import SAWarning
from traitlets.config import Config
from traitlets.config.loader import PyFileConfigLoader

from grader import report as class_report
from grader import inspection, records
from grader.autograde import (
    Outcome,
    Progress,
    Run,
    engine_for,
    graded_state,
    grading_hash,
    parse_shard,
    read_json,
    recover,
    shard_of,
    submission_hash,
)
from grader.catalogue import Assignment, CatalogueError, assignment_folders
from grader.feedback import copy_mathjax, self_contained
from grader.verdicts import Status

GRADER = Path(__file__).resolve().parent
GRADED, UNGRADED, MISSING = Status.GRADED, Status.UNGRADED, Status.MISSING
KEEP_BACKUPS = 20
PG_DUMP_SECONDS = 600  # a gradebook of a few thousand submissions dumps in seconds


def load_config() -> Config:
    """The course's nbgrader configuration (grader/nbgrader_config.py)."""
    return PyFileConfigLoader("nbgrader_config.py", path=str(GRADER)).load_config()


class Course:
    """The course folders and gradebook, as configured, and nbgrader's API on them."""

    def __init__(self, config: Config | None = None) -> None:
        self.config = config if config is not None else load_config()
        self.coursedir = CourseDirectory(config=self.config)
        self.api = NbGraderAPI(coursedir=self.coursedir, config=self.config)
        self.api.log.setLevel(logging.WARNING)
        self.root = Path(self.coursedir.root)
        self._engine: Engine | None = None
        self._notebooks: dict[str, list[str]] = {}
        self._released: dict[Path, nbformat.NotebookNode] = {}

    def folder(self, name: str) -> Path:
        """One of the configured folders (release, submitted, autograded, feedback, source)."""
        return self.root / getattr(self.coursedir, f"{name}_directory")

    def gradebook(self) -> Gradebook:
        return Gradebook(self.coursedir.db_url, self.coursedir.course_id)

    def assignments(self) -> list[str]:
        """Every assignment of the course: the folders of the source folder with a catalogue."""
        return [folder.name for folder in assignment_folders(self.folder("source"))]

    def assignment(self, name: str) -> Assignment:
        """The catalogue of an assignment (CatalogueError if it has none or a broken one)."""
        folder = self.folder("source") / name
        if not (folder / "catalogue.toml").is_file():
            raise CatalogueError(f"{folder} is not an assignment (no catalogue.toml)")
        return Assignment.load(folder)

    def record_directory(self) -> Path:
        return Path(self.config.CompareResults.record_directory)

    def submitted_students(self, assignment: str) -> list[str]:
        """Students with a folder grader/submitted/<student>/<assignment>/, sorted."""
        submitted = self.folder("submitted")
        if not submitted.is_dir():
            return []
        return sorted(p.name for p in submitted.iterdir() if (p / assignment).is_dir())

    def notebook_names(self, assignment: str) -> list[str]:
        """The assignment's notebooks, as released into the gradebook (read once)."""
        if assignment not in self._notebooks:
            with self.gradebook() as gb:
                names = [nb.name for nb in gb.find_assignment(assignment).notebooks]
            self._notebooks[assignment] = names
        return list(self._notebooks[assignment])

    def released_notebook(self, assignment: str, name: str) -> nbformat.NotebookNode:
        """The student version of a notebook (read once; callers do not change it)."""
        path = self.folder("release") / assignment / name
        if path not in self._released:
            self._released[path] = nbformat.read(path, 4)
        return self._released[path]

    def engine(self) -> Engine:
        """An SQLAlchemy engine on the gradebook (made once)."""
        if self._engine is None:
            self._engine = engine_for(self.coursedir.db_url)
        return self._engine

    def status(self, assignment: str, student: str) -> str:
        """graded (the submitted files as they are now were graded to the end and the gradebook
        holds that grade), ungraded (submitted, not graded) or missing (not submitted)."""
        if not (self.folder("submitted") / student / assignment).is_dir():
            return MISSING
        if graded_state(self, self.engine(), assignment, student) is not None:
            return GRADED
        return UNGRADED

    # -- the four commands ---------------------------------------------------------------

    def release(self, assignment: str) -> int:
        """Student version into the release folder; the assignment is put in the gradebook."""
        source = self.folder("source") / assignment
        if not source.is_dir():
            print(f"no source folder {source}", file=sys.stderr)
            return 1
        try:
            catalogue = self.assignment(assignment)
            notebook = nbformat.read(source / f"{catalogue.notebook}.ipynb", as_version=4)
            catalogue.check_inputs()
        except (CatalogueError, OSError) as error:
            print(f"release of {assignment} failed: {error}", file=sys.stderr)
            return 1
        mismatches = catalogue.mismatches(notebook)
        helpers = source / "grading.py"
        engine = GRADER / "kernel" / "grading.py"
        if not helpers.is_file() or helpers.read_bytes() != engine.read_bytes():
            mismatches.append(
                f"{helpers} must be the course's test helpers, a link to {engine} "
                "(ln -s ../../grader/kernel/grading.py grading.py in the assignment folder)"
            )
        if mismatches:
            print(f"release of {assignment} failed (the notebook, catalogue.toml, grading.py):",
                  *mismatches, sep="\n  ", file=sys.stderr)  # fmt: skip
            return 1
        result = self.api.generate_assignment(assignment, force=True, create=True)
        if not result["success"]:
            print(result.get("log", ""), result.get("error", ""), sep="\n", file=sys.stderr)
            print(f"release of {assignment} failed", file=sys.stderr)
            return 1
        with self.gradebook() as gb:
            points = gb.find_assignment(assignment).max_score
        out = self.folder("release") / assignment
        print(f"released {assignment} ({points:g} points) into {out.relative_to(self.root)}")
        return 0

    def autograde(
        self,
        assignment: str,
        only: list[str] | None = None,
        *,
        jobs: int | None = None,
        shard: tuple[int, int] | None = None,
        regrade: bool = False,
        live: bool | None = None,
    ) -> int:
        """Grade the submissions of the assignment (those of ``only``; of shard K of N) that are
        not graded as they are (all with ``regrade``), ``jobs`` at a time (default: the cores)."""
        students = self.submitted_students(assignment)
        if only:
            students = [s for s in students if s in only]
        students = shard_of(students, shard)
        with self.gradebook() as gb:
            try:
                gb.find_assignment(assignment)
            except MissingEntry:
                print(
                    f"{assignment} is not in the gradebook: run `course.py release` first",
                    file=sys.stderr,
                )
                return 1
            known = {student.id for student in gb.students}
            for student in students:
                if student not in known:
                    print(f"warning: unknown student {student!r}: adding to the gradebook")
                    gb.update_or_create_student(student)
        released = self.folder("release") / assignment
        if not released.is_dir():
            print(f"no student version {released}: run `course.py release` first", file=sys.stderr)
            return 1
        try:
            catalogue = self.assignment(assignment)
            student_version = nbformat.read(released / f"{catalogue.notebook}.ipynb", 4)
            catalogue.check_inputs()
        except (CatalogueError, OSError) as error:
            print(f"cannot grade {assignment}: {error}", file=sys.stderr)
            return 1
        if catalogue.mismatches(student_version, calls=False):
            print(
                f"the student version of {assignment} does not match its catalogue.toml "
                "(changed after the release?): release the assignment again",
                file=sys.stderr,
            )
            return 1
        sandboxed = os.environ.get("SO3_SANDBOX", "1") != "0"
        print(
            "sandbox: on (grader/sandbox)"
            if sandboxed
            else "sandbox: OFF (SO3_SANDBOX=0): student code runs with your rights",
            flush=True,
        )
        backup = self.backup_gradebook()
        if backup is not None:
            print(f"gradebook backed up to {_shown(backup, self.root)}", flush=True)
        recover(self, self.engine(), assignment, students)
        current = grading_hash(self, assignment)
        todo = []
        for student in students:
            state = graded_state(self, self.engine(), assignment, student)
            if regrade or state is None or state.get("grading_hash") != current:
                todo.append(student)
        jobs = max(1, min(jobs or default_jobs(), len(todo) or 1))
        report = self.fresh_report(assignment, sandboxed, backup)
        for student, folder in report["unknown_assignments"]:
            print(f"warning: {student}: folder {folder!r} is not an assignment of the course")
        if not students:
            print(f"no submissions under {self.folder('submitted')}/<student>/{assignment}/")
            self.write_report(report)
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
        self.write_report(report)
        broken: list[tuple[str, str]] = []
        progress = Progress(len(todo), jobs, live=live)

        def done(outcome: Outcome) -> None:
            entry = self.student_entry(assignment, outcome.student, outcome)
            report["students"][outcome.student] = entry
            if outcome.graded:
                head = (
                    f"{outcome.student}: graded, {entry['score']:g}/{entry['max_score']:g} "
                    f"points ({outcome.seconds:.1f} s)"
                )
            if not outcome.graded:
                broken.append((outcome.student, outcome.reason))
                stands = " (the earlier grade stands)" if entry["status"] == GRADED else ""
                head = (
                    f"{outcome.student}: COULD NOT BE GRADED ({outcome.seconds:.1f} s): "
                    f"{outcome.reason}{stands}"
                )
            details = [f"    {line}" for line in _finding_lines(entry)]
            progress.finished(head, details, outcome.seconds, failed=not outcome.graded)
            self.write_report(report)

        try:
            if todo:
                Run(self, assignment, jobs, done).grade_all(todo)
        finally:
            progress.close()
        report = self.fresh_report(
            assignment, sandboxed, backup, started=report["started"], finished=True
        )
        paths = self.write_report(report)
        print(f"graded {len(todo) - len(broken)} of {len(todo)} submissions")
        print(f"report: {', '.join(_shown(p, self.root) for p in paths)}")
        flagged = [s for s in students if _finding_lines(report["students"].get(s, {}))]
        if flagged:
            print(f"{len(flagged)} submission(s) with findings: {', '.join(flagged)}")
        if broken:
            print(f"{len(broken)} submission(s) could not be graded:")
            for student, reason in broken:
                print(f"  {student}: {reason}")
            return 1
        return 0

    def failure_path(self, assignment: str, student: str) -> Path:
        """Why the last grading of a submission failed (JSON), until it is graded."""
        return GRADER / "reports" / "failures" / assignment / f"{student}.json"

    def student_entry(self, assignment: str, student: str, outcome: Outcome | None = None) -> dict:
        """What the autograde report says of one submitted student, from the state on disk and
        in the gradebook: findings of the submitted files, and either the grade with what the
        grader recorded or why it is not graded. ``outcome``: what a run just gave."""
        entry = self.inspect(assignment, student)
        failure = self.failure_path(assignment, student)
        hashed = submission_hash(self, assignment, student)
        if outcome is not None and outcome.graded:
            failure.unlink(missing_ok=True)
        elif outcome is not None:
            failure.parent.mkdir(parents=True, exist_ok=True)
            record = {
                "reason": outcome.reason,
                "seconds": round(outcome.seconds, 1),
                "submission_hash": hashed,
                "at": datetime.now(UTC).isoformat(timespec="microseconds"),
            }
            _write_atomically(failure, json.dumps(record) + "\n")
        failed = read_json(failure)
        if failed.get("submission_hash") != hashed:
            failed = {}  # about files submitted before
        state = graded_state(self, self.engine(), assignment, student)
        if state is not None:
            if failed and failed.get("at", "") < state.get("finished", ""):
                failed = {}  # graded since
            with self.gradebook() as gb:
                submission = gb.find_submission(assignment, student)
                score, max_score = submission.score, submission.max_score
            entry.update(
                status=GRADED,
                seconds=state.get("seconds"),
                score=score,
                max_score=max_score,
                **self.recorded(assignment, student),
            )
            if failed:
                entry["last_run_failed"] = failed["reason"]  # the earlier grade stands
            return entry
        if failed:
            reason, seconds = failed["reason"], failed.get("seconds")
        else:
            reason, seconds = "not graded yet (run autograde)", None
        entry.update(status=UNGRADED, seconds=seconds, score=None, reason=reason)
        return entry

    def entries(self, assignment: str) -> dict[str, dict]:
        """The autograde report's entry of every submitted student, as things stand now (also
        what other grading processes, ``--shard``, recorded since this one's report)."""
        return {s: self.student_entry(assignment, s) for s in self.submitted_students(assignment)}

    def fresh_report(
        self,
        assignment: str,
        sandboxed: bool,
        backup: Path | None,
        started: str | None = None,
        finished: bool = False,
    ) -> dict:
        """The autograde report of every submitted student as things stand (of the run that
        started at ``started``, now if None; ``finished``: it has ended)."""
        now = datetime.now(UTC).isoformat(timespec="seconds")
        with self.gradebook() as gb:
            assignments = {a.name for a in gb.assignments}
        report = {
            "assignment": assignment,
            "started": started or now,
            "sandbox": sandboxed,
            "backup": str(backup) if backup else None,
            "unknown_assignments": self.unknown_assignments(assignments),
            "students": self.entries(assignment),
        }
        if finished:
            report["finished"] = now
        return report

    # -- safeguards around autograde -------------------------------------------------------

    def backup_gradebook(self) -> Path | None:
        """Copy an SQLite gradebook to grader/backups/gradebook-<UTC time>.db (sqlite3 backup
        API, consistent even while open), a PostgreSQL one with pg_dump (``backup_postgres``);
        keep the newest KEEP_BACKUPS. None for other URLs."""
        url = self.coursedir.db_url
        if url.startswith("postgresql"):
            return self.backup_postgres()
        if not url.startswith("sqlite:///"):
            return None
        source = Path(url[len("sqlite:///") :])
        if not source.is_file():
            return None
        folder = GRADER / "backups"
        folder.mkdir(exist_ok=True)
        (folder / ".gitignore").write_text("# student data: never committed\n*\n")
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        target = folder / f"gradebook-{stamp}.db"
        with sqlite3.connect(source) as src, sqlite3.connect(target) as dst:
            src.backup(dst)
        src.close()
        dst.close()
        for old in sorted(folder.glob("gradebook-*.db"))[:-KEEP_BACKUPS]:
            old.unlink()
        return target

    def unknown_assignments(self, assignments: set[str]) -> list[tuple[str, str]]:
        """(student, folder) for every submitted folder that is not an assignment of the course."""
        submitted = self.folder("submitted")
        if not submitted.is_dir():
            return []
        return [
            (student.name, folder.name)
            for student in sorted(submitted.iterdir())
            if student.is_dir()
            for folder in sorted(student.iterdir())
            if folder.is_dir() and folder.name not in assignments
        ]

    def inspect(self, assignment: str, student: str) -> dict:
        """Before grading: problems of the files, tampering with locked cells, suspicious code."""
        entry: dict = {"problems": [], "tampering": [], "suspicious": []}
        folder = self.folder("submitted") / student / assignment
        for name in self.notebook_names(assignment):
            path = folder / f"{name}.ipynb"
            if not path.is_file():
                others = sorted(p.name for p in folder.glob("*.ipynb"))
                entry["problems"].append(
                    f"no {path.name} (found: {', '.join(others) or 'no notebook'}): 0 points"
                )
                continue
            try:
                submitted = nbformat.read(path, as_version=4)
            except Exception as error:  # any unreadable file is a finding, not a crash
                entry["problems"].append(f"{path.name} is not a valid notebook: {error}"[:300])
                continue
            if not submitted.cells:
                entry["problems"].append(f"{path.name} has no cells")
            released = self.released_notebook(assignment, path.name)
            prefix = "" if len(self.notebook_names(assignment)) == 1 else f"{name}: "
            entry["tampering"] += [prefix + t for t in inspection.tampering(submitted, released)]
            entry["suspicious"] += [prefix + t for t in inspection.suspicious(submitted)]
        return entry

    def review(self, assignment: str, student: str, reports: dict | None = None) -> str:
        """Why a human should read this submission before the grade stands, or "": tampering
        with locked cells, rejected results, suspicious code (counts; details in the report),
        as autograde recorded them in the assignment's report."""
        if self.status(assignment, student) != GRADED:
            return ""
        reports = {} if reports is None else reports
        if assignment not in reports:
            reports[assignment] = self.entries(assignment)
        entry = reports[assignment].get(student, {})
        cells = entry.get("cells", {}).values()
        reasons = [
            (len(entry.get("tampering", [])), "tampering"),
            (sum(1 for cell in cells if cell.get("status") == Status.REJECTED), "results rejected"),
            (len(entry.get("suspicious", [])), "suspicious code"),
        ]
        return "; ".join(f"{what} ({count})" for count, what in reasons if count)

    def record_of(self, assignment: str, student: str, notebook: str) -> Path:
        return records.record_path(self.record_directory(), assignment, student, notebook)

    def recorded(self, assignment: str, student: str) -> dict:
        """What the grader recorded while grading a submission: the faults (kind, cell, text)
        and the verdict of every graded cell, by grade id (prefixed by the notebook's name
        when the assignment has several)."""
        faults, cells = [], {}
        names = self.notebook_names(assignment)
        for name in names:
            record = records.read_record(self.record_of(assignment, student, name))
            record = record or records.Record()
            prefix = "" if len(names) == 1 else f"{name}: "
            for fault in record.faults:
                faults.append({**fault, "text": prefix + fault["text"], "notebook": name})
            for grade_id, verdict in record.verdicts.items():
                cells[prefix + grade_id] = {**verdict.to_dict(), "notebook": name}
        return {"faults": faults, "cells": cells}

    def write_report(self, report: dict) -> list[Path]:
        """grader/reports/autograde-<assignment>.json and .txt."""
        folder = GRADER / "reports"
        folder.mkdir(exist_ok=True)
        base = folder / f"autograde-{report['assignment']}"
        json_path, text_path = base.with_suffix(".json"), base.with_suffix(".txt")
        _write_atomically(json_path, json.dumps(report, indent=1) + "\n")
        lines = [
            f"autograde {report['assignment']}, started {report['started']}, "
            f"sandbox {'on' if report['sandbox'] else 'OFF'}",
        ]
        for student, folder_name in report["unknown_assignments"]:
            lines.append(f"{student}: folder {folder_name!r} is not an assignment of the course")
        for student, entry in report["students"].items():
            if entry["status"] == GRADED:
                head = f"{entry['score']:g}/{entry['max_score']:g} points"
            else:
                head = f"COULD NOT BE GRADED: {entry.get('reason', '')}"
            lines.append(f"{student}: {head}")
            lines += [f"    {line}" for line in _finding_lines(entry, limit=None)]
        _write_atomically(text_path, "\n".join(lines) + "\n")
        return [json_path, text_path]

    def class_data(self, assignment: str) -> class_report.ClassData:
        """What the class report reads: the graded questions (gradebook and catalogue) and,
        for every student of the gradebook, the status, the scores by grade id and what
        autograde recorded."""
        recorded = self.entries(assignment)
        try:
            catalogue = self.assignment(assignment)
        except CatalogueError:
            catalogue = None
        questions, students = [], []
        with self.gradebook() as gb:
            notebooks = gb.find_assignment(assignment).notebooks
            several = len(notebooks) > 1
            for notebook in notebooks:
                for cell in notebook.grade_cells:
                    if not cell.max_score:
                        continue
                    test = catalogue.test(cell.name) if catalogue else None
                    questions.append(
                        class_report.Question(
                            grade_id=f"{notebook.name}: {cell.name}" if several else cell.name,
                            max_score=float(cell.max_score),
                            function=test.function if test else "",
                            regime=test.regime if test else "",
                            book=test.book if test else None,
                            book_page=test.book_page if test else None,
                        )
                    )
            scores_by_student: dict[str, dict[str, float]] = {}
            for submission in gb.assignment_submissions(assignment):
                scores = scores_by_student.setdefault(submission.student.id, {})
                for submitted in submission.notebooks:
                    for grade in submitted.grades:
                        key = f"{submitted.name}: {grade.name}" if several else grade.name
                        scores[key] = float(grade.score or 0)
            student_ids = sorted(s.id for s in gb.students)
        for student in student_ids:
            status = self.status(assignment, student)
            entry = recorded.get(student, {})
            students.append(
                class_report.Student(
                    student_id=student,
                    status=status,
                    scores=scores_by_student.get(student, {}),
                    entry=entry,
                )
            )
        return class_report.ClassData(assignment, questions, students)

    def report(self, assignment: str) -> int:
        """The class report: grader/reports/class-<assignment>.html and .json."""
        with self.gradebook() as gb:
            try:
                gb.find_assignment(assignment)
            except MissingEntry:
                print(f"{assignment} is not in the gradebook: no report", file=sys.stderr)
                return 1
        paths = class_report.write(self.class_data(assignment), GRADER / "reports")
        print(f"class report: {', '.join(_shown(p, self.root) for p in paths)}")
        return 0

    def generate_feedback(self, assignment: str, student: str) -> dict:
        """nbgrader's GenerateFeedback for one student, with the configuration as it is.

        ``NbGraderAPI.generate_feedback`` would do the same but resets the HTML exporter's
        template to nbgrader's own; the course's (``HTMLExporter.template_file``) extends it
        with the summary."""
        with temp_attrs(self.coursedir, assignment_id=assignment, student_id=student):
            app = GenerateFeedback(coursedir=self.coursedir, parent=self.api)
            app.force = True
            return capture_log(app)

    def feedback(self, assignment: str) -> int:
        """Feedback HTML for every autograded submission (hidden tests stripped by the config)."""
        students = [
            s for s in self.submitted_students(assignment) if self.status(assignment, s) == GRADED
        ]
        failed = []
        for student in students:
            result = self.generate_feedback(assignment, student)
            if result["success"]:
                copy_mathjax(self.folder("feedback") / student / assignment)
                print(f"{student}: feedback written")
            else:
                failed.append(student)
                print(f"{student}: feedback FAILED: {_last_error(result)}")
        out = self.folder("feedback")
        print(
            f"feedback for {len(students) - len(failed)} student(s) under "
            f"{out.relative_to(self.root)}/<student>/{assignment}/"
        )
        return 1 if failed else 0

    def grades(self, assignment: str | None) -> int:
        """grades.csv (nbgrader's CSV export, plus a status column) and grades-by-question.csv."""
        totals = GRADER / "grades.csv"
        by_question = GRADER / "grades-by-question.csv"
        with self.gradebook() as gb:
            exporter = CsvExportPlugin(config=self.config)
            exporter.to = str(totals)
            if assignment:
                exporter.assignment = [assignment]
            exporter.export(gb)
            assignments = [a.name for a in gb.assignments if assignment in (None, a.name)]
            rows = []
            for name in assignments:
                for student in sorted(s.id for s in gb.students):
                    status = self.status(name, student)
                    try:
                        submission = gb.find_submission(name, student)
                    except MissingEntry:
                        submission = None
                    for notebook in gb.find_assignment(name).notebooks:
                        grades = {}
                        if submission is not None:
                            for submitted in submission.notebooks:
                                if submitted.name == notebook.name:
                                    grades = {g.name: g for g in submitted.grades}
                        for cell in notebook.grade_cells:
                            grade = grades.get(cell.name)
                            score = _score(grade.score if grade else None, status)
                            rows.append(
                                [
                                    student,
                                    name,
                                    notebook.name,
                                    cell.name,
                                    score,
                                    f"{cell.max_score:g}",
                                    status,
                                ]
                            )
        _add_status_column(totals, self)
        with by_question.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(
                ["student", "assignment", "notebook", "grade_id", "score", "max_score", "status"]
            )
            writer.writerows(rows)
        print(f"wrote {totals.relative_to(self.root)} and {by_question.relative_to(self.root)}")
        status = 0
        for name in assignments:
            status |= self.report(name)
        return status

    # -- the gradebook on PostgreSQL --------------------------------------------------------

    def backup_postgres(self) -> Path | None:
        """pg_dump of a PostgreSQL gradebook to grader/backups/gradebook-<UTC time>.dump (custom
        format, for pg_restore; one consistent snapshot while graders write). Without pg_dump, or
        when it fails (say, older than the server), a warning and None: grading goes on."""
        pg_dump = shutil.which("pg_dump")
        if pg_dump is None:
            print(
                "warning: gradebook on PostgreSQL NOT backed up: no pg_dump "
                "(Debian's postgresql-client)",
                file=sys.stderr,
                flush=True,
            )
            return None
        url = make_url(self.coursedir.db_url)
        env = {**os.environ}
        if url.password is not None:
            env["PGPASSWORD"] = str(url.password)  # not on the command line
        libpq = url.set(drivername="postgresql", password=None)
        folder = GRADER / "backups"
        folder.mkdir(exist_ok=True)
        (folder / ".gitignore").write_text("# student data: never committed\n*\n")
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        target = folder / f"gradebook-{stamp}.dump"
        command = [pg_dump, "--format=custom", f"--file={target}", "--no-password"]
        command += [f"--dbname={libpq.render_as_string(hide_password=False)}"]
        try:
            result = subprocess.run(
                command, capture_output=True, text=True, env=env, timeout=PG_DUMP_SECONDS
            )
            error = (result.stderr.strip().splitlines() or ["no message"])[-1]
        except subprocess.TimeoutExpired:
            result, error = None, f"no answer within {PG_DUMP_SECONDS} s"
        if result is None or result.returncode != 0:
            target.unlink(missing_ok=True)
            print(
                f"warning: gradebook on PostgreSQL NOT backed up: pg_dump failed: {error}",
                file=sys.stderr,
                flush=True,
            )
            return None
        for old in sorted(folder.glob("gradebook-*.dump"))[:-KEEP_BACKUPS]:
            old.unlink(missing_ok=True)
        return target

    # -- nbgrader's exchange (JupyterHub) ------------------------------------------------

    def exchange_root(self) -> Path:
        return Path(self.config.Exchange.root)

    def close_to_others(self) -> list[Path]:
        """Take other users' rights off the instructor's folders (grader/, the sources, the
        solutions, an SQLite gradebook), which the students of a shared host must not read;
        the group's rights stay (instructors may share a group). Returns what changed."""
        paths = [GRADER, self.folder("source"), self.root / "solutions"]
        if self.coursedir.db_url.startswith("sqlite:///"):
            paths.append(Path(self.coursedir.db_url[len("sqlite:///") :]))
        changed = []
        for path in paths:
            if path.exists() and path.stat().st_mode & 0o007:
                path.chmod(stat.S_IMODE(path.stat().st_mode) & ~0o007)
                changed.append(path)
        return changed

    def _close(self) -> None:
        for path in self.close_to_others():
            print(f"closed to other users: {_shown(path, self.root)}", flush=True)

    def publish(self, assignment: str) -> int:
        """The released student version into the exchange (nbgrader release_assignment), where
        students fetch it; publishing again replaces it."""
        released = self.folder("release") / assignment
        if not released.is_dir():
            print(f"no student version {released}: run `course.py release` first", file=sys.stderr)
            return 1
        self._close()
        result = self.api.release_assignment(assignment)
        if not result["success"]:
            print(f"publish of {assignment} failed: {_last_error(result)}", file=sys.stderr)
            return 1
        outbound = self.exchange_root() / self.coursedir.course_id / "outbound" / assignment
        print(f"published {assignment} into {outbound}")
        return 0

    def collect(self, assignment: str) -> int:
        """The newest submission of every student from the exchange (nbgrader collect) into
        grader/submitted/<student>/<assignment>/, where autograde reads them; a submission
        already collected is replaced by a newer one."""
        self._close()
        before = self.submission_times(assignment)
        result = self.api.collect(assignment, update=True)
        if not result["success"]:
            print(f"collect of {assignment} failed: {_last_error(result)}", file=sys.stderr)
            return 1
        after = self.submission_times(assignment)
        changed = [s for s in after if before.get(s) != after[s]]
        for student in changed:
            what = "updated" if student in before else "collected"
            print(f"{student}: {what} (submitted {after[student]})")
        folder = _shown(self.folder("submitted"), self.root)
        print(f"{len(changed)} new or newer submission(s) of {assignment} under {folder}/")
        return 0

    def submission_times(self, assignment: str) -> dict[str, str]:
        """{student: the time of its submission as nbgrader wrote it} (empty for a submission
        copied by hand without one)."""
        times = {}
        for student in self.submitted_students(assignment):
            stamp = self.folder("submitted") / student / assignment / "timestamp.txt"
            times[student] = stamp.read_text().strip() if stamp.is_file() else ""
        return times

    def return_feedback(self, assignment: str) -> int:
        """The feedback of every submission that came through the exchange back into it
        (nbgrader release_feedback), where each student fetches its own.

        nbgrader hands a student the HTML page alone, not the MathJax copy next to it, so the
        page returned is the same page with MathJax inside it (``feedback.self_contained``):
        its math renders offline wherever the student opens it. Those pages are written to
        grader/feedback-exchange/<student>/<assignment>/ and released from there."""
        feedback, staging = self.folder("feedback"), GRADER / "feedback-exchange"
        returned, by_hand = [], []
        for student in self.submitted_students(assignment):
            source = feedback / student / assignment
            if self.status(assignment, student) != GRADED or not source.is_dir():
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
        with temp_attrs(self.coursedir, feedback_directory=_shown(staging, self.root)):
            failed = []
            for student in returned:
                result = self.api.release_feedback(assignment, student)
                if result["success"]:
                    print(f"{student}: feedback returned")
                else:
                    failed.append(student)
                    print(f"{student}: return of the feedback FAILED: {_last_error(result)}")
        if by_hand:
            print(f"not through the exchange (no submission secret): {', '.join(by_hand)}")
        print(f"feedback of {len(returned) - len(failed)} student(s) in the exchange")
        return 1 if failed else 0


def _write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the new one, never part."""
    partial = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.partial")
    partial.write_text(text)
    os.replace(partial, path)


def default_jobs() -> int:
    """Submissions graded at a time by default: the cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _score(score: float | None, status: str) -> str:
    """A score as written in the CSV files: the number only for a graded submission."""
    if status != GRADED:
        return status
    return f"{score or 0:g}"


def _add_status_column(path: Path, course: Course) -> None:
    """Add status and review columns to nbgrader's export; scores of ungraded submissions become
    text."""
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    fields = [*rows[0].keys(), "status", "review"]
    reports = {}
    for row in rows:
        status = course.status(row["assignment"], row["student_id"])
        row["status"] = status
        row["review"] = course.review(row["assignment"], row["student_id"], reports)
        if status != GRADED:
            for key in ("raw_score", "late_submission_penalty", "score"):
                row[key] = status
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _last_error(result: dict) -> str:
    """The most telling line of a failed nbgrader call: the last exception it logged."""
    text = "\n".join([result.get("log") or "", result.get("error") or ""])
    exceptions = [
        match.group(1).strip()
        for match in re.finditer(r"^\s*((?:[\w.]+\.)?\w*(?:Error|Exception)\b.*)$", text, re.M)
        if "NbGraderException" not in match.group(1)
    ]
    if exceptions:
        return exceptions[-1][:300]
    errors = [
        line.split("[ERROR]", 1)[1].strip() for line in text.splitlines() if "[ERROR]" in line
    ]
    return errors[0] if errors else "unknown error (see the nbgrader log)"


def _finding_lines(entry: dict, limit: int | None = 6) -> list[str]:
    """The findings of one student as lines: problems, tampering, faults, suspicious code."""
    lines = [f"problem: {p}" for p in entry.get("problems", [])]
    tampering = entry.get("tampering", [])
    shown = tampering if limit is None else tampering[:limit]
    lines += [f"tampering: {t}" for t in shown]
    if len(tampering) > len(shown):
        lines.append(f"tampering: ... and {len(tampering) - len(shown)} more (see the report)")
    lines += [f"fault: {fault['text']}" for fault in entry.get("faults", [])]
    lines += [f"suspicious: {s}" for s in entry.get("suspicious", [])]
    return lines


def _shown(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _put_own_scripts_on_path() -> None:
    """nbgrader's gradebook runs the ``alembic`` command: find it next to this interpreter."""
    scripts = str(Path(sys.executable).parent)
    if shutil.which("alembic") is None:
        os.environ["PATH"] = scripts + os.pathsep + os.environ.get("PATH", "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Instructor commands of the course.")
    parser.add_argument(
        "command",
        choices=[
            "release",
            "autograde",
            "feedback",
            "grades",
            "report",
            "publish",
            "collect",
            "return-feedback",
        ],
    )
    parser.add_argument(
        "assignment",
        nargs="?",
        default=None,
        help="assignment name (default: every folder under notebooks/ with a catalogue.toml)",
    )
    parser.add_argument(
        "--student", action="append", help="autograde: only this student (repeatable)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        help=f"autograde: submissions graded at a time (default: the cores, {default_jobs()})",
    )
    parser.add_argument(
        "--shard",
        default=None,
        help="autograde: grade only share K of N of the submissions (K/N, one per machine)",
    )
    parser.add_argument(
        "--regrade",
        action="store_true",
        help="autograde: grade again submissions already graded as they are",
    )
    args = parser.parse_args(argv)
    try:
        shard = parse_shard(args.shard)
    except ValueError as error:
        parser.error(str(error))
    if args.jobs is not None and args.jobs < 1:
        parser.error("--jobs takes a number of at least 1")
    _put_own_scripts_on_path()
    warnings.filterwarnings("ignore", category=SAWarning)  # nbgrader's, on a failed submission
    course = Course()
    if args.command == "grades":
        return course.grades(args.assignment)
    names = [args.assignment] if args.assignment else course.assignments()
    if not names:
        print(f"no assignment under {course.folder('source')} (no catalogue.toml)", file=sys.stderr)
        return 1
    status = 0
    for name in names:
        if len(names) > 1:
            print(f"== {name}", flush=True)
        if args.command == "autograde":
            try:
                status |= course.autograde(
                    name, args.student, jobs=args.jobs, shard=shard, regrade=args.regrade
                )
            except KeyboardInterrupt:
                print(
                    "interrupted: the grades recorded so far stand; the next autograde grades "
                    "what is left",
                    file=sys.stderr,
                )
                return 130
        else:
            status |= getattr(course, args.command.replace("-", "_"))(name)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
