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
``notebooks/`` with a ``catalogue.toml`` (``grader.catalogue``). Each command is a module of
``grader/commands/`` (``run(course, assignment, ...)``), imported only when it runs; this module
holds the paths and configuration (``Course``) and dispatches (``main``).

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
read the same records, through the ledger (``grader/ledger.py``), built once per command.
``--student NAME`` (repeatable) grades only those students.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import shutil
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import nbformat
    from nbgrader.api import Gradebook
    from nbgrader.apps.api import NbGraderAPI
    from sqlalchemy.engine import Engine
    from traitlets.config import Config

    from grader.catalogue import Assignment

GRADER = Path(__file__).resolve().parent
SQLITE_WAIT_SECONDS = 120  # how long a writer waits for another's SQLite lock
# The settings of grading read from the environment (by nbgrader_config.py: gradebook, sandbox,
# kernel, clock limits; by the catalogue: the term's seed of the hidden inputs): what the tests
# and the benchmarks remove from their environment to grade with the course's defaults.
SETTINGS = (
    "SO3_GRADEBOOK_URL",
    "SO3_SANDBOX",
    "SO3_KERNEL_NAME",
    "SO3_CELL_TIMEOUT",
    "SO3_OUTPUT_TIMEOUT",
    "SO3_CALL_TIME_LIMIT",
    "SO3_TERM_SEED",
)
# command -> its module under grader/commands/
COMMANDS = {
    "release": "release",
    "autograde": "autograde",
    "feedback": "feedback",
    "grades": "grades",
    "report": "report",
    "publish": "publish",
    "collect": "collect",
    "return-feedback": "return_feedback",
}
# Commands that read the gradebook and the course folders and run none of nbgrader's apps: in
# a process of their own they import nbgrader's modules without its package __init__
# (nbgrader_without_server_extensions). autograde does too, once its first worker has started.
GRADEBOOK_READERS = ("grades", "report")


def load_config() -> Config:
    """The course's nbgrader configuration (grader/nbgrader_config.py)."""
    from traitlets.config.loader import PyFileConfigLoader

    return PyFileConfigLoader("nbgrader_config.py", path=str(GRADER)).load_config()


class Course:
    """The course's folders, gradebook and configuration (and nbgrader's API on them)."""

    def __init__(self, config: Config | None = None) -> None:
        from nbgrader.coursedir import CourseDirectory

        self.config = config if config is not None else load_config()
        self.coursedir = CourseDirectory(config=self.config)
        self.root = Path(self.coursedir.root)
        self.grader = GRADER  # grader/: reports, backups, staging, CSV files
        self._api: NbGraderAPI | None = None
        self._engine: Engine | None = None
        self._notebooks: dict[str, list[str]] = {}
        self._released: dict[Path, nbformat.NotebookNode] = {}

    @property
    def api(self) -> NbGraderAPI:
        """nbgrader's API on the course (made once)."""
        if self._api is None:
            from nbgrader.apps.api import NbGraderAPI

            alembic_head_in_this_process()
            self._api = NbGraderAPI(coursedir=self.coursedir, config=self.config)
            self._api.log.setLevel(logging.WARNING)
        return self._api

    def folder(self, name: str) -> Path:
        """One of the configured folders (release, submitted, autograded, feedback, source)."""
        return self.root / getattr(self.coursedir, f"{name}_directory")

    @property
    def reports(self) -> Path:
        """grader/reports/: autograde's and the class reports, the records, the failures."""
        return self.grader / "reports"

    def record_directory(self) -> Path:
        return Path(self.config.CompareResults.record_directory)

    def failure_path(self, assignment: str, student: str) -> Path:
        """Why the last grading of a submission failed (JSON), until it is graded."""
        return self.reports / "failures" / assignment / f"{student}.json"

    def exchange_root(self) -> Path:
        return Path(self.config.Exchange.root)

    def gradebook(self) -> Gradebook:
        from nbgrader.api import Gradebook

        alembic_head_in_this_process()
        return Gradebook(self.coursedir.db_url, self.coursedir.course_id)

    def engine(self) -> Engine:
        """An SQLAlchemy engine on the gradebook (made once)."""
        if self._engine is None:
            self._engine = engine_for(self.coursedir.db_url)
        return self._engine

    def assignments(self) -> list[str]:
        """Every assignment of the course: the folders of the source folder with a catalogue."""
        from grader.catalogue import assignment_folders

        return [folder.name for folder in assignment_folders(self.folder("source"))]

    def assignment(self, name: str) -> Assignment:
        """The catalogue of an assignment (CatalogueError if it has none or a broken one)."""
        from grader.catalogue import CATALOGUE, Assignment, CatalogueError

        folder = self.folder("source") / name
        if not (folder / CATALOGUE).is_file():
            raise CatalogueError(f"{folder} is not an assignment (no catalogue.toml)")
        return Assignment.load(folder)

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
        import nbformat

        path = self.folder("release") / assignment / name
        if path not in self._released:
            self._released[path] = nbformat.read(path, 4)
        return self._released[path]


def engine_for(url: str) -> Engine:
    """An engine on a gradebook URL; SQLite writers wait for each other's locks."""
    from sqlalchemy import create_engine

    if url.startswith("sqlite"):
        return create_engine(url, connect_args={"timeout": SQLITE_WAIT_SECONDS})
    return create_engine(url, pool_pre_ping=True)


def default_jobs() -> int:
    """Submissions graded at a time by default: the cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def nbgrader_without_server_extensions() -> None:
    """Make ``import nbgrader.<module>`` load that module without nbgrader's package
    ``__init__``, which imports its Jupyter server extensions (the exchange, every app and
    preprocessor, nbconvert, tornado handlers): seconds that a process which only reads the
    gradebook and the course folders does not need. Only for such a process (the grading
    process of ``autograde``, whose workers import nbgrader as a whole), and only before
    anything imported nbgrader."""
    import importlib.util

    if "nbgrader" in sys.modules:
        return
    spec = importlib.util.find_spec("nbgrader")
    if spec is None or not spec.submodule_search_locations:
        return
    sys.modules["nbgrader"] = importlib.util.module_from_spec(spec)  # not executed
    from nbgrader._version import __version__

    sys.modules["nbgrader"].__version__ = __version__


def alembic_head_in_this_process() -> None:
    """Make nbgrader learn its gradebook schema's alembic revision here, not from a process.

    A new gradebook gets the head revision of nbgrader's migration scripts, which nbgrader reads
    from the output of an ``alembic heads`` process (``nbgrader.api.get_alembic_version``):
    that process imports nbgrader as a whole and its jsonschema compiles the grammars
    ``grader/__init__.py`` keeps from the course's own processes, several seconds of CPU for
    each new gradebook. alembic's ``ScriptDirectory`` reads the same scripts' head here."""
    import nbgrader.api

    if getattr(nbgrader.api.get_alembic_version, "in_this_process", False):
        return

    def head() -> str:
        from alembic.config import Config as AlembicConfig
        from alembic.script import ScriptDirectory

        config = AlembicConfig()
        config.set_main_option(
            "script_location", str(Path(nbgrader.api.__file__).parent / "alembic")
        )
        return ScriptDirectory.from_config(config).get_current_head()

    head.in_this_process = True  # type: ignore[attr-defined]
    nbgrader.api.get_alembic_version = head


def put_own_scripts_on_path() -> None:
    """nbgrader's gradebook runs the ``alembic`` command: find it next to this interpreter."""
    scripts = str(Path(sys.executable).parent)
    if shutil.which("alembic") is None:
        os.environ["PATH"] = scripts + os.pathsep + os.environ.get("PATH", "")


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``K/N`` -> (K, N) with 1 <= K <= N; None for None."""
    if text is None:
        return None
    try:
        k, n = (int(part) for part in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard takes K/N (for example 2/3), not {text!r}") from None
    if not 1 <= k <= n:
        raise ValueError(f"--shard {text}: K must be between 1 and N")
    return k, n


def main(argv: list[str] | None = None, *, own_process: bool = False) -> int:
    """Run one command (``own_process``: this process runs nothing else, as with ``python -m
    grader.course``)."""
    parser = argparse.ArgumentParser(description="Instructor commands of the course.")
    parser.add_argument("command", choices=list(COMMANDS))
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
    shard = None
    if args.shard is not None:
        try:
            shard = parse_shard(args.shard)
        except ValueError as error:
            parser.error(str(error))
    if args.jobs is not None and args.jobs < 1:
        parser.error("--jobs takes a number of at least 1")
    put_own_scripts_on_path()
    if own_process and args.command in GRADEBOOK_READERS:
        nbgrader_without_server_extensions()
    command = importlib.import_module(f"grader.commands.{COMMANDS[args.command]}")
    if args.command == "autograde":
        command.prepare()  # the first worker starts while this process reads the course
        if own_process:
            nbgrader_without_server_extensions()
    from sqlalchemy.exc import SAWarning

    warnings.filterwarnings("ignore", category=SAWarning)  # nbgrader's, on a failed submission
    course = Course()
    if args.command == "grades":
        return command.run(course, args.assignment)
    names = [args.assignment] if args.assignment else course.assignments()
    if not names:
        print(f"no assignment under {course.folder('source')} (no catalogue.toml)", file=sys.stderr)
        return 1
    status = 0
    for name in names:
        if len(names) > 1:
            print(f"== {name}", flush=True)
        if args.command == "autograde":  # its workers go on to the next assignment's run
            try:
                status |= command.run(
                    course,
                    name,
                    args.student,
                    jobs=args.jobs,
                    shard=shard,
                    regrade=args.regrade,
                    keep_workers=name != names[-1],
                )
            except KeyboardInterrupt:
                print(
                    "interrupted: the grades recorded so far stand; the next autograde grades "
                    "what is left",
                    file=sys.stderr,
                )
                return 130
        else:
            status |= command.run(course, name)
    if own_process and args.command == "autograde":
        exit_now(status)
    return status


def exit_now(status: int) -> None:
    """End this process with ``status`` as ``sys.exit`` would, without the interpreter's
    teardown of every module (most of a second after ``autograde``, which loads nbgrader,
    nbconvert and SQLAlchemy): the exit handlers run and the output is flushed first."""
    import atexit

    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    raise SystemExit(main(own_process=True))
