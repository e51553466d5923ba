"""The instructor commands, one module each (in the manner of nbgrader's ``apps/``).

Each module has ``run(course, assignment, ...)``, taking the paths and configuration
(``grader.course.Course``) and, where it reads the state of the class, the ledger
(``grader.ledger.Ledger``); ``grader.course.main`` dispatches to them by name, so a command
imports only what it needs. This package holds what they share: how paths are shown, the
telling line of a failed nbgrader call, writing a file atomically.
"""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path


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
