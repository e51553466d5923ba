"""Assignments as data: the catalogue of graded tests of ``notebooks/<assignment>/``.

A folder under ``notebooks/`` with a ``catalogue.toml`` is an assignment. Its catalogue names
the notebook, the module of reference functions (``solutions``), the module of input
generators (a file of the folder) and, per graded cell, the function, the regime, the points,
how the inputs are made (generator, seed, parameters), the tolerances, the hint and the book
chapter; see ``notebooks/<assignment>/catalogue.toml`` and ``grader/README.md``. Nothing here
knows an assignment: the judging is ``compare`` / ``compare_verdicts`` of the kernel module
``grader/kernel/grading.py``, with the expected values computed here, outside the kernel.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
import re
import textwrap
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import ModuleType

import numpy as np
from nbformat import NotebookNode

from grader.kernel import grading
from grader.verdicts import Status, Verdict

CATALOGUE = "catalogue.toml"
VALUES, VERDICTS = "values", "verdicts"
RESULTS_REJECTED = "results rejected"  # the failure of a rejected verdict
REQUIRED = ("grade_id", "function", "regime", "points", "hint")
KNOWN = {
    *REQUIRED,
    *("kind", "generator", "seed", "params", "atol", "rtol", "either_sign", "book", "cases"),
    *("part", "alternative", "arguments"),
}
WRONG_REQUIRED = ("function", "value", "name", "message")
WRONG_KNOWN = {*WRONG_REQUIRED, "tests", "atol", "rtol"}
# The course setting of the term: every generator's seed is mixed with it, so that a new term
# gets new hidden inputs (0, the default, leaves the catalogue's seeds as they are).
TERM_SEED_SETTING = "SO3_TERM_SEED"
Part = tuple[int | slice, ...]
Shapes = tuple[tuple[int, ...], ...]


class CatalogueError(ValueError):
    """A catalogue that cannot be used as it is; the message says where and why."""


class RejectedResultsError(ValueError):
    """What a graded cell sent is not what its own report call sends."""


@dataclass(frozen=True)
class GradedTest:
    """One graded cell of an assignment, as its catalogue declares it."""

    grade_id: str
    function: str
    regime: str
    points: float
    hint: str
    kind: str = VALUES
    generator: str | None = None
    seed: int = 0
    params: dict = field(default_factory=dict)
    atol: float = 0.0
    rtol: float = 0.0
    either_sign: bool | tuple[int, ...] = False
    cases: tuple[tuple[str, bool], ...] = ()
    part: Part = ()
    alternative: str | None = None
    arguments: Shapes | None = None  # the shapes of several arguments (None: one, the input)
    book: str | None = None  # the chapter the hint points to, as [books] names it
    book_page: str | None = None  # its page in the repository, e.g. book/so3.md

    def either_sign_mask(self, count: int) -> np.ndarray | None:
        """Per input, whether -expected is accepted too (None: for none)."""
        if self.either_sign is True:
            return np.ones(count, dtype=bool)
        if not self.either_sign:
            return None
        mask = np.zeros(count, dtype=bool)
        mask[list(self.either_sign)] = True
        return mask


def _part(entry: dict, where: str) -> Part:
    """``part``: per leading axis of a value, an index or a ``[start, stop]`` pair."""
    found: list[int | slice] = []
    for axis in entry.get("part", []):
        if isinstance(axis, int) and not isinstance(axis, bool):
            found.append(axis)
        elif isinstance(axis, list) and len(axis) == 2 and all(type(a) is int for a in axis):
            found.append(slice(*axis))
        else:
            raise CatalogueError(f"{where}: part must list indices or [start, stop] pairs")
    return tuple(found)


def _shapes(entry: dict, where: str) -> Shapes | None:
    """``arguments``: the shape of each argument, a list of sizes ([] for a scalar)."""
    if "arguments" not in entry:
        return None
    found = entry["arguments"]
    if not isinstance(found, list) or not found:
        raise CatalogueError(f"{where}: arguments must list the shape of each argument")
    for shape in found:
        if not isinstance(shape, list) or not all(type(n) is int and n > 0 for n in shape):
            raise CatalogueError(f"{where}: an argument's shape is a list of positive sizes")
    return tuple(tuple(shape) for shape in found)


@dataclass(frozen=True)
class WrongAnswer:
    """A known wrong answer of a graded function (``[[wrong_answer]]``): a function of the
    generators that computes it, what it is (a short name) and what the student reads."""

    function: str
    value: str
    name: str
    message: str
    tests: tuple[str, ...] = ()  # the grade ids it is looked for in (empty: the function's all)
    atol: float | None = None  # None: the test's own tolerance
    rtol: float | None = None

    def applies_to(self, test: GradedTest) -> bool:
        return test.function == self.function and (not self.tests or test.grade_id in self.tests)


def _wrong_answer(entry: dict, tests: list[GradedTest], where: str) -> WrongAnswer:
    _check_keys(entry, WRONG_REQUIRED, WRONG_KNOWN, where)
    if not all(isinstance(entry[key], str) and entry[key] for key in WRONG_REQUIRED):
        raise CatalogueError(f"{where}: function, value, name and message are texts")
    ids = {t.grade_id for t in tests if t.function == entry["function"] and t.kind == VALUES}
    if not ids:
        raise CatalogueError(f"{where}: no test of values of {entry['function']!r}")
    named = tuple(entry.get("tests", ()))
    if set(named) - ids:
        raise CatalogueError(f"{where}: tests {sorted(set(named) - ids)} are not its function's")
    return WrongAnswer(
        function=entry["function"],
        value=entry["value"],
        name=entry["name"],
        message=entry["message"],
        tests=named,
        atol=None if "atol" not in entry else float(entry["atol"]),
        rtol=None if "rtol" not in entry else float(entry["rtol"]),
    )


def term_seed() -> int:
    """The term's seed (``SO3_TERM_SEED``: a whole number >= 0; unset or empty: 0)."""
    raw = os.environ.get(TERM_SEED_SETTING, "").strip()
    if not raw:
        return 0
    if not raw.isdigit():
        raise CatalogueError(f"{TERM_SEED_SETTING} must be a whole number >= 0, got {raw!r}")
    return int(raw)


def _check_keys(entry: dict, required: Sequence[str], known: set[str], where: str) -> None:
    """CatalogueError naming the required keys an entry lacks and the keys it has unknown."""
    missing = [key for key in required if key not in entry]
    unknown = sorted(set(entry) - known)
    if missing or unknown:
        raise CatalogueError(f"{where}: missing {missing or 'nothing'}, unknown keys {unknown}")


def _test(entry: dict, books: dict, where: str) -> GradedTest:
    _check_keys(entry, REQUIRED, KNOWN, where)
    kind = entry.get("kind", VALUES)
    if kind not in (VALUES, VERDICTS):
        raise CatalogueError(f"{where}: kind must be {VALUES!r} or {VERDICTS!r}, not {kind!r}")
    if kind == VALUES and "generator" not in entry:
        raise CatalogueError(f"{where}: a test of values needs a generator")
    if kind == VERDICTS and not entry.get("cases"):
        raise CatalogueError(f"{where}: a test of verdicts needs its cases")
    book = entry.get("book")
    if book is not None and book not in books:
        raise CatalogueError(f"{where}: book {book!r} is not in [books]")
    chapter = books[book] if book else None
    hint = entry["hint"].replace("{book}", chapter.text) if chapter else entry["hint"]
    either = entry.get("either_sign", False)
    return GradedTest(
        grade_id=entry["grade_id"],
        function=entry["function"],
        regime=entry["regime"],
        points=entry["points"],
        hint=hint,
        kind=kind,
        generator=entry.get("generator"),
        seed=int(entry.get("seed", 0)),
        params=dict(entry.get("params", {})),
        atol=float(entry.get("atol", 0.0)),
        rtol=float(entry.get("rtol", 0.0)),
        either_sign=tuple(either) if isinstance(either, list) else bool(either),
        cases=tuple((str(label), bool(want)) for label, want in entry.get("cases", ())),
        part=_part(entry, where),
        alternative=entry.get("alternative"),
        arguments=_shapes(entry, where),
        book=chapter.text if chapter else None,
        book_page=chapter.page if chapter else None,
    )


@dataclass(frozen=True)
class Chapter:
    """A chapter that hints point to (``[books]``): its title and its page in the repository."""

    title: str
    page: str | None = None

    @property
    def text(self) -> str:
        """How a hint names it, e.g. '"The logarithm" (`book/logarithm.md`)'."""
        return f"{self.title} (`{self.page}`)" if self.page else self.title


def _chapters(books: dict, where: Path) -> dict[str, Chapter]:
    """``[books]``: per key, ``{ title = "...", page = "book/x.md" }`` (or a title alone)."""
    found = {}
    for key, entry in books.items():
        if isinstance(entry, str):
            found[key] = Chapter(entry)
        elif isinstance(entry, dict) and isinstance(entry.get("title"), str):
            unknown = sorted(set(entry) - {"title", "page"})
            page = entry.get("page")
            if unknown or not isinstance(page, str | None):
                raise CatalogueError(f"{where}: [books] {key}: a title and a page (text)")
            found[key] = Chapter(entry["title"], page)
        else:
            raise CatalogueError(f"{where}: [books] {key}: a title and a page (text)")
    return found


@dataclass
class Assignment:
    """An assignment folder and its catalogue."""

    name: str
    folder: Path
    notebook: str
    reference_module: str
    generators_file: str
    advice: dict[str, str]
    tests: list[GradedTest]
    wrong_answers: list[WrongAnswer] = field(default_factory=list)

    @classmethod
    def load(cls, folder: Path) -> Assignment:
        """Read ``folder/catalogue.toml``; CatalogueError if it is not a usable catalogue."""
        path = Path(folder) / CATALOGUE
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as error:
            raise CatalogueError(f"{path}: {error}") from error
        for key in ("notebook", "reference", "test"):
            if key not in data:
                raise CatalogueError(f"{path}: no {key!r}")
        books = _chapters(data.get("books", {}), path)
        tests = [_test(e, books, f"{path}, test {i + 1}") for i, e in enumerate(data["test"])]
        ids = [test.grade_id for test in tests]
        if len(set(ids)) != len(ids):
            raise CatalogueError(f"{path}: a grade id appears twice")
        wrong = [
            _wrong_answer(entry, tests, f"{path}, wrong_answer {i + 1}")
            for i, entry in enumerate(data.get("wrong_answer", []))
        ]
        return cls(
            name=Path(folder).name,
            folder=Path(folder),
            notebook=data["notebook"],
            reference_module=data["reference"],
            generators_file=data.get("generators", "generators.py"),
            advice=dict(data.get("advice", {})),
            tests=tests,
            wrong_answers=wrong,
        )

    def test(self, grade_id: str) -> GradedTest | None:
        return next((t for t in self.tests if t.grade_id == grade_id), None)

    @property
    def points(self) -> float:
        return sum(test.points for test in self.tests)

    # -- inputs and reference ------------------------------------------------------------------

    @cached_property
    def generators(self) -> ModuleType:
        """The folder's module of input generators (loaded from its file)."""
        path = self.folder / self.generators_file
        spec = importlib.util.spec_from_file_location(f"_generators_{self.name}", path)
        if spec is None or not path.is_file():
            raise CatalogueError(f"{self.folder / CATALOGUE}: no generators file {path.name}")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    def make_inputs(self, test: GradedTest) -> np.ndarray:
        """The inputs of a test of values, from its generator, seed and parameters."""
        generator = getattr(self.generators, test.generator or "", None)
        if not callable(generator):
            raise CatalogueError(f"{test.grade_id}: no generator {test.generator!r}")
        term = term_seed()
        rng = np.random.default_rng([test.seed, term] if term else test.seed)
        inputs = np.asarray(generator(rng, **test.params), float)
        if inputs.ndim < 2 or len(inputs) == 0:
            raise CatalogueError(f"{test.grade_id}: the generator made no list of inputs")
        if test.arguments is not None:
            size = sum(math.prod(shape) for shape in test.arguments)
            if inputs.ndim != 2 or inputs.shape[1] != size:
                raise CatalogueError(
                    f"{test.grade_id}: each input must pack {size} numbers for arguments of "
                    f"shapes {list(test.arguments)}, the generator made {inputs.shape[1:]}"
                )
        return inputs

    @cached_property
    def inputs(self) -> dict[str, np.ndarray]:
        """The inputs of every test of values, by grade id (made once)."""
        return {t.grade_id: self.make_inputs(t) for t in self.tests if t.kind == VALUES}

    def check_inputs(self) -> None:
        """Make every test's inputs and check them (finite numbers, one input per row): a
        broken generator is a CatalogueError that names the test, before anything is graded."""
        for test in self.tests:
            if test.kind != VALUES:
                continue
            try:
                inputs = self.make_inputs(test)
            except CatalogueError:
                raise
            except Exception as error:  # the generator's own bug, named
                raise CatalogueError(
                    f"{test.grade_id}: generator {test.generator!r} failed: "
                    f"{type(error).__name__}: {error}"
                ) from error
            if not np.all(np.isfinite(inputs)):
                raise CatalogueError(f"{test.grade_id}: the generator made NaN or infinity")
        for wrong in self.wrong_answers:
            if not callable(getattr(self.generators, wrong.value, None)):
                raise CatalogueError(
                    f"wrong answer {wrong.name!r}: no function {wrong.value!r} in the generators"
                )

    def write_inputs(self, path: Path) -> None:
        """The inputs file the kernel's graded tests read (grading.INPUTS_FILE)."""
        arrays = dict(self.inputs)
        for test in self.tests:
            if test.arguments is not None and test.grade_id in arrays:
                shapes = json.dumps([list(shape) for shape in test.arguments])
                arrays[test.grade_id + grading.ARGUMENTS_SUFFIX] = np.array(shapes)
        with open(path, "wb") as handle:
            np.savez(handle, **arrays)

    def reference(self, function: str) -> Callable:
        """The reference implementation of a graded function."""
        module = importlib.import_module(self.reference_module)
        if not callable(getattr(module, function, None)):
            raise CatalogueError(f"{self.reference_module} has no function {function}")
        return getattr(module, function)

    # -- the notebook --------------------------------------------------------------------------

    def mismatches(self, nb: NotebookNode, calls: bool = True) -> list[str]:
        """How a notebook's graded cells disagree with the catalogue (empty when they agree):
        each test needs a graded cell with its grade id and points that (with ``calls``; the
        student version has no hidden tests) reports it."""
        found = []
        cells = {}
        for cell in nb.cells:
            meta = cell.get("metadata", {}).get("nbgrader", {})
            if meta.get("grade") and meta.get("grade_id"):
                cells[meta["grade_id"]] = cell
        for test in self.tests:
            cell = cells.get(test.grade_id)
            if cell is None:
                found.append(f"{test.grade_id}: no graded cell with this grade id")
                continue
            points = cell.metadata.nbgrader.get("points")
            if points != test.points:
                found.append(
                    f"{test.grade_id}: {points} points in the notebook, {test.points} here"
                )
            helper = "report_verdicts" if test.kind == VERDICTS else "report"
            call = re.compile(rf"grading\.{helper}\(\s*[\"']{re.escape(test.grade_id)}[\"']")
            if calls and not call.search(cell.source):
                found.append(f"{test.grade_id}: the cell does not call grading.{helper}")
        for grade_id, cell in cells.items():
            if cell.metadata.nbgrader.get("points", 0) and self.test(grade_id) is None:
                found.append(f"{grade_id}: a graded cell with points that is not in the catalogue")
        return found

    # -- judging ---------------------------------------------------------------------------------

    def judge(self, test: GradedTest, payloads: Sequence[object]) -> Verdict:
        """The verdict of a graded cell from what it sent: its status (passed, failed or
        rejected), the outcome of the comparison and the test's identity."""
        try:
            if test.kind == VERDICTS:
                results = results_of(payloads, test.grade_id, len(test.cases), verdicts=True)
                found = grading.compare_verdicts(
                    test.function,
                    test.regime,
                    [label for label, _want in test.cases],
                    results,
                    [want for _label, want in test.cases],
                    hint=test.hint,
                )
            else:
                inputs = self.inputs[test.grade_id]
                results = results_of(payloads, test.grade_id, len(inputs), verdicts=False)
                expected = self.values_of(self.reference(test.function), test, inputs)
                alternatives = self.alternatives(test, inputs, expected)
                if test.part:
                    results, expected, alternatives = _parts(
                        test.part, results, expected, alternatives
                    )
                found = grading.compare(
                    test.function,
                    test.regime,
                    inputs,
                    results,
                    expected,
                    alternatives=alternatives,
                    atol=test.atol,
                    rtol=test.rtol,
                    either_sign=test.either_sign_mask(len(inputs)),
                    hint=test.hint,
                    advice=self.advice.get(test.function, "write it yourself with NumPy"),
                    arguments=test.arguments,
                )
                if not found["passed"]:
                    found = self.diagnosed(test, inputs, results, expected, alternatives, found)
        except RejectedResultsError as problem:
            message = rejection(test, problem)
            return verdict(
                test,
                Status.REJECTED,
                message=message,
                public_message=message,
                failure=RESULTS_REJECTED,
            )
        status = Status.PASSED if found["passed"] else Status.FAILED
        return verdict(test, status, **found)

    def values_of(self, function: Callable, test: GradedTest, inputs: np.ndarray) -> np.ndarray:
        """function on every input of a test (its arguments unpacked from each row, when it
        takes several), as one float array (``grading.value_array`` of each value)."""
        if test.arguments is None:
            return np.array([grading.value_array(function(x)) for x in inputs])
        return np.array(
            [grading.value_array(function(*grading.split_arguments(x, test.arguments)))
             for x in inputs]
        )  # fmt: skip

    def diagnosed(
        self, test: GradedTest, inputs: np.ndarray, results: list, expected: np.ndarray,
        alternatives: list | None, found: dict,
    ) -> dict:  # fmt: skip
        """A failed outcome with the known wrong answer it is, if one is (``[[wrong_answer]]``):
        every input whose value fails matches the wrong answer, within the test's tolerance
        (or the wrong answer's own) on the test's part; its name becomes the diagnosis and its
        message ends the messages."""
        if found.get("failure") != grading.ABOVE_TOLERANCE:
            return found
        either = test.either_sign_mask(len(inputs))
        for wrong in self.wrong_answers:
            if not wrong.applies_to(test):
                continue
            values = self.values_of(getattr(self.generators, wrong.value), test, inputs)
            if test.part:
                values = values[(slice(None), *test.part)]
            atol = test.atol if wrong.atol is None else wrong.atol
            rtol = test.rtol if wrong.rtol is None else wrong.rtol
            if _is_wrong_answer(results, expected, alternatives, either, test, values, atol, rtol):
                said = textwrap.fill(wrong.message, grading.LINE_WIDTH)
                return {
                    **found,
                    "message": f"{found['message']}\n{said}",
                    "public_message": f"{found['public_message']}\n{said}",
                    "diagnosis": wrong.name,
                    "diagnosis_message": wrong.message,
                }
        return found

    def alternatives(
        self, test: GradedTest, inputs: np.ndarray, expected: np.ndarray
    ) -> list[np.ndarray | None] | None:
        """Per input, the other value accepted besides the reference's (None: none), from the
        generators' function ``test.alternative(input, expected)``; None without one."""
        if test.alternative is None:
            return None
        other = getattr(self.generators, test.alternative, None)
        if not callable(other):
            raise CatalogueError(f"{test.grade_id}: no alternative {test.alternative!r}")
        found = [other(x, e) for x, e in zip(inputs, expected, strict=True)]
        return [None if a is None else np.asarray(a, dtype=float) for a in found]

    def pass_line(self, test: GradedTest) -> str:
        count = len(test.cases) if test.kind == VERDICTS else len(self.inputs[test.grade_id])
        return grading.pass_line(test.function, test.regime, count, test.kind == VERDICTS)


def _parts(part: Part, results: list, expected: np.ndarray, alternatives) -> tuple:
    """The declared part of every value, expected value and alternative; a value of the wrong
    shape becomes a shape problem (against the whole expected shape)."""
    index = tuple(part)
    shape = expected.shape[1:]
    parted = []
    for value, found in results:
        if found is None and np.shape(value) != shape:
            text = f"returned an array of shape {np.shape(value)} (expected {shape})"
            value, found = None, grading.problem("shape", text)
        parted.append((value, found) if found is not None else (value[index], None))
    if alternatives is not None:
        alternatives = [None if a is None else a[index] for a in alternatives]
    return parted, expected[(slice(None), *index)], alternatives


def _is_wrong_answer(
    results: list, expected: np.ndarray, alternatives: list | None, either: np.ndarray | None,
    test: GradedTest, wrong: np.ndarray, atol: float, rtol: float,
) -> bool:  # fmt: skip
    """Whether every value that fails the test (as ``grading.compare`` judges it) is, within
    atol + rtol * max |wrong_i|, the wrong answer, and at least one fails; a missing value or
    one of another shape is no known wrong answer."""
    if len(results) != len(expected):
        return False
    failing = 0
    for i, (value, problem) in enumerate(results):
        if problem is not None or np.shape(value) != expected[i].shape:
            return False
        error, allowed = grading.error_and_allowed(
            value, expected[i], test.atol, test.rtol,
            either_sign=either is not None and bool(either[i]),
            alternative=None if alternatives is None else alternatives[i],
        )  # fmt: skip
        if error <= allowed:
            continue
        failing += 1
        off, allowed = grading.error_and_allowed(value, wrong[i], atol, rtol)
        if not np.all(np.isfinite(wrong[i])) or off > allowed:
            return False
    return failing > 0


def verdict(test: GradedTest, status: Status, **found) -> Verdict:
    """The verdict of a test: its grade id, function, regime and points, the status and what
    the comparison found (see grading.outcome)."""
    record = grading.outcome(test.function, test.regime, 0, passed=status == Status.PASSED)
    record.update(found)
    record.pop("passed", None)
    record.update(
        grade_id=test.grade_id,
        function=test.function,
        regime=test.regime,
        kind=test.kind,
        max_points=test.points,
        status=status,
        hint=test.hint,
        book=test.book,
        book_page=test.book_page,
    )
    return Verdict.from_dict(record)


def rejection(test: GradedTest, problem: RejectedResultsError) -> str:
    """The message for results the grader refuses to judge, e.g. sent twice."""
    return f"{test.function}: {test.regime}: results rejected: {problem}; 0 points."


def _problem(found: object) -> dict:
    if (
        not isinstance(found, dict)
        or found.get("kind") not in grading.PROBLEM_KINDS
        or not isinstance(found.get("text"), str)
        or not all(isinstance(v, str) for v in found.values())
    ):
        raise RejectedResultsError("the test cell sent results in an unknown form")
    return {k: v[: grading.MAX_PROBLEM_CHARS] for k, v in found.items()}


def results_of(payloads: Sequence[object], grade_id: str, count: int, verdicts: bool) -> list:
    """The (value, problem) pairs a graded cell sent, checked; RejectedResultsError if malformed.

    payloads are the data of every results output of the cell: there must be exactly one, for
    this grade id, with at most ``count`` rows of ``[value, problem]``; a value is a nested
    list of numbers (or a bool or a text for verdicts), a problem a dict (grading.problem).
    """
    if len(payloads) != 1:
        what = "no results" if not payloads else f"{len(payloads)} sets of results"
        raise RejectedResultsError(f"the test cell sent {what} (expected one set)")
    payload = payloads[0]
    if not isinstance(payload, dict) or payload.get("grade_id") != grade_id:
        raise RejectedResultsError("the test cell sent results for another test")
    rows = payload.get("results")
    if not isinstance(rows, list) or len(rows) > count:
        raise RejectedResultsError("the test cell sent more results than it has inputs")
    results: list = []
    for row in rows:
        if not isinstance(row, list) or len(row) != 2:
            raise RejectedResultsError("the test cell sent results in an unknown form")
        value, found = row
        if found is not None:
            if value is not None:
                raise RejectedResultsError("the test cell sent results in an unknown form")
            results.append((None, _problem(found)))
        elif verdicts:
            if not isinstance(value, bool | str):
                raise RejectedResultsError("the test cell sent verdicts in an unknown form")
            results.append((value, None))
        else:
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                text = "returned something that is not an array of numbers"
                results.append((None, grading.problem("not_array", text)))
                continue
            results.append((array, None))
    return results


def assignment_folders(source: Path) -> list[Path]:
    """The assignments under a source folder (``notebooks/``): folders with a catalogue."""
    if not source.is_dir():
        return []
    return sorted(p for p in source.iterdir() if (p / CATALOGUE).is_file())
