"""Every assignment of the course (each folder under notebooks/ with a catalogue.toml), in this
process: its source notebook and its catalogue agree, graded per function and regime with the
points and the total stated; hidden cells that only report (no inputs, no expected value, no
verdict in the notebook); inputs made from the seeds, visiting the regimes the assignment names
(mistakes.toml); the self-check passes; every known mistake (mistakes.toml) loses exactly its
cells, judged by the grader's own code (``grader.selfcheck.grade``); malformed results are
rejected; a broken catalogue or generator, or a stale student version, is named; a new term's
seed changes the hidden inputs and no grade. No assignment
is named here: a new assignment folder is tested by adding its mistakes.toml."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import re
import shutil
import warnings
from pathlib import Path

import nbformat
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from grader import selfcheck
from grader.catalogue import VERDICTS, Assignment, CatalogueError, assignment_folders
from grader.kernel import grading
from grader.verdicts import Status
from tests.assignments import (
    ASSIGNMENTS,
    NOTEBOOKS,
    Mistake,
    MistakesError,
    batch_mistake,
    input_checks,
    mistakes,
    notebook_name,
    required,
    solution_answers,
    stated_total,
)
from tests.assignments import MISTAKES as MISTAKES_FILE

HIDDEN = "### BEGIN HIDDEN TESTS"


def _ids(folders: list[Path]) -> list[str]:
    return [folder.name for folder in folders]


@pytest.fixture(scope="module", params=ASSIGNMENTS, ids=_ids(ASSIGNMENTS))
def folder(request) -> Path:
    return request.param


_LOADED: dict[Path, tuple[Assignment, nbformat.NotebookNode]] = {}


def loaded(folder: Path) -> tuple[Assignment, nbformat.NotebookNode]:
    """The assignment of ``folder`` and its source notebook (read once per test run)."""
    if folder not in _LOADED:
        assignment = Assignment.load(folder)
        _LOADED[folder] = (assignment, nbformat.read(folder / notebook_name(folder), as_version=4))
    return _LOADED[folder]


@pytest.fixture(scope="module")
def assignment(folder) -> Assignment:
    return loaded(folder)[0]


@pytest.fixture(scope="module")
def source(folder) -> nbformat.NotebookNode:
    return loaded(folder)[1]


def grade_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade")]


def hidden_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in grade_cells(nb) if HIDDEN in c.source]


def functions(assignment: Assignment) -> list[str]:
    """The graded functions, in the catalogue's order."""
    return list(dict.fromkeys(t.function for t in assignment.tests))


def values_test(assignment: Assignment):
    """A test of values judged on the whole value, one sign, no alternative, several inputs:
    the simplest to make right and wrong results for."""
    return next(
        t
        for t in assignment.tests
        if t.kind != VERDICTS
        and not t.part
        and not t.either_sign
        and t.alternative is None
        and len(assignment.inputs[t.grade_id]) >= 4
    )


def right_rows(assignment: Assignment, grade_id: str) -> list:
    test = assignment.test(grade_id)
    reference = assignment.reference(test.function)
    values = assignment.values_of(reference, test, assignment.inputs[grade_id])
    return [[value.tolist(), None] for value in values]


def quiet_grade(assignment: Assignment, answers: dict[str, str] | None = None) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NaN and overflow warnings of wrong answers
        return selfcheck.grade(assignment, answers)


def lost(verdicts: dict) -> set[str]:
    return {g for g, v in verdicts.items() if v.status != Status.PASSED}


# -- the course's assignments -------------------------------------------------------------------


def test_every_folder_with_a_catalogue_is_an_assignment_with_its_mistakes() -> None:
    assert ASSIGNMENTS == assignment_folders(NOTEBOOKS) and len(ASSIGNMENTS) >= 2
    for folder in NOTEBOOKS.iterdir():
        if folder in ASSIGNMENTS:
            for name in ("catalogue.toml", "generators.py", MISTAKES_FILE, notebook_name(folder)):
                assert (folder / name).is_file(), f"{folder.name} has no {name}"
            assert (
                folder / "grading.py"
            ).resolve() == NOTEBOOKS.parent / "grader/kernel/grading.py"
        elif folder.is_dir():
            assert not (folder / MISTAKES_FILE).exists(), (
                f"{folder.name}: mistakes without catalogue"
            )
    assert NOTEBOOKS / "derivations" not in ASSIGNMENTS


def test_the_self_check_passes(folder) -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        status = selfcheck.main([str(folder)])
    assert (status, out.getvalue()) == (0, f"{folder.name}: OK\n")


def test_the_source_solution_passes_every_graded_cell(assignment) -> None:
    verdicts = quiet_grade(assignment)
    assert {g: v.status for g, v in verdicts.items()} == {
        t.grade_id: Status.PASSED for t in assignment.tests
    }
    assert all(v.diagnosis is None for v in verdicts.values())  # no known wrong answer named


# -- the notebook and its catalogue --------------------------------------------------------------


def test_the_notebook_and_its_catalogue_agree(assignment, source) -> None:
    assert assignment.mismatches(source) == []
    hidden = {c.metadata.nbgrader.grade_id for c in hidden_cells(source)}
    assert hidden == {t.grade_id for t in assignment.tests}
    # a changed point count, or a cell that reports another test, is found
    changed = nbformat.from_dict(source)
    first, second = [c for c in hidden_cells(changed) if "grading.report(" in c.source][:2]
    points = first.metadata.nbgrader.points
    first.metadata.nbgrader.points = points + 1
    own, other = second.metadata.nbgrader.grade_id, first.metadata.nbgrader.grade_id
    second.source = second.source.replace(f'"{own}"', f'"{other}"')
    found = assignment.mismatches(changed)
    message = f"{points + 1:g} points in the notebook, {points:g} here"
    assert len(found) == 2 and message in " ".join(found), found


def test_grade_cells_are_per_function_with_points_and_total_stated(assignment, source) -> None:
    cells = grade_cells(source)
    ids = [c.metadata.nbgrader.grade_id for c in cells]
    assert len(ids) == len(set(ids))
    total = 0
    for cell in hidden_cells(source):
        meta = cell.metadata.nbgrader
        test = assignment.test(meta["grade_id"])
        assert meta["locked"] and meta["points"] > 0, meta["grade_id"]
        assert re.fullmatch(rf"{test.function}_[a-z0-9_]+", test.grade_id), test.grade_id
        total += meta["points"]
    graded = functions(assignment)
    visible = [c for c in cells if HIDDEN not in c.source]
    assert {c.metadata.nbgrader.grade_id for c in visible} == {f"{f}_visible" for f in graded}
    assert all(c.metadata.nbgrader.points == 0 for c in visible)
    assert total == assignment.points == stated_total(assignment.folder)
    intro = source.cells[0].source
    per_function = ", ".join(
        f"`{f}` {sum(t.points for t in assignment.tests if t.function == f):g}" for f in graded
    )
    assert f"Points: {total:g} in total** ({per_function})" in intro
    answers = [c for c in source.cells if c.metadata.get("nbgrader", {}).get("solution")]
    answer_ids = [c.metadata.nbgrader.grade_id for c in answers]
    assert [i for i in answer_ids if i in {f"{f}_answer" for f in graded}] == [
        f"{f}_answer" for f in graded
    ]
    for cell in answers:
        assert "### BEGIN SOLUTION" in cell.source and "### END SOLUTION" in cell.source
        assert "solutions" not in cell.source  # the answer is written out, not imported
    assert all(not c.get("outputs") for c in source.cells if c.cell_type == "code")


def test_the_book_chapters_of_the_hints_exist_and_the_notebook_names_them(assignment, source):
    text = "".join(c.source for c in source.cells)
    chapters = [t for t in assignment.tests if t.book is not None]
    assert chapters, "no hint points to a chapter of the book"
    # each chapter a hint names has its page as data: the feedback links to it
    assert [t.grade_id for t in chapters if t.book_page is None] == []
    pages = {t.book_page for t in chapters}
    for page in pages:
        assert (NOTEBOOKS.parent / page).is_file(), page
        assert f"`{page}`" in text, page


def test_the_regimes_named_in_the_brief_are_graded(assignment) -> None:
    needed = required(assignment.folder)
    assert needed, "mistakes.toml names no required regime"
    assert sorted(set(needed) - {t.grade_id for t in assignment.tests}) == []


def test_hidden_cells_report_only_no_inputs_expected_value_or_verdict(assignment, source) -> None:
    for cell in hidden_cells(source):
        test = assignment.test(cell.metadata.nbgrader.grade_id)
        hidden = cell.source.split(HIDDEN, 1)[1]
        if test.kind == VERDICTS:
            assert "True" not in hidden and "False" not in hidden
            labels = re.findall(r"\(\s*'([^']+)',\s*_\w+\)", hidden)
            assert labels == [label for label, _want in test.cases]
            assert re.search(rf'grading\.report_verdicts\(\s*"{test.grade_id}"', hidden)
            continue
        assert hidden.strip() == (
            f'import grading\n\ngrading.report("{test.grade_id}", {test.function})\n'
            "### END HIDDEN TESTS"
        )


# -- the inputs ---------------------------------------------------------------------------------


def test_inputs_come_from_the_seeds_and_a_new_seed_changes_them(assignment) -> None:
    again = Assignment.load(assignment.folder)
    changed = []
    for test in assignment.tests:
        if test.kind == VERDICTS:
            continue
        np.testing.assert_array_equal(again.inputs[test.grade_id], assignment.inputs[test.grade_id])
        moved = dataclasses.replace(test, seed=test.seed + 1)
        new = assignment.make_inputs(moved)
        if new.shape != assignment.inputs[test.grade_id].shape or not np.allclose(
            new, assignment.inputs[test.grade_id]
        ):
            changed.append(test.grade_id)
    random = [t.grade_id for t in assignment.tests if t.kind != VERDICTS and t.generator != "given"]
    assert random and set(random) <= set(changed)


INPUT_CHECKS = [(folder, check) for folder in ASSIGNMENTS for check in input_checks(folder)]


@pytest.mark.parametrize(
    ("folder_", "check"), INPUT_CHECKS, ids=[f"{f.name}/{c.grade_id}" for f, c in INPUT_CHECKS]
)
def test_the_inputs_visit_the_regimes_of_the_assignment(folder_, check) -> None:
    x = loaded(folder_)[0].inputs[check.grade_id]
    namespace = {"np": np, "expm": expm, "Rotation": Rotation, "x": x}
    assert eval(f"({check.holds})", namespace), f"{check.grade_id}: not {check.why}"  # noqa: S307


def test_the_kernel_gets_exactly_the_catalogues_inputs(assignment, source, tmp_path) -> None:
    """The inputs are not in any cell: the grader (``ProvideInputs``, before the notebook runs)
    writes the catalogue's own arrays, bit for bit, into the folder the notebook runs in, and
    judges against the same arrays."""
    from grader.preprocessors import ProvideInputs

    resources = {"nbgrader": {"assignment": assignment.name}, "metadata": {"path": str(tmp_path)}}
    ProvideInputs(source_directory=str(assignment.folder.parent)).preprocess(source, resources)
    path = tmp_path / grading.INPUTS_FILE
    for test in assignment.tests:
        if test.kind != VERDICTS:
            sent = grading.inputs_of(test.grade_id, str(path))
            np.testing.assert_array_equal(sent, assignment.inputs[test.grade_id])
            assert sent.dtype == np.float64


def test_a_stale_student_version_is_named(assignment, source) -> None:
    """What nbgrader's release leaves of a graded cell agrees with the catalogue; once the
    catalogue changes a cell's points, that student version no longer does (autograde refuses
    it: release again)."""
    released = nbformat.from_dict(source)
    for cell in hidden_cells(released):  # what nbgrader's release leaves of a graded cell
        cell.source = cell.source.split(HIDDEN)[0]
    assert assignment.mismatches(released, calls=False) == []
    assert assignment.mismatches(released) != []  # the report calls are gone
    cell = next(c for c in hidden_cells(source) if "grading.report(" in c.source)
    grade_id, points = cell.metadata.nbgrader.grade_id, cell.metadata.nbgrader.points
    target = next(c for c in released.cells if c.get("id") == cell.id)
    target.metadata.nbgrader.points = points + 1
    assert assignment.mismatches(released, calls=False) == [
        f"{grade_id}: {points + 1:g} points in the notebook, {points:g} here"
    ]


# -- a broken catalogue or generator ------------------------------------------------------------


def copy_catalogue(folder: Path, dest: Path) -> str:
    for name in ("catalogue.toml", "generators.py"):
        shutil.copy(folder / name, dest / name)
    return (folder / "catalogue.toml").read_text()


def test_a_broken_catalogue_gets_a_clear_error(folder, tmp_path) -> None:
    text = copy_catalogue(folder, tmp_path)
    ids = re.findall(r'^grade_id = "([^"]+)"', text, re.M)
    book = re.search(r'^book = "([^"]+)"', text, re.M)
    for broken, message in (
        (text.replace(book.group(0), 'book = "no_such_book"', 1), "book 'no_such_book'"),
        (text.replace(f'grade_id = "{ids[1]}"', f'grade_id = "{ids[0]}"'), "appears twice"),
        (re.sub(r"^points = ", "pionts = ", text, count=1, flags=re.M), "unknown keys ['pionts']"),
        (text.replace("\n[[test]]\n", "\n[[test\n", 1), "catalogue.toml"),
    ):
        (tmp_path / "catalogue.toml").write_text(broken)
        with pytest.raises(CatalogueError, match=re.escape(message)):
            Assignment.load(tmp_path)


def test_a_broken_generator_is_named_before_anything_is_graded(folder, tmp_path) -> None:
    text = copy_catalogue(folder, tmp_path)
    Assignment.load(tmp_path).check_inputs()  # the course's own generators are fine
    test = next(t for t in Assignment.load(folder).tests if t.generator and t.params)
    block = text.split(f'grade_id = "{test.grade_id}"', 1)
    entry = block[1].split("[[test]]", 1)
    generator = f'generator = "{test.generator}"'

    def with_entry(new: str) -> None:
        rest = new + ("[[test]]" + entry[1] if len(entry) > 1 else "")
        (tmp_path / "catalogue.toml").write_text(block[0] + f'grade_id = "{test.grade_id}"' + rest)

    with_entry(entry[0].replace(generator, 'generator = "no_such_generator"', 1))
    with pytest.raises(CatalogueError, match=f"{test.grade_id}: no generator 'no_such_generator'"):
        Assignment.load(tmp_path).check_inputs()
    # a generator that raises on its parameters
    with (tmp_path / "generators.py").open("a") as handle:
        handle.write(
            "\n\ndef _raises(rng, **params):\n    raise TypeError('unexpected parameters')\n"
            "\n\ndef _makes_nan(rng, **params):\n    return np.full((2, 3), np.nan)\n"
        )
    with_entry(entry[0].replace(generator, 'generator = "_raises"', 1))
    with pytest.raises(CatalogueError, match=rf"{test.grade_id}: generator '_raises' failed"):
        Assignment.load(tmp_path).check_inputs()
    with_entry(entry[0].replace(generator, 'generator = "_makes_nan"', 1))
    with pytest.raises(CatalogueError, match=f"{test.grade_id}: the generator made NaN"):
        Assignment.load(tmp_path).check_inputs()


# -- what the grader accepts from a graded cell --------------------------------------------------


def test_the_grader_judges_results_with_the_reference_and_names_the_worst_input(
    assignment,
) -> None:
    test = values_test(assignment)
    inputs = assignment.inputs[test.grade_id]
    rows = right_rows(assignment, test.grade_id)
    payload = {"grade_id": test.grade_id, "results": rows}
    assert assignment.judge(test, [payload]).status == Status.PASSED
    worst = len(rows) // 2
    expected = np.asarray(rows[worst][0])
    allowed = test.atol + test.rtol * float(np.max(np.abs(expected)))  # the catalogue's rule
    off = 10 * allowed + 1e-9
    rows[worst][0] = (expected + off).tolist()
    found = assignment.judge(test, [payload])
    assert found.status == Status.FAILED
    assert found.message.startswith(f"{test.function}: {test.regime}")
    assert f"(1 of {len(inputs)} inputs fail)" in " ".join(found.message.split())
    assert grading.show(inputs[worst], test.arguments) in found.message
    assert found.worst_input == inputs[worst].tolist()
    assert found.failing == 1 and found.total == len(inputs)
    assert 0.9 * off < found.error < 1.1 * off and np.isclose(found.allowed, allowed)
    assert found.regime == test.regime and found.max_points == test.points
    rows[worst] = [None, grading.problem("raised", "raised ZeroDivisionError: by zero", error="Z")]
    found = assignment.judge(test, [payload])
    assert "the function raised ZeroDivisionError: by zero" in " ".join(found.message.split())
    assert "the function raised Z " in " ".join(found.public_message.split())  # not their text
    assert "by zero" not in " ".join(found.public_message.split())
    shortcut = grading.problem("shortcut", "calls scipy.linalg.expm", routine="scipy.linalg.expm")
    found = assignment.judge(test, [{"grade_id": test.grade_id, "results": [[None, shortcut]]}])
    message = " ".join(found.message.split())
    advice = assignment.advice[test.function]
    assert message.startswith(f"{test.function} calls scipy.linalg.expm: {advice}")
    assert found.findings == [shortcut]


FORGED = {
    "no results": [],
    "two sets": ["right", "right"],
    "another test": [{"grade_id": "other", "results": "right"}],
    "too many rows": [{"grade_id": "own", "results": "right+1"}],
    "not a dict": [[1, 2, 3]],
    "rows not pairs": [{"grade_id": "own", "results": "triples"}],
    "value with problem": [{"grade_id": "own", "results": "value+problem"}],
    "problem as text": [{"grade_id": "own", "results": "problem as text"}],
    "unknown problem": [{"grade_id": "own", "results": [[None, {"kind": "pass", "text": "x"}]]}],
}


@pytest.mark.parametrize("case", sorted(FORGED))
def test_malformed_results_are_rejected_with_zero_points(assignment, case) -> None:
    test = values_test(assignment)
    other = next(t.grade_id for t in assignment.tests if t.grade_id != test.grade_id)
    rows = right_rows(assignment, test.grade_id)
    count = len(rows)
    made = {
        "right": rows,
        "right+1": [*rows, rows[0]],
        "triples": [[1.0, 2.0, 3.0]] * count,
        "value+problem": [[[1.0], "x"]] * count,
        "problem as text": [[None, "x"]] * count,
    }
    payloads = []
    for payload in FORGED[case]:
        if payload == "right":
            payload = {"grade_id": test.grade_id, "results": rows}
        elif isinstance(payload, dict):
            grade_id = other if payload["grade_id"] == "other" else test.grade_id
            results = payload["results"]
            payload = {
                "grade_id": grade_id,
                "results": made.get(results) if isinstance(results, str) else results,
            }
        payloads.append(payload)
    found = assignment.judge(test, payloads)
    assert found.status == Status.REJECTED
    assert found.message.endswith("; 0 points.") and "results rejected" in found.message
    assert found.message.startswith(f"{test.function}: {test.regime}")


VERDICT_TESTS = [
    (folder, test.grade_id)
    for folder in ASSIGNMENTS
    for test in Assignment.load(folder).tests
    if test.kind == VERDICTS
]


@pytest.mark.parametrize(
    ("folder_", "grade_id"), VERDICT_TESTS, ids=[f"{f.name}/{g}" for f, g in VERDICT_TESTS]
)
def test_verdicts_are_judged_by_the_grader_with_its_own_expected_list(folder_, grade_id) -> None:
    assignment = loaded(folder_)[0]
    test = assignment.test(grade_id)
    right = [[want, None] for _label, want in test.cases]
    assert {want for _label, want in test.cases} == {True, False}  # both verdicts are tested

    def judged(rows):
        return assignment.judge(test, [{"grade_id": grade_id, "results": rows}])

    assert judged(right).status == Status.PASSED
    label = next(label for label, want in test.cases if want is False)
    message = " ".join(judged([[True, None]] * len(test.cases)).message.split())
    assert f"for {label} the function returned True (expected False)" in message
    first, want = test.cases[0]
    message = " ".join(judged([[f"np.{want}_", None], *right[1:]]).message.split())
    assert f"returned np.{want}_ (expected {want})" in message
    assert "was not called" in judged(right[:2]).message


# -- a new term ----------------------------------------------------------------------------------

# A term's seed (SO3_TERM_SEED) other than the default 0.
NEW_TERM = "2027"
_TERMS: dict[Path, Assignment] = {}


def next_term(folder: Path) -> Assignment:
    """The assignment of ``folder`` as it is graded in the term NEW_TERM (loaded once)."""
    if folder not in _TERMS:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("SO3_TERM_SEED", NEW_TERM)
            _TERMS[folder] = Assignment.load(folder)
            _TERMS[folder].inputs  # noqa: B018 -- made now, with the term's seed
    return _TERMS[folder]


def test_a_new_term_changes_every_hidden_input_and_no_grade(assignment) -> None:
    term = next_term(assignment.folder)
    random = [t for t in assignment.tests if t.kind != VERDICTS and t.generator != "given"]
    assert random
    for test in random:
        before, after = assignment.inputs[test.grade_id], term.inputs[test.grade_id]
        assert before.shape != after.shape or not np.allclose(before, after), test.grade_id
    verdicts = quiet_grade(term)
    assert {g: v.status for g, v in verdicts.items()} == {
        t.grade_id: Status.PASSED for t in assignment.tests
    }


# -- known mistakes, graded in this process as the grader judges them ---------------------------

KNOWN = [(folder, mistake) for folder in ASSIGNMENTS for mistake in mistakes(folder)]


@pytest.mark.parametrize(
    ("folder_", "mistake"), KNOWN, ids=[f"{f.name}/{m.name}" for f, m in KNOWN]
)
def test_each_mistake_loses_exactly_its_cells(folder_, mistake: Mistake) -> None:
    assignment = loaded(folder_)[0]
    solution = solution_answers(folder_)
    assert all(mistake.answers[cell] != solution[cell] for cell in mistake.answers)
    verdicts = quiet_grade(assignment, mistake.answers)
    assert lost(verdicts) == mistake.loses, mistake.why
    for grade_id, text in mistake.messages.items():
        assert text in " ".join(verdicts[grade_id].message.split()), grade_id
    for found in verdicts.values():  # a named wrong answer is said in the feedback's message
        if found.diagnosis is not None:
            assert " ".join(found.diagnosis_message.split()) in " ".join(
                found.public_message.split()
            )


@pytest.mark.parametrize(
    ("folder_", "mistake"), KNOWN, ids=[f"{f.name}/{m.name}" for f, m in KNOWN]
)
def test_each_mistake_loses_the_same_cells_in_a_new_term(folder_, mistake: Mistake) -> None:
    verdicts = quiet_grade(next_term(folder_), mistake.answers)
    assert lost(verdicts) == mistake.loses, mistake.why
    for grade_id, text in mistake.messages.items():
        assert text in " ".join(verdicts[grade_id].message.split()), grade_id


def test_each_assignment_has_mistakes_and_one_for_the_sandboxed_batch(folder) -> None:
    found = mistakes(folder)
    assert found and any(m.loses for m in found)
    assert batch_mistake(folder).loses  # the batch's buggy submission loses something


def test_a_malformed_mistakes_file_is_named(folder, tmp_path) -> None:
    text = (folder / MISTAKES_FILE).read_text()
    head, tail = text.split("\n[[mistake]]\n", 1)  # the changes below are in the first mistake
    first = mistakes(folder)[0]
    cell, grade_id = next(iter(first.answers)), sorted(first.loses)[0]
    quotes = "'" * 3
    cases = (
        (tail.replace(f'"{grade_id}"', '"no_such_cell"', 1), "loses unknown grade ids"),
        (tail.replace(f"\n{cell} = {quotes}", f"\nno_such_answer = {quotes}", 1), "unknown answer"),
        (tail.replace("\nloses = ", "\nloose = ", 1), "unknown keys ['loose']"),
        (tail.replace("batch = true", "batch = false"), "0 mistakes have batch = true"),
        ("[[mistake\n" + tail, MISTAKES_FILE),
    )
    for i, (broken, message) in enumerate(cases):
        assert broken != tail, message
        case = tmp_path / f"case{i}"  # the loader reads each folder once
        case.mkdir()
        for name in ("catalogue.toml", "generators.py", notebook_name(folder)):
            shutil.copy(folder / name, case / name)
        (case / MISTAKES_FILE).write_text(head + "\n[[mistake]]\n" + broken)
        with pytest.raises(MistakesError, match=re.escape(message)):
            mistakes(case)
            batch_mistake(case)
