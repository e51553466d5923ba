"""``course.py publish [assignment]``: the released student version into nbgrader's exchange
(``release_assignment``), where students fetch it; publishing again replaces it. Before, the
instructor's folders are closed to other users of a shared host (``close_to_others``)."""

from __future__ import annotations

import stat
import sys
from pathlib import Path

from grader.commands import last_error, shown
from grader.course import Course


def close_to_others(course: Course) -> list[Path]:
    """Take other users' rights off the instructor's folders (grader/, the sources, the
    solutions, an SQLite gradebook), which the students of a shared host must not read;
    the group's rights stay (instructors may share a group). Returns what changed."""
    paths = [course.grader, course.folder("source"), course.root / "solutions"]
    if course.coursedir.db_url.startswith("sqlite:///"):
        paths.append(Path(course.coursedir.db_url[len("sqlite:///") :]))
    changed = []
    for path in paths:
        if path.exists() and path.stat().st_mode & 0o007:
            path.chmod(stat.S_IMODE(path.stat().st_mode) & ~0o007)
            changed.append(path)
    return changed


def close(course: Course) -> None:
    for path in close_to_others(course):
        print(f"closed to other users: {shown(path, course.root)}", flush=True)


def run(course: Course, assignment: str) -> int:
    """The released student version into the exchange."""
    released = course.folder("release") / assignment
    if not released.is_dir():
        print(f"no student version {released}: run `course.py release` first", file=sys.stderr)
        return 1
    close(course)
    result = course.api.release_assignment(assignment)
    if not result["success"]:
        print(f"publish of {assignment} failed: {last_error(result)}", file=sys.stderr)
        return 1
    outbound = course.exchange_root() / course.coursedir.course_id / "outbound" / assignment
    print(f"published {assignment} into {outbound}")
    return 0
