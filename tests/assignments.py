"""The assignments of the course as test data (not a test module): every folder under
``notebooks/`` with a ``catalogue.toml``, and its known mistakes, ``mistakes.toml``.

``mistakes.toml`` holds one ``[[mistake]]`` per mistake a student makes:

    [[mistake]]
    name = "textbook_log"          # a student's name in the grading tests
    why = "..."                    # the bug in words, and why it costs what it costs
    loses = ["log_so3_tiny", ...]  # the graded cells (grade ids) it must lose, from the bug
    batch = true                   # optional: the one mistake the sandboxed batch submits
    [mistake.answers]              # answer cell id -> the code the student typed
    log_so3_answer = '''
    def log_so3(R): ...
    '''
    [mistake.messages]             # optional: grade id (a lost cell) -> text its message holds
    log_so3_near_pi = "..."

Answer cells not named keep the source notebook's solution. Besides the mistakes, what the
assignment is designed to be: ``total`` (its points), ``required`` (the grade ids of the
graded cells its brief names) and ``[[input]]`` tables, what the inputs of a graded cell must
visit (the regimes the assignment is about): ``grade_id``, ``why`` and ``holds``, a Python
expression over ``x`` (the cell's inputs, one per row) with ``np`` (NumPy), ``expm`` and
``Rotation`` (SciPy) that must be true.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import nbformat

from grader.catalogue import Assignment, assignment_folders
from grader.selfcheck import answer_cells

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
MISTAKES = "mistakes.toml"
# every assignment folder of the course
ASSIGNMENTS: list[Path] = assignment_folders(NOTEBOOKS)

_MISTAKE_KEYS = {"name", "why", "loses", "answers", "batch", "messages"}
_INPUT_KEYS = {"grade_id", "why", "holds"}


class MistakesError(ValueError):
    """A malformed ``mistakes.toml``: the message names the file and the entry."""


@dataclass(frozen=True)
class Mistake:
    """A known mistake: the answer cells a student typed and the graded cells it must lose."""

    name: str
    why: str
    loses: frozenset[str]
    answers: dict[str, str]
    batch: bool = False
    messages: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class InputCheck:
    """What the inputs of one graded cell must visit: ``holds`` is true of them."""

    grade_id: str
    why: str
    holds: str


def notebook_name(folder: Path) -> str:
    """The file name of the assignment's notebook (``<notebook>.ipynb``)."""
    return f"{_assignment(folder).notebook}.ipynb"


def solution_answers(folder: Path) -> dict[str, str]:
    """The source notebook's answer cells by cell id, without the solution delimiters."""
    return dict(_solution_answers(Path(folder)))


def mistakes(folder: Path) -> list[Mistake]:
    """The known mistakes of the assignment in ``folder``, in the file's order."""
    return list(_load(Path(folder))[0])


def batch_mistake(folder: Path) -> Mistake:
    """The one mistake marked ``batch = true`` (the sandboxed end-to-end batch submits it)."""
    marked = [m for m in mistakes(folder) if m.batch]
    if len(marked) != 1:
        raise MistakesError(
            f"{Path(folder) / MISTAKES}: {len(marked)} mistakes have batch = true (one must)"
        )
    return marked[0]


def input_checks(folder: Path) -> list[InputCheck]:
    """The ``[[input]]`` checks of the assignment in ``folder``."""
    return list(_load(Path(folder))[1])


def stated_total(folder: Path) -> float:
    """The points the assignment is designed for (``total``)."""
    return _load(Path(folder))[2]


def required(folder: Path) -> list[str]:
    """The grade ids the assignment's brief names (``required``): each must be graded."""
    return list(_load(Path(folder))[3])


@cache
def _assignment(folder: Path) -> Assignment:
    return Assignment.load(Path(folder))


@cache
def _solution_answers(folder: Path) -> dict[str, str]:
    nb = nbformat.read(folder / f"{_assignment(folder).notebook}.ipynb", as_version=4)
    return answer_cells(nb)


def _strings(value: object, where: str, key: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise MistakesError(f"{where}: {key} must be a list of grade ids")
    return value


def _table(value: object, where: str, key: str) -> dict[str, str]:
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise MistakesError(f"{where}: [mistake.{key}] must map names to strings")
    return dict(value)


@cache
def _load(folder: Path) -> tuple[tuple[Mistake, ...], tuple[InputCheck, ...], float, tuple]:
    path = folder / MISTAKES
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise MistakesError(f"{path}: missing (every assignment lists its mistakes)") from None
    except tomllib.TOMLDecodeError as error:
        raise MistakesError(f"{path}: {error}") from None
    unknown = sorted(set(data) - {"mistake", "input", "total", "required"})
    if unknown:
        raise MistakesError(f"{path}: unknown keys {unknown}")
    if not isinstance(data.get("total"), int | float) or isinstance(data.get("total"), bool):
        raise MistakesError(f"{path}: total (the assignment's points) must be a number")
    needed = tuple(_strings(data.get("required", []), str(path), "required"))
    grade_ids = {t.grade_id for t in _assignment(folder).tests}
    cells = set(_solution_answers(folder))
    found: list[Mistake] = []
    for i, entry in enumerate(data.get("mistake", [])):
        where = f"{path}: mistake {entry.get('name', i + 1)!r}"
        if sorted(set(entry) - _MISTAKE_KEYS):
            raise MistakesError(f"{where}: unknown keys {sorted(set(entry) - _MISTAKE_KEYS)}")
        missing = [k for k in ("name", "why", "loses", "answers") if k not in entry]
        if missing:
            raise MistakesError(f"{where}: missing {missing}")
        if any(m.name == entry["name"] for m in found):
            raise MistakesError(f"{where}: the name appears twice")
        loses = _strings(entry["loses"], where, "loses")
        strange = sorted(set(loses) - grade_ids)
        if strange:
            raise MistakesError(f"{where}: loses unknown grade ids {strange}")
        answers = _table(entry["answers"], where, "answers")
        strange = sorted(set(answers) - cells)
        if strange:
            raise MistakesError(f"{where}: unknown answer cells {strange} (known: {sorted(cells)})")
        if not answers:
            raise MistakesError(f"{where}: replaces no answer cell")
        messages = _table(entry.get("messages", {}), where, "messages")
        strange = sorted(set(messages) - set(loses))
        if strange:
            raise MistakesError(f"{where}: messages for cells it does not lose: {strange}")
        if not isinstance(entry.get("batch", False), bool):
            raise MistakesError(f"{where}: batch must be true or false")
        found.append(
            Mistake(
                name=entry["name"],
                why=" ".join(str(entry["why"]).split()),
                loses=frozenset(loses),
                answers=answers,
                batch=entry.get("batch", False),
                messages=messages,
            )
        )
    checks: list[InputCheck] = []
    for i, entry in enumerate(data.get("input", [])):
        where = f"{path}: input check {i + 1}"
        if set(entry) != _INPUT_KEYS:
            raise MistakesError(f"{where}: needs exactly the keys {sorted(_INPUT_KEYS)}")
        if entry["grade_id"] not in grade_ids:
            raise MistakesError(f"{where}: unknown grade id {entry['grade_id']!r}")
        checks.append(InputCheck(entry["grade_id"], " ".join(entry["why"].split()), entry["holds"]))
    return tuple(found), tuple(checks), float(data["total"]), needed
