"""Autograding a class: several submissions at a time, nothing lost when grading stops.

nbgrader grades one submission per call and its SQLite gradebook takes one writer at a time, so
the ``autograde`` command (``grader/commands/autograde.py``) grades through this module:

- **Workers.** Each submission is graded by nbgrader's own autograder in a process of its own
  (``python -m grader.autograde worker STAGE``), with its own sandboxed kernel, against a
  *private* SQLite gradebook (a copy of the assignment's rows of the course gradebook) and into
  a private folder ``grader/staging/...``. ``jobs`` workers run at a time. A worker that dies
  (crash, SIGKILL) costs only its submission: nothing of it reaches the course.
- **One writer.** The grading process alone writes the course gradebook: when a worker has
  finished, its submission's rows (submitted assignment, notebooks, grades, comments) replace the
  student's old ones in *one transaction* (``merge_submission``); that transaction is the
  moment the new grade exists. Then the autograded folder and the grading records are moved in
  place by renames. SQLite thus sees one writer; PostgreSQL (``SO3_GRADEBOOK_URL``) also takes
  the writes of several grading processes (``--shard K/N``, one per machine), each writing only
  the students of its own share.
- **Commit marker.** The autograded folder holds ``.grading-run.json``: the id of the submitted
  assignment row that the transaction wrote and a hash of the submitted files. A submission is
  *graded* when the gradebook's row has that id and the submitted files still have that hash.
  Files left half-moved by a kill are put right by ``recover`` (at the start of each run and
  before reading states): moved on when the gradebook already holds their grade, removed when
  it does not. So a kill at any moment keeps every grade already recorded, credits nothing that
  was not graded to the end, and the next run grades what is left.
- **What is left.** A run skips a submission graded with the same submitted files, release,
  catalogue, generators and solutions (``grading_hash``); ``regrade=True`` grades all again.

Progress: a live bar (``rich``) on a terminal; plain lines, one per submission with the count
done, failed and the time left, in a log (CI).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, TYPE_CHECKING

from grader.course import Course, engine_for

if TYPE_CHECKING:
    from sqlalchemy import Table
    from sqlalchemy.engine import Engine

MARKER = ".grading-run.json"
STAGING = "staging"
# The rows nbgrader's autograder reads: the assignment's structure and the students.
STRUCTURE_TABLES = (
    "course",
    "student",
    "assignment",
    "notebook",
    "base_cell",
    "grade_cells",
    "solution_cells",
    "task_cells",
    "source_cell",
)
# The rows one graded submission consists of (parents first).
SUBMISSION_TABLES = ("submitted_assignment", "submitted_notebook", "grade", "comment")
# Kept from the old rows when a submission is graded again (a human's marks).
MANUAL_GRADE = ("manual_score", "extra_credit")
MANUAL_COMMENT = ("manual_comment",)


# -- hashes ----------------------------------------------------------------------------------


def tree_hash(paths: Iterable[Path]) -> str:
    """SHA-256 of the regular files under ``paths`` (names relative to each path, contents)."""
    digest = hashlib.sha256()
    for top in paths:
        files = [top] if top.is_file() else sorted(p for p in top.rglob("*") if p.is_file())
        for path in files:
            if "__pycache__" in path.parts or ".ipynb_checkpoints" in path.parts:
                continue
            name = path.name if path == top else str(path.relative_to(top))
            digest.update(f"{top.name}/{name}\0".encode())
            digest.update(path.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()


def submission_hash(course: Course, assignment: str, student: str) -> str:
    """Hash of what the student submitted (grader/submitted/<student>/<assignment>/)."""
    return tree_hash([course.folder("submitted") / student / assignment])


def grading_hash(course: Course, assignment: str) -> str:
    """Hash of what a grade depends on besides the submission: the student version, the
    assignment's source folder (notebook, catalogue, generators) and the reference solutions."""
    solutions = course.root / "solutions"
    return tree_hash(
        [
            course.folder("release") / assignment,
            course.folder("source") / assignment,
            *([solutions] if solutions.is_dir() else []),
        ]
    )


# -- the gradebook: private copies and the one transaction -----------------------------------


def tables() -> dict[str, Table]:
    """nbgrader's gradebook tables (imported when first needed: the grading process starts its
    first worker before it pays for nbgrader and SQLAlchemy)."""
    from nbgrader.api import Base

    return Base.metadata.tables


def _alembic_version(main: Engine) -> str | None:
    """The schema version nbgrader recorded in the course gradebook (None: none)."""
    from sqlalchemy import text
    from sqlalchemy.exc import SQLAlchemyError

    try:
        with main.connect() as conn:
            return conn.execute(text("SELECT version_num FROM alembic_version")).scalar()
    except SQLAlchemyError:
        return None


def make_template(main: Engine, path: Path, course_id: str) -> None:
    """A private SQLite gradebook at ``path`` with the structure rows of the course's.

    nbgrader's schema with the course gradebook's alembic version, as ``Gradebook`` makes a new
    one, but without its ``alembic heads`` subprocess (seconds on a busy machine): the version
    is read from the course gradebook (``Gradebook`` makes it when there is none)."""
    from nbgrader.api import Base, Gradebook
    from sqlalchemy import delete, select, text

    url = f"sqlite:///{path}"
    version = _alembic_version(main)
    private = engine_for(url)
    if version is None:
        Gradebook(url, course_id).close()  # nbgrader's schema and alembic version
    else:
        Base.metadata.create_all(bind=private)
        with private.begin() as dst:
            dst.execute(text("CREATE TABLE alembic_version (version_num VARCHAR(32) NOT NULL)"))
            dst.execute(text("INSERT INTO alembic_version VALUES (:v)"), {"v": version})
    structure = [Base.metadata.tables[name] for name in STRUCTURE_TABLES]
    with main.connect() as src, private.begin() as dst:
        for table in structure:
            dst.execute(delete(table))
        for table in structure:
            rows = [dict(row) for row in src.execute(select(table)).mappings()]
            if rows:
                dst.execute(table.insert(), rows)
    private.dispose()


def _submission_rows(conn, assignment_id: str, student: str) -> dict[str, list[dict]]:
    """The rows of one student's submission of one assignment, by table."""
    from sqlalchemy import select

    t = tables()
    rows: dict[str, list[dict]] = {name: [] for name in SUBMISSION_TABLES}
    sa = t["submitted_assignment"]
    found = conn.execute(
        select(sa).where(sa.c.assignment_id == assignment_id, sa.c.student_id == student)
    )
    rows["submitted_assignment"] = [dict(r) for r in found.mappings()]
    ids = [r["id"] for r in rows["submitted_assignment"]]
    if ids:
        sn = t["submitted_notebook"]
        found = conn.execute(select(sn).where(sn.c.assignment_id.in_(ids)))
        rows["submitted_notebook"] = [dict(r) for r in found.mappings()]
    notebook_ids = [r["id"] for r in rows["submitted_notebook"]]
    for name in ("grade", "comment"):
        if notebook_ids:
            table = t[name]
            found = conn.execute(select(table).where(table.c.notebook_id.in_(notebook_ids)))
            rows[name] = [dict(r) for r in found.mappings()]
    return rows


def assignment_id(conn, name: str) -> str:
    from nbgrader.api import MissingEntry
    from sqlalchemy import select

    table = tables()["assignment"]
    found = conn.execute(select(table.c.id).where(table.c.name == name)).scalar()
    if found is None:
        raise MissingEntry(f"no assignment {name} in the gradebook")
    return found


def merge_submission(main: Engine, private: Engine, assignment: str, student: str) -> str:
    """Replace the student's submission of ``assignment`` in the course gradebook by the one
    the worker graded into ``private``, in one transaction; return the new submission's id.
    Manual scores, extra credit and manual comments of the old rows are kept."""
    with private.connect() as src:
        new = _submission_rows(src, assignment_id(src, assignment), student)
    if len(new["submitted_assignment"]) != 1:
        raise RuntimeError(f"the worker recorded no submission of {student}")
    from sqlalchemy import delete

    t = tables()
    with main.begin() as conn:
        old = _submission_rows(conn, assignment_id(conn, assignment), student)
        old_notebooks = {r["id"]: r["notebook_id"] for r in old["submitted_notebook"]}
        new_notebooks = {r["id"]: r["notebook_id"] for r in new["submitted_notebook"]}
        for name, fields in (("grade", MANUAL_GRADE), ("comment", MANUAL_COMMENT)):
            kept = {
                (old_notebooks[r["notebook_id"]], r["cell_id"]): r
                for r in old[name]
                if any(r[f] is not None for f in fields)
            }
            for row in new[name]:
                before = kept.get((new_notebooks[row["notebook_id"]], row["cell_id"]))
                if before is not None:
                    row.update({f: before[f] for f in fields})
        for name in reversed(SUBMISSION_TABLES):
            ids = [r["id"] for r in old[name]]
            if ids:
                conn.execute(delete(t[name]).where(t[name].c.id.in_(ids)))
        for name in SUBMISSION_TABLES:
            if new[name]:
                conn.execute(t[name].insert(), new[name])
    return new["submitted_assignment"][0]["id"]


def recorded_submission_id(main: Engine, assignment: str, student: str) -> str | None:
    """The id of the student's submitted-assignment row in the course gradebook, or None."""
    from sqlalchemy import select

    table = tables()["submitted_assignment"]
    with main.connect() as conn:
        return conn.execute(
            select(table.c.id).where(
                table.c.assignment_id == assignment_id(conn, assignment),
                table.c.student_id == student,
            )
        ).scalar()


# -- the folders of one graded submission ----------------------------------------------------


@dataclass
class Places:
    """Where one submission's grading results live: the autograded folder and the records."""

    autograded: Path
    records: Path

    def pending(self, submission_id: str) -> Places:
        """Where a grading run's results wait for the gradebook's transaction."""
        return Places(
            self.autograded.parent / f".pending-{self.autograded.name}-{submission_id}",
            self.records.parent / f".pending-{self.records.name}-{submission_id}",
        )


def places(course: Course, assignment: str, student: str) -> Places:
    return Places(
        course.folder("autograded") / student / assignment,
        course.record_directory() / assignment / student,
    )


def read_marker(folder: Path) -> dict:
    try:
        return json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return {}


def _replace(new: Path, target: Path) -> None:
    """Put the folder ``new`` at ``target`` (renames; the old one is removed after)."""
    old = target.parent / f".old-{target.name}-{uuid.uuid4().hex[:8]}"
    if target.exists():
        target.rename(old)
    target.parent.mkdir(parents=True, exist_ok=True)
    if new.exists():
        new.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def install(place: Places, submission_id: str) -> None:
    """Move the pending results of ``submission_id`` in place (records first, then the
    autograded folder, whose marker makes the grade stand)."""
    pending = place.pending(submission_id)
    if pending.records.exists():
        _replace(pending.records, place.records)
    if pending.autograded.exists():
        _replace(pending.autograded, place.autograded)


def recover(course: Course, main: Engine, assignment: str, students: Iterable[str]) -> None:
    """Finish or undo what a killed run left: the pending results of the submission the
    gradebook holds are moved in place, other pending results and stray old copies removed."""
    for student in students:
        place = places(course, assignment, student)
        found = [
            *place.autograded.parent.glob(f".pending-{assignment}-*"),
            *place.records.parent.glob(f".pending-{student}-*"),
        ]
        if found:
            current = recorded_submission_id(main, assignment, student)
            if current is not None:
                install(place, current)
            for path in found:
                shutil.rmtree(path, ignore_errors=True)
        for path in [
            *place.autograded.parent.glob(f".old-{assignment}-*"),
            *place.records.parent.glob(f".old-{student}-*"),
        ]:
            shutil.rmtree(path, ignore_errors=True)


# -- progress --------------------------------------------------------------------------------


class Progress:
    """Submissions done, failed and the time left: a live bar on a terminal (rich), plain lines
    elsewhere (each line says it)."""

    def __init__(self, total: int, jobs: int, live: bool | None = None, console=None) -> None:
        self.total, self.jobs = total, jobs
        self.done = self.failed = 0
        self.started = time.monotonic()
        self.seconds: list[float] = []
        if live is None:
            live = sys.stdout.isatty() and not os.environ.get("CI")
        self.bar = None
        if live and total:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as Bar

            self.bar = Bar(
                TextColumn("grading"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
                console=console,
            )
            self.task = self.bar.add_task("grading", total=total, failed=0)
            self.bar.start()

    def left(self) -> float:
        """Seconds left, from the mean time per submission so far and the jobs at work."""
        if not self.seconds:
            return float("nan")
        mean = sum(self.seconds) / len(self.seconds)
        return mean * (self.total - self.done) / max(1, min(self.jobs, self.total - self.done))

    def finished(self, line: str, details: list[str], seconds: float, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        self.seconds.append(seconds)
        count = f"[{self.done}/{self.total}]"
        if self.bar is not None:
            self.bar.console.print(f"{count} {line}", *details, sep="\n", highlight=False)
            self.bar.update(self.task, advance=1, failed=self.failed)
            return
        left = self.left()
        when = "" if left != left else f", about {_duration(left)} left"
        print(f"{count} {line}", *details, sep="\n", flush=True)
        counts = f"{self.done} of {self.total} done, {self.failed} failed"
        print(f"    progress: {counts}{when}", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    return f"{seconds // 60} min {seconds % 60} s" if seconds >= 60 else f"{seconds} s"


# -- the run ---------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What grading one submission gave."""

    student: str
    graded: bool
    seconds: float
    reason: str = ""
    extra: dict = field(default_factory=dict)


def shard_of(students: list[str], shard: tuple[int, int] | None) -> list[str]:
    """The students of shard K of N: every N-th of the sorted list, starting at the K-th. Every
    student is in exactly one shard, whichever machine computes it."""
    if shard is None:
        return students
    k, n = shard
    return [s for i, s in enumerate(sorted(students)) if i % n == k - 1]


def sweep_staging(staging: Path) -> None:
    """Remove what runs killed on this machine left in the staging folder (their grading
    process, ``<host>-<pid>-<time>``, is gone); other machines' runs are left alone."""
    host = socket.gethostname()
    for folder in staging.glob(f"{host}-*-*") if staging.is_dir() else []:
        pid = folder.name[len(host) + 1 :].split("-", 1)[0]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            shutil.rmtree(folder, ignore_errors=True)


def _end_with_parent() -> None:
    """SIGKILL when the grading process dies (Linux PR_SET_PDEATHSIG): a killed run leaves no
    worker behind (and the sandbox's launcher ends with its worker in turn)."""
    parent = os.getppid()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(3)


class Run:
    """One autograde run of one assignment: workers, the one writer, the commits."""

    def __init__(
        self,
        course: Course,
        assignment: str,
        jobs: int,
        on_done: Callable[[Outcome], None],
        started: Iterable[subprocess.Popen] = (),
        keep_workers: bool = False,
    ) -> None:
        self.course, self.assignment, self.jobs = course, assignment, max(1, jobs)
        self.on_done = on_done
        # workers started before the run (``start_worker``; idle ones of an earlier run), and
        # after the run those it leaves idle and running for the next one (``keep_workers``)
        self.idle: list[subprocess.Popen] = list(started)
        self.keep_workers = keep_workers
        self.main = engine_for(course.coursedir.db_url)
        self.lock = threading.Lock()  # one commit at a time
        self.report_lock = threading.Lock()  # one report line at a time
        self.ready = threading.Event()  # set: outcomes may be reported (``grade_all``)
        self.ready.set()
        self.grading = grading_hash(course, assignment)
        staging = course.root / "grader" / STAGING
        sweep_staging(staging)
        host = socket.gethostname()
        self.stage = staging / f"{host}-{os.getpid()}-{datetime.now(UTC):%Y%m%dT%H%M%S}"
        self.stage.mkdir(parents=True)
        self.template = self.stage / "template.db"
        make_template(self.main, self.template, course.coursedir.course_id)

    def grade_all(self, students: list[str], meanwhile: Callable[[], None] | None = None) -> None:
        """Grade ``students``: ``jobs`` slots, each with a worker process that grades one
        submission after another (a worker that dies is replaced for the next one).
        ``meanwhile`` runs in this thread once the first submissions are handed over; no
        outcome is reported (``on_done``) before it has returned."""
        queue = list(reversed(students))
        taken = threading.Lock()
        errors: list[BaseException] = []
        workers: set[subprocess.Popen] = set()
        # A worker gets SIGKILL when the thread that started it ends (PR_SET_PDEATHSIG, see
        # _end_with_parent): the slots' workers are started here, in the caller's thread, so
        # that they may outlive the run (keep_workers); one that a slot starts to replace a
        # dead worker ends with its slot.
        with (self.stage / "worker.log").open("a") as log:
            while len(self.idle) < min(self.jobs, len(students)):
                self.idle.append(start_worker(self.course.root, log))
        lasting = set(self.idle)

        def slot(number: int) -> None:
            worker: subprocess.Popen | None = None
            log = (self.stage / f"worker-{number}.log").open("a")
            try:
                while True:
                    with taken:
                        if not queue:
                            break
                        student = queue.pop()
                        if worker is None and self.idle:
                            worker = self.idle.pop()
                            workers.add(worker)
                        if worker is None:
                            worker = start_worker(self.course.root, log)
                            workers.add(worker)
                    outcome = self.grade_one(worker, student)
                    if outcome.extra.get("worker_died") or worker.poll() is not None:
                        worker = None  # it died: the next submission gets a new one
            except BaseException as error:  # reported after the other slots finish
                errors.append(error)
            finally:
                # idle between submissions (every answer read): kept for the next run when
                # asked and the run was not interrupted, otherwise ended at once rather than
                # waiting for its interpreter to tear nbgrader down
                with taken:
                    if (
                        self.keep_workers
                        and not errors
                        and worker in lasting
                        and worker.poll() is None
                    ):
                        self.idle.append(worker)
                    else:
                        stop_worker(worker)
                log.close()

        threads = [threading.Thread(target=slot, args=(n,)) for n in range(self.jobs)]
        if meanwhile is not None:
            self.ready.clear()
        try:
            for thread in threads:
                thread.start()
            try:
                if meanwhile is not None:
                    meanwhile()
            finally:
                self.ready.set()
            for thread in threads:
                thread.join()
        except BaseException:
            # interrupted (Ctrl-C): no new submission; the workers end, what they were
            # grading is not recorded (the earlier grades stand), the next run grades it
            with taken:
                queue.clear()
                self.keep_workers = False
                for worker in workers:
                    with contextlib.suppress(OSError):
                        worker.kill()
            for thread in threads:
                thread.join()
            raise
        finally:
            if not self.keep_workers:
                for idle in self.idle:
                    stop_worker(idle)
                self.idle = []
            shutil.rmtree(self.stage, ignore_errors=True)
            self.main.dispose()
        if errors:
            raise errors[0]

    def grade_one(self, worker: subprocess.Popen, student: str) -> Outcome:
        """Hand one submission to ``worker``; when it is graded, commit it."""
        work = self.stage / student
        work.mkdir()
        database = work / "gradebook.db"
        shutil.copyfile(self.template, database)
        job = {
            "assignment": self.assignment,
            "student": student,
            "db_url": f"sqlite:///{database}",
            "autograded": str(work / "autograded"),
            "records": str(work / "records"),
            "result": str(work / "result.json"),
        }
        hashed = submission_hash(self.course, self.assignment, student)
        start = time.monotonic()
        answer = ""
        try:
            worker.stdin.write(json.dumps(job) + "\n")
            worker.stdin.flush()
            answer = worker.stdout.readline()
        except OSError:
            pass
        seconds = time.monotonic() - start
        result = read_json(work / "result.json")
        try:
            answered = json.loads(answer).get("done") == student
        except ValueError:
            answered = False
        if not answered:  # the worker is gone (or broken: it is ended)
            if worker.poll() is None:
                worker.kill()
            status = worker.wait()
            reason = (
                f"the grading worker was killed by signal {-status}"
                if status < 0
                else f"the grading worker ended (exit status {status}; see its log)"
            )
            outcome = Outcome(student, False, seconds, reason, extra={"worker_died": True})
        elif not result.get("success"):
            outcome = Outcome(student, False, seconds, result.get("reason") or "unknown error")
        else:
            try:
                outcome = self.commit(student, work, hashed, seconds)
            except Exception as error:  # the gradebook refused: the old grade stands
                reason = f"its grade could not be recorded: {type(error).__name__}: {error}"
                outcome = Outcome(student, False, seconds, reason[:300])
        shutil.rmtree(work, ignore_errors=True)
        self.ready.wait()
        with self.report_lock:
            self.on_done(outcome)
        return outcome

    def commit(self, student: str, work: Path, hashed: str, seconds: float) -> Outcome:
        """The worker's results become the student's grade: pending folders, one transaction,
        renames."""
        place = places(self.course, self.assignment, student)
        staged = Places(work / "autograded" / student / self.assignment, work / "records")
        staged_records = staged.records / self.assignment / student
        private = engine_for(f"sqlite:///{work / 'gradebook.db'}")
        try:
            with private.connect() as conn:
                new_id = _submission_rows(conn, assignment_id(conn, self.assignment), student)[
                    "submitted_assignment"
                ][0]["id"]
            marker = {
                "submission_id": new_id,
                "submission_hash": hashed,
                "grading_hash": self.grading,
                "seconds": round(seconds, 1),
                "finished": datetime.now(UTC).isoformat(timespec="microseconds"),
            }
            (staged.autograded / MARKER).write_text(json.dumps(marker) + "\n")
            with self.lock:
                pending = place.pending(new_id)
                for source, target in (
                    (staged.autograded, pending.autograded),
                    (staged_records, pending.records),
                ):
                    target.parent.mkdir(parents=True, exist_ok=True)
                    if source.exists():
                        source.rename(target)
                    else:
                        target.mkdir()  # nothing recorded: the old records go too
                merge_submission(self.main, private, self.assignment, student)
                install(place, new_id)
        finally:
            private.dispose()
        return Outcome(student, True, seconds)


def start_worker(root: Path, log: IO) -> subprocess.Popen:
    """A grading worker (``python -m grader.autograde worker``) in the course folder ``root``;
    what it logs goes to ``log``. It imports nbgrader while the caller goes on."""
    return subprocess.Popen(
        [sys.executable, "-m", "grader.autograde", "worker"],
        cwd=root,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
        bufsize=1,
    )


def stop_worker(worker: subprocess.Popen | None) -> None:
    """End a worker that is grading nothing (given nothing yet, or every answer read)."""
    if worker is None:
        return
    with contextlib.suppress(OSError):
        worker.stdin.close()
    if worker.poll() is None:
        worker.kill()
    worker.wait()


def read_json(path: Path) -> dict:
    """The JSON object in ``path``, or {} when there is none or it is not JSON."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


# -- the worker ------------------------------------------------------------------------------


def worker() -> int:
    """Grade submissions one after another, as the grading process asks: one JSON job per line
    on stdin (assignment, student, private gradebook URL and folders, result file), graded by
    nbgrader's autograder; the result (JSON) goes to the job's result file, then one line on
    stdout says it is there. What nbgrader prints goes to stderr (the worker's log)."""
    _end_with_parent()
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    from grader.commands import last_error
    from grader.course import load_config, put_own_scripts_on_path

    put_own_scripts_on_path()
    # what grading imports (nbgrader's apps and autograder, the course's preprocessors), now,
    # while the grading process prepares the first job rather than after it is handed over
    from nbgrader.apps.api import NbGraderAPI  # noqa: F401
    from nbgrader.converters import Autograde  # noqa: F401

    load_config()
    for line in sys.stdin:
        job = json.loads(line)
        config = load_config()
        config.CourseDirectory.db_url = job["db_url"]
        config.CourseDirectory.autograded_directory = job["autograded"]
        config.CompareResults.record_directory = job["records"]
        course = Course(config)
        start = time.monotonic()
        try:
            result = course.api.autograde(
                job["assignment"], job["student"], force=True, create=True
            )
            notebooks = course.notebook_names(job["assignment"])
        except Exception as error:  # one submission's failure, not the worker's
            result, notebooks = {"success": False, "error": repr(error)}, []
        folder = Path(job["autograded"]) / job["student"] / job["assignment"]
        complete = bool(notebooks) and all((folder / f"{n}.ipynb").is_file() for n in notebooks)
        out = {
            "success": bool(result["success"]) and complete,
            "seconds": round(time.monotonic() - start, 2),
        }
        if not out["success"]:
            out["reason"] = last_error(result)
        Path(job["result"]).write_text(json.dumps(out))
        answers.write(json.dumps({"done": job["student"]}) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Grading worker (started by grader.course).")
    parser.add_argument("command", choices=["worker"])
    parser.parse_args(argv)
    return worker()


if __name__ == "__main__":
    raise SystemExit(main())
