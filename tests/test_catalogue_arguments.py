"""The catalogue keys ``arguments`` (a function of several arguments, a value that is several
arrays) and ``[[wrong_answer]]`` (a known wrong answer named in the feedback and the class
report), and the term's seed, on a catalogue of their own: the kernel unpacks what the grader
packed, the grader judges the same way, a known wrong answer is recognised exactly when every
failing value is it, and a broken declaration gets a clear error."""

from __future__ import annotations

import numpy as np
import pytest
from nbformat.v4 import new_code_cell, new_notebook

from grader import feedback, report
from grader.catalogue import Assignment, CatalogueError
from grader.kernel import grading
from grader.verdicts import Status, Verdict

CATALOGUE = """
notebook = "nb"
reference = "numpy"
generators = "generators.py"

[[test]]
grade_id = "apply_generic"
function = "apply"
regime = "for generic matrices"
points = 1
generator = "matrices_and_vectors"
arguments = [[2, 2], [2]]
atol = 1e-12
hint = "h"

[[test]]
grade_id = "scale_pair"
function = "scale_pair"
regime = "the matrix of the pair"
points = 1
generator = "matrices_and_scalars"
arguments = [[2, 2], []]
part = [[2, 6]]
atol = 1e-12
hint = "h"

[[wrong_answer]]
function = "apply"
value = "transposed_apply"
name = "the transposed matrix"
message = "These are the values of A^T b: the matrix is applied transposed."
"""
GENERATORS = '''
import numpy as np


def matrices_and_vectors(rng):
    """Rows of (A raveled, b); the first A is symmetric."""
    a = rng.normal(size=(5, 2, 2))
    a[0] = a[0] + a[0].T
    b = rng.normal(size=(5, 2))
    return np.concatenate([a.reshape(5, 4), b], axis=1)


def matrices_and_scalars(rng):
    return np.concatenate([rng.normal(size=(3, 4)), rng.normal(size=(3, 1))], axis=1)


def transposed_apply(a, b):
    return a.T @ b
'''


def apply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a @ b


def scale_pair(a: np.ndarray, s: float) -> tuple:
    """Two values: the scalar twice (a vector of 2), then s A (the part graded)."""
    return np.array([s, s]), s * a


@pytest.fixture
def assignment(tmp_path, monkeypatch) -> Assignment:
    monkeypatch.delenv("SO3_TERM_SEED", raising=False)
    (tmp_path / "catalogue.toml").write_text(CATALOGUE)
    (tmp_path / "generators.py").write_text(GENERATORS)
    found = Assignment.load(tmp_path)
    references = {"apply": apply, "scale_pair": scale_pair}
    monkeypatch.setattr(found, "reference", references.__getitem__)
    return found


@pytest.fixture
def kernel(assignment, tmp_path, monkeypatch) -> list:
    """What the graded cells send, run as in the kernel on the grader's inputs file."""
    sent: list = []
    path = tmp_path / grading.INPUTS_FILE
    assignment.write_inputs(path)
    monkeypatch.setattr(grading, "INPUTS_FILE", str(path))
    monkeypatch.setattr(grading, "_publish", lambda mime, payload: sent.append(payload))
    return sent


def judged(assignment: Assignment, grade_id: str, func) -> Verdict:
    """The verdict of func, called in the kernel's way by grading.report."""
    sent: list = []
    publish = grading._publish
    grading._publish = lambda mime, payload: sent.append(payload)
    try:
        grading.report(grade_id, func)
    finally:
        grading._publish = publish
    return assignment.judge(assignment.test(grade_id), sent)


def test_the_kernel_unpacks_the_arguments_the_grader_packed(assignment, kernel) -> None:
    calls: list = []

    def spy(a, b):
        calls.append((a, b))
        return a @ b

    assert judged(assignment, "apply_generic", spy).status == Status.PASSED
    rows = assignment.inputs["apply_generic"]
    assert len(calls) == len(rows) == 5
    for (a, b), row in zip(calls, rows, strict=True):
        assert a.shape == (2, 2) and b.shape == (2,)
        np.testing.assert_array_equal(a, row[:4].reshape(2, 2))  # the packing the file states
        np.testing.assert_array_equal(b, row[4:])
    assert grading.arguments_of("apply_generic") == [[2, 2], [2]]
    assert grading.arguments_of("scale_pair") == [[2, 2], []]


def test_a_value_of_several_arrays_is_judged_raveled_on_its_part(assignment, kernel) -> None:
    def scalar_is_a_float(a, s):
        assert isinstance(s, float)  # a shape [] argument arrives as a float
        return np.array([s, s]), s * a

    assert judged(assignment, "scale_pair", scalar_is_a_float).status == Status.PASSED
    # the first value is outside the part: wrong there costs nothing
    assert judged(assignment, "scale_pair", lambda a, s: (np.zeros(2), s * a)).passed
    found = judged(assignment, "scale_pair", lambda a, s: (np.array([s, s]), 2 * s * a))
    assert found.status == Status.FAILED and found.failing == 3
    row = assignment.inputs["scale_pair"][0]
    assert grading.value_array((np.array([row[4]] * 2), row[4] * row[:4].reshape(2, 2))).shape == (
        6,
    )


def test_the_worst_input_is_shown_as_its_arguments(assignment, kernel) -> None:
    found = judged(assignment, "apply_generic", lambda a, b: a @ b + 1.0)
    assert found.status == Status.FAILED
    row = np.asarray(found.worst_input)
    a, b = grading.split_arguments(row, [[2, 2], [2]])
    assert f"argument 1: {grading.show(a)}" in found.message
    assert f"argument 2: {grading.show(b)}" in found.message


def test_a_visible_check_takes_several_arguments(monkeypatch) -> None:
    monkeypatch.setattr(grading, "_publish", lambda mime, payload: None)
    a, b = np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([1.0, -1.0])
    grading.check("apply", "r", apply, [(a, b)], [np.array([-1.0, -1.0])], atol=1e-12)
    with pytest.raises(grading.CheckError, match=r"argument 2: np\.array\(\[ 1\., -1\.\]\)"):
        grading.check("apply", "r", apply, [(a, b)], [np.array([-1.0, 0.0])], atol=1e-12)
    pair = (np.array([2.0, 2.0]), 2.0 * a)
    grading.check("scale_pair", "r", scale_pair, [(a, 2.0)], [pair], atol=1e-12)


def test_the_known_wrong_answer_is_named(assignment, kernel) -> None:
    found = judged(assignment, "apply_generic", lambda a, b: a.T @ b)
    assert found.status == Status.FAILED
    # the symmetric first matrix gives the right value: 4 of the 5 inputs fail
    assert found.failing == 4
    assert found.diagnosis == "the transposed matrix"
    assert found.diagnosis_message.startswith("These are the values of A^T b")
    for text in (found.message, found.public_message):
        assert "the matrix is applied transposed" in " ".join(text.split())


@pytest.mark.parametrize(
    "student",
    [
        lambda a, b: a @ b,  # right
        lambda a, b: a @ b + 1.0,  # wrong, and not the known wrong answer
        lambda a, b: a.T @ b + 1e-6,  # near it, outside the tolerance
        lambda a, b: a.T @ b if b[0] > 0 else -(a @ b),  # it on some inputs only
        lambda a, b: np.full(2, np.nan),  # NaN
        lambda a, b: (a.T @ b)[:1],  # the wrong shape
    ],
    ids=["right", "other", "near", "partly", "nan", "shape"],
)
def test_nothing_else_is_named_the_known_wrong_answer(assignment, kernel, student) -> None:
    found = judged(assignment, "apply_generic", student)
    assert found.diagnosis is None and found.diagnosis_message is None
    assert "applied transposed" not in " ".join((found.message or "").split())


def test_the_diagnosis_reaches_the_feedback_summary_and_the_class_report(assignment, kernel):
    wrong = judged(assignment, "apply_generic", lambda a, b: a.T @ b)
    other = judged(assignment, "apply_generic", lambda a, b: a @ b + 1.0)
    nb = new_notebook(cells=[new_code_cell("grading.report('apply_generic', apply)")])
    nb.cells[0].metadata["nbgrader"] = {
        "grade": True,
        "grade_id": "apply_generic",
        "points": 1,
        "score": 0,
    }
    found = feedback.summary(nb, {"apply_generic": wrong}, "book")
    regime = found["functions"][0]["regimes"][0]
    assert regime["diagnosis"] == wrong.diagnosis_message
    assert (
        feedback.summary(nb, {"apply_generic": other}, "book")["functions"][0]["regimes"][0][
            "diagnosis"
        ]
        == ""
    )
    question = report.Question("apply_generic", 1, "apply", "for generic matrices")
    students = [
        report.Student("s1", Status.GRADED, {"apply_generic": 0}, {"apply_generic": wrong}),
        report.Student("s2", Status.GRADED, {"apply_generic": 0}, {"apply_generic": wrong}),
        report.Student("s3", Status.GRADED, {"apply_generic": 0}, {"apply_generic": other}),
    ]
    groups = report.build(report.ClassData("toy", [question], students))["questions"][0]["failures"]
    kinds = {g["kind"]: g for g in groups}
    assert kinds["known mistake: the transposed matrix"]["student_ids"] == ["s1", "s2"]
    assert kinds["known mistake: the transposed matrix"]["diagnosis"] == "the transposed matrix"
    assert kinds[grading.ABOVE_TOLERANCE]["student_ids"] == ["s3"]
    assert kinds[grading.ABOVE_TOLERANCE]["diagnosis"] is None


def test_the_term_seed_changes_the_inputs_and_nothing_else(tmp_path, monkeypatch) -> None:
    (tmp_path / "catalogue.toml").write_text(CATALOGUE)
    (tmp_path / "generators.py").write_text(GENERATORS)
    monkeypatch.delenv("SO3_TERM_SEED", raising=False)
    first = Assignment.load(tmp_path).inputs
    monkeypatch.setenv("SO3_TERM_SEED", "0")
    for grade_id, rows in Assignment.load(tmp_path).inputs.items():
        np.testing.assert_array_equal(rows, first[grade_id])  # 0 is no term: the seeds as they are
    monkeypatch.setenv("SO3_TERM_SEED", "2027")
    new = Assignment.load(tmp_path).inputs
    again = Assignment.load(tmp_path).inputs
    for grade_id, rows in new.items():
        assert rows.shape == first[grade_id].shape
        assert not np.any(np.isclose(rows, first[grade_id]))
        np.testing.assert_array_equal(rows, again[grade_id])  # the same term, the same inputs
    for bad in ("-1", "spring", "1.5"):
        monkeypatch.setenv("SO3_TERM_SEED", bad)
        with pytest.raises(CatalogueError, match="SO3_TERM_SEED must be a whole number"):
            Assignment.load(tmp_path).inputs  # noqa: B018


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("arguments = [[2, 2], [2]]", "arguments = [[2, 2], [0]]"), "positive sizes"),
        (("arguments = [[2, 2], [2]]", "arguments = []"), "the shape of each argument"),
        (("arguments = [[2, 2], [2]]", "arguments = [[2, 2], [3]]"), "must pack 7 numbers"),
        (('value = "transposed_apply"', 'value = "nowhere"'), "no function 'nowhere'"),
        (('function = "apply"\nvalue', 'function = "other"\nvalue'), "no test of values"),
        (('name = "the transposed matrix"\n', ""), "missing \\['name'\\]"),
        (('name = "the transposed', 'tests = ["scale_pair"]\nname = "the transposed'), "not its"),
    ],
)
def test_a_broken_declaration_gets_a_clear_error(tmp_path, change, message) -> None:
    old, new = change
    assert old in CATALOGUE
    (tmp_path / "catalogue.toml").write_text(CATALOGUE.replace(old, new, 1))
    (tmp_path / "generators.py").write_text(GENERATORS)
    with pytest.raises(CatalogueError, match=message):
        Assignment.load(tmp_path).check_inputs()
