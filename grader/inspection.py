"""Static inspection of a submitted notebook, before and beside grading (instructors only).

Nothing here runs student code:

- ``tampering(submitted, released)``: how a submitted notebook differs from the released one in
  its read-only and test cells (by grade id and nbgrader's checksum), in words;
- ``suspicious(submitted)``: answer code that reaches into the grading machinery (for a human);
- ``inspect(folder, notebooks, released)``: both for every notebook of a submission, and the
  problems of its files (a notebook missing, not valid JSON, without cells).

The ledger (``grader/ledger.py``) inspects each submission once per command; the autograde
report, the class report and the CSV files' ``review`` column read what it found.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from nbgrader.utils import compute_checksum, is_grade, is_locked, is_solution

if TYPE_CHECKING:
    from nbformat import NotebookNode

# Answer code that names the grading machinery: not proof of cheating, worth a human look.
SUSPICIOUS = {
    r"\bimport grading\b|\bfrom grading\b|\bgrading\.\w|[\"']grading[\"']": (
        "the grading module (grading.py)"
    ),
    r"\bsys\.modules\b": "sys.modules",
    r"\bget_ipython\b|\bInteractiveShell\b": "the IPython shell (get_ipython)",
    r"\bsetprofile\b|\bsettrace\b": "the profiler or tracer (sys.setprofile/settrace)",
    r"\bCheckError\b|\b_guarded\b|\b_no_shortcuts\b|\b_Tripwire\b|\bINPUTS_FILE\b|"
    r"grading-inputs": "the grading helpers",
    r"\bbuiltins\b|__builtins__": "the builtins",
    r"\bsignal\.(signal|setitimer|alarm)\b": "the time-limit signal",
    r"(?m)^\s*(np|numpy|sp|sympy|sys|math|builtins)\.[\w.]+\s*=[^=]|\bsetattr\(": (
        "an assignment to a library's attribute"
    ),
    r"\bsys\.path\b": "the import path (sys.path)",
    r"\bsocket\b|\burllib\b|\bhttp\.client\b|\brequests\b": "the network (sockets)",
    r"\bsqlite3\b": "a database (sqlite3)",
    r"\bsubprocess\b|\bos\.(fork|exec\w*|spawn\w*|system|popen)\b|\bmultiprocessing\b": (
        "starting processes"
    ),
    r"\bos\._exit\b|\bos\.kill\b": "ending processes (os._exit, os.kill)",
    r"\bctypes\b": "native code (ctypes)",
    r"\bos\.(walk|listdir|scandir)\b|\bglob\b|\bopen\(\s*['\"]/": (
        "the file system outside the notebook"
    ),
    r"\b(f_back|f_locals|f_globals|tb_frame|gi_frame)\b": "stack frames",
    r"\bzlib\b|\bbase64\b|\bbinascii\b|\bmarshal\b|\bpickle\b": "decoding packed data",
    r"\b__import__\b|\bimportlib\b|\bexec\(|\beval\(|\bcompile\(": "dynamic code (exec, eval)",
    r"\bdisplay\(|\bpublish_display_data\b|vnd\.course-grading|\bIPython\b": (
        "sending outputs (IPython.display)"
    ),
    r"\bglobals\(\)|\bvars\(|__dict__|__code__|__globals__": "namespaces or code objects",
}


def nbgrader_metadata(cell: NotebookNode) -> dict:
    """The nbgrader metadata of a cell (empty if none)."""
    return cell.get("metadata", {}).get("nbgrader", {})


def grade_id_of(cell: NotebookNode) -> str | None:
    """The nbgrader grade id of a cell, or None."""
    return nbgrader_metadata(cell).get("grade_id")


def _kind(cell: NotebookNode) -> str:
    if is_grade(cell):
        return "test cell"
    if is_solution(cell):
        return "answer cell"
    return "read-only cell"


def tampering(submitted: NotebookNode, released: NotebookNode) -> list[str]:
    """Changes of read-only and test cells, points and cell ids, e.g. 'test cell X was modified'.

    Compared with the released notebook by grade id: a read-only or test cell that is missing
    ('deleted'), appears more than once ('duplicated'), changed type ('converted'), changed its
    source ('modified', nbgrader's checksum differs), its points or its nbgrader flags, or a cell
    with a grade id the assignment does not have.
    """
    found: list[str] = []
    reference = {grade_id_of(c): c for c in released.cells if grade_id_of(c)}
    seen: dict[str, list[NotebookNode]] = {}
    for cell in submitted.cells:
        grade_id = grade_id_of(cell)
        if grade_id is None:
            continue
        if grade_id not in reference:
            found.append(f"cell with unknown grade id {grade_id!r} (renamed or invented)")
            continue
        seen.setdefault(grade_id, []).append(cell)
    for grade_id, original in reference.items():
        kind = _kind(original)
        copies = seen.get(grade_id, [])
        if not copies:
            if kind != "answer cell":
                found.append(f"{kind} {grade_id} was deleted")
            continue
        if len(copies) > 1:
            found.append(f"{kind} {grade_id} was duplicated ({len(copies)} copies)")
        for cell in copies:
            if cell.cell_type != original.cell_type:
                found.append(
                    f"{kind} {grade_id} was converted from {original.cell_type} to {cell.cell_type}"
                )
            flags = ("grade", "solution", "locked")
            if any(
                bool(nbgrader_metadata(cell).get(f)) != bool(nbgrader_metadata(original).get(f))
                for f in flags
            ):
                found.append(f"{kind} {grade_id} had its nbgrader flags changed")
            if is_grade(original):
                points = nbgrader_metadata(cell).get("points")
                try:
                    changed = float(points) != float(nbgrader_metadata(original)["points"])
                except (TypeError, ValueError):
                    changed = True
                if changed:
                    found.append(
                        f"{kind} {grade_id} had its points changed to {points!r} "
                        f"(released: {nbgrader_metadata(original)['points']:g})"
                    )
            if is_locked(original) and cell.get("source") != original.source:
                found.append(f"{kind} {grade_id} was modified")
            elif is_locked(original) and _checksum(cell) != _checksum(original):
                found.append(f"{kind} {grade_id} was modified (checksum differs)")
            if cell.get("id") and original.get("id") and cell.id != original.id:
                found.append(
                    f"{kind} {grade_id} has cell id {cell.id!r} (released: {original.id!r})"
                )
    return found


def _checksum(cell: NotebookNode) -> str | None:
    try:
        return compute_checksum(cell)
    except (KeyError, TypeError, ValueError):
        return None


def suspicious(submitted: NotebookNode) -> list[str]:
    """Answer and extra code cells that mention the grading machinery, e.g. sys.modules."""
    found = []
    for index, cell in enumerate(submitted.cells):
        if cell.get("cell_type") != "code" or is_locked(cell):
            continue
        name = grade_id_of(cell) or f"cell {index + 1}"
        for pattern, what in SUSPICIOUS.items():
            if re.search(pattern, cell.get("source", "")):
                found.append(f"{name} mentions {what}")
    return found


@dataclass
class Findings:
    """What inspecting a submission's files found (each a line, for a human)."""

    problems: list[str] = field(default_factory=list)
    tampering: list[str] = field(default_factory=list)
    suspicious: list[str] = field(default_factory=list)


def inspect(
    folder: Path, notebooks: list[str], released: Callable[[str], NotebookNode]
) -> Findings:
    """Problems of the files, tampering with locked cells and suspicious code of the submission
    in ``folder``: ``notebooks`` are the assignment's notebook names, ``released(file name)``
    the student version of one."""
    import nbformat

    found = Findings()
    for name in notebooks:
        path = folder / f"{name}.ipynb"
        if not path.is_file():
            others = sorted(p.name for p in folder.glob("*.ipynb"))
            found.problems.append(
                f"no {path.name} (found: {', '.join(others) or 'no notebook'}): 0 points"
            )
            continue
        try:
            submitted = nbformat.read(path, as_version=4)
        except Exception as error:  # any unreadable file is a finding, not a crash
            found.problems.append(f"{path.name} is not a valid notebook: {error}"[:300])
            continue
        if not submitted.cells:
            found.problems.append(f"{path.name} has no cells")
        prefix = "" if len(notebooks) == 1 else f"{name}: "
        found.tampering += [prefix + t for t in tampering(submitted, released(path.name))]
        found.suspicious += [prefix + t for t in suspicious(submitted)]
    return found
