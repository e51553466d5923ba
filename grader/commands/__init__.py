"""The instructor commands, one module each (in the manner of nbgrader's ``apps/``).

Each module has ``run(course, assignment, ...)``, taking the paths and configuration
(``grader.course.Course``) and, where it reads the state of the class, the ledger
(``grader.ledger.Ledger``); ``grader.course.main`` dispatches to them by name, so a command
imports only what it needs. This package holds what they share: how paths are shown, the
telling line of a failed nbgrader call, writing a file atomically, the deadlines written into
the gradebook (``grades`` and ``feedback``).
"""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from grader.ledger import Ledger


def shown(path: Path, root: Path) -> str:
    """A path relative to the course root when it is inside it."""
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def last_error(result: dict) -> str:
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


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the new one, never part."""
    partial = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.partial")
    partial.write_text(text)
    os.replace(partial, path)


def apply_deadlines(gb, ledger: Ledger) -> int:
    """The assignment's due date, and each graded submission's extension, time and penalty,
    into the gradebook; a warning or an error per student printed (1 if there is an error)."""
    import sys

    from grader import deadlines

    lates = {s: e.late for s, e in ledger.entries.items() if e.graded and e.late is not None}
    due = ledger.deadlines.due.get(ledger.assignment)
    if due is None:
        return 0  # no due date in grader/deadlines.toml: the gradebook is left as it is
    deadlines.to_gradebook(gb, ledger.assignment, due, lates)
    status = 0
    for student, late in sorted(lates.items()):
        if late.error:
            print(
                f"error: {ledger.assignment}: {late.error}; no late penalty applied",
                file=sys.stderr,
            )
            status = 1
        elif late.warning:
            print(f"warning: {ledger.assignment}: {late.warning}", file=sys.stderr)
        if late.penalty:
            print(f"{student}: {ledger.assignment}: {late.words()}, {late.penalty:g} point(s) off")
    return status
