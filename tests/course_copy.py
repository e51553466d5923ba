"""What the grading tests share: a copy of the course to grade in, the answers a student
would type, and polling until processes are gone. (Not a test module; the grading tests
import it.)"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import nbformat

from grader.course import SETTINGS
from grader.selfcheck import answer_cells

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "so3-exp-log"

# What grading writes under grader/ and under solutions/: never copied into a fresh course.
GENERATED = shutil.ignore_patterns(
    "__pycache__",
    "gradebook.db*",
    "release",
    "submitted",
    "autograded",
    "feedback",
    "feedback-exchange",
    "solution",
    "grades*.csv",
    "backups",
    "reports",
)


def copy_course(
    dest: Path, *, with_solutions: bool = True, assignments: tuple[str, ...] = (ASSIGNMENT,)
) -> Path:
    """The grading part of the course in ``dest``: ``grader/`` (scripts, configuration,
    sandbox) without anything generated, the sources of the assignments named and
    ``solutions/`` (the grader computes the expected values with it; the sandbox keeps it from
    the submissions)."""
    shutil.copytree(ROOT / "grader", dest / "grader", ignore=GENERATED)
    for name in assignments:
        shutil.copytree(ROOT / "notebooks" / name, dest / "notebooks" / name)
    if with_solutions:
        shutil.copytree(ROOT / "solutions", dest / "solutions", ignore=GENERATED)
    return dest


def solution_code(source: nbformat.NotebookNode) -> dict[str, str]:
    """The source notebook's answers by cell id, without the solution delimiters (what a
    student types)."""
    return answer_cells(source)


def submit(
    course: Path,
    assignment: str,
    notebook: str,
    student: str,
    answers: dict[str, str],
    overrides: dict[str, str] | None = None,
    *,
    blank: bool = False,
    edit: Callable[[nbformat.NotebookNode], None] | None = None,
) -> Path:
    """Put a submission of ``student`` into ``course``'s submitted folder and return its path:
    the released notebook with ``answers`` (or, per cell id, ``overrides``) in its answer cells,
    none if ``blank``, then changed by ``edit`` if given."""
    released = course / "grader" / "release" / assignment / f"{notebook}.ipynb"
    nb = nbformat.read(released, as_version=4)
    if not blank:
        for cell in nb.cells:
            if cell.id in answers:
                cell.source = (overrides or {}).get(cell.id, answers[cell.id])
    if edit is not None:
        edit(nb)
    folder = course / "grader" / "submitted" / student / assignment
    folder.mkdir(parents=True)
    path = folder / f"{notebook}.ipynb"
    nbformat.write(nb, path)
    return path


def wait_until(predicate: Callable[[], object], seconds: float = 30.0) -> bool:
    """Poll ``predicate`` until it is true or ``seconds`` have passed; return its last value."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return bool(predicate())


def host_processes(marker: str, under: str) -> list[str]:
    """Processes whose command line holds ``marker`` or whose working directory is under
    ``under`` (this process excepted), as lines to show."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
            cwd = os.readlink(entry / "cwd")
        except OSError:
            continue
        if marker.encode() in cmdline or cwd.startswith(under):
            shown = cmdline.replace(b"\0", b" ")[:200]
            found.append(f"{entry.name}: {shown!r} in {cwd}")
    return found


def course_env(**settings: str) -> dict[str, str]:
    """This environment without the course's settings (its defaults apply: SQLite gradebook in
    the copy, the sandbox on), Python's warnings off, plus ``settings``."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for name in SETTINGS:
        env.pop(name, None)
    return {**env, **settings}


def run_course(
    root: Path, *args: str, env: dict[str, str] | None = None, timeout: float = 900
) -> subprocess.CompletedProcess:
    """``python -m grader.course ARGS`` in the course copy ``root`` (output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "grader.course", *args],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=course_env() if env is None else env,
    )


def grade_rows(root: Path, env: dict[str, str] | None = None) -> dict[tuple[str, str], str]:
    """(student, grade id) -> score (or status) from ``grades``' per-question CSV."""
    result = run_course(root, "grades", env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    with (root / "grader" / "grades-by-question.csv").open() as handle:
        return {(r["student"], r["grade_id"]): r["score"] for r in csv.DictReader(handle)}


def start_course(
    root: Path, *args: str, until: str, env: dict[str, str] | None = None
) -> subprocess.Popen:
    """``python -m grader.course ARGS`` started in ``root``, returned once it has printed a
    line containing ``until`` (its output is a pipe: read the rest from ``.stdout``)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "grader.course", *args],
        cwd=root,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=course_env() if env is None else env,
    )
    for line in process.stdout:
        if until in line:
            break
    return process
