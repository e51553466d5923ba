"""Backups of the gradebook before grading (instructors only): ``grader/backups/``.

An SQLite gradebook is copied with the sqlite3 backup API (consistent even while open), a
PostgreSQL one dumped with ``pg_dump`` (custom format, for ``pg_restore``); the newest
``KEEP_BACKUPS`` are kept. The folder holds student data and is never committed.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from grader.course import Course

KEEP_BACKUPS = 20
PG_DUMP_SECONDS = 600  # a gradebook of a few thousand submissions dumps in seconds


def _folder(course: Course) -> Path:
    folder = course.grader / "backups"
    folder.mkdir(exist_ok=True)
    (folder / ".gitignore").write_text("# student data: never committed\n*\n")
    return folder


def _stamp() -> str:
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")


def backup_gradebook(course: Course) -> Path | None:
    """Copy an SQLite gradebook to grader/backups/gradebook-<UTC time>.db, a PostgreSQL one
    with pg_dump (``backup_postgres``); keep the newest KEEP_BACKUPS. None for other URLs."""
    url = course.coursedir.db_url
    if url.startswith("postgresql"):
        return backup_postgres(course)
    if not url.startswith("sqlite:///"):
        return None
    source = Path(url[len("sqlite:///") :])
    if not source.is_file():
        return None
    folder = _folder(course)
    target = folder / f"gradebook-{_stamp()}.db"
    with sqlite3.connect(source) as src, sqlite3.connect(target) as dst:
        src.backup(dst)
    src.close()
    dst.close()
    for old in sorted(folder.glob("gradebook-*.db"))[:-KEEP_BACKUPS]:
        old.unlink()
    return target


def backup_postgres(course: Course) -> Path | None:
    """pg_dump of a PostgreSQL gradebook to grader/backups/gradebook-<UTC time>.dump (custom
    format, for pg_restore; one consistent snapshot while graders write). Without pg_dump, or
    when it fails (say, older than the server), a warning and None: grading goes on."""
    from sqlalchemy.engine import make_url

    pg_dump = shutil.which("pg_dump")
    if pg_dump is None:
        print(
            "warning: gradebook on PostgreSQL NOT backed up: no pg_dump "
            "(Debian's postgresql-client)",
            file=sys.stderr,
            flush=True,
        )
        return None
    url = make_url(course.coursedir.db_url)
    env = {**os.environ}
    if url.password is not None:
        env["PGPASSWORD"] = str(url.password)  # not on the command line
    libpq = url.set(drivername="postgresql", password=None)
    folder = _folder(course)
    target = folder / f"gradebook-{_stamp()}.dump"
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
