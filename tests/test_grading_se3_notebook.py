"""The assignment se3-exp-log, in this process: its source notebook and catalogue agree, graded
per function and regime; the inputs visit the regimes the assignment is about; the expected
values (and the second twist accepted at tau = pi) agree with SciPy's expm; the notebook's own
solution passes; each realistic mistake of ``tests/se3_submissions.py`` fails exactly its cells,
and "up to sign" at tau = pi would pass if the catalogue compared up to sign."""

from __future__ import annotations

import dataclasses
import re
import warnings
from pathlib import Path

import nbformat
import numpy as np
import pytest
from scipy.linalg import expm

from grader.catalogue import PASSED, Assignment
from grader.selfcheck import grade
from tests.se3_submissions import MISTAKES

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "notebooks" / "se3-exp-log"
FUNCTIONS = ("hat_se3", "vee_se3", "exp_se3", "log_se3", "hat_se2", "vee_se2", "exp_se2", "log_se2")


@pytest.fixture(scope="module")
def assignment() -> Assignment:
    return Assignment.load(FOLDER)


@pytest.fixture(scope="module")
def source(assignment) -> nbformat.NotebookNode:
    return nbformat.read(FOLDER / f"{assignment.notebook}.ipynb", as_version=4)


def skew(w: np.ndarray) -> np.ndarray:
    """[w]x from cross products with the basis vectors (column j = w x e_j)."""
    return np.column_stack([np.cross(w, e) for e in np.eye(3)])


def twist_matrix(xi: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of a twist (v, w), written out here (not the reference's hat_se3)."""
    out = np.zeros((4, 4))
    out[:3, :3], out[:3, 3] = skew(xi[3:]), xi[:3]
    return out


def planar_matrix(xi: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -xi[2], xi[0]], [xi[2], 0.0, xi[1]], [0.0, 0.0, 0.0]])


def test_the_notebook_and_its_catalogue_agree(assignment, source) -> None:
    assert assignment.mismatches(source) == []
    cells = [c for c in source.cells if c.metadata.get("nbgrader", {}).get("grade")]
    hidden = [c for c in cells if "### BEGIN HIDDEN TESTS" in c.source]
    assert {c.metadata.nbgrader.grade_id for c in hidden} == {t.grade_id for t in assignment.tests}
    for cell in hidden:
        test = assignment.test(cell.metadata.nbgrader.grade_id)
        body = cell.source.split("### BEGIN HIDDEN TESTS", 1)[1]
        assert body.strip() == (
            f'import grading\n\ngrading.report("{test.grade_id}", {test.function})\n'
            "### END HIDDEN TESTS"
        )
        assert re.fullmatch(rf"{test.function}_[a-z_]+", test.grade_id)
    visible = [c for c in cells if c not in hidden]
    assert {c.metadata.nbgrader.grade_id for c in visible} == {f"{f}_visible" for f in FUNCTIONS}
    assert all(c.metadata.nbgrader.points == 0 for c in visible)
    answers = [c for c in source.cells if c.metadata.get("nbgrader", {}).get("solution")]
    ids = [c.metadata.nbgrader.grade_id for c in answers]
    assert ids == ["so3_answer", *(f"{f}_answer" for f in FUNCTIONS)]
    for cell in answers:
        assert "### BEGIN SOLUTION" in cell.source and "### END SOLUTION" in cell.source
        assert "solutions" not in cell.source  # the answer is written out, not imported
    assert all(not c.get("outputs") for c in source.cells if c.cell_type == "code")
    assert assignment.points == 48 and "Points: 48 in total" in source.cells[0].source
    for chapter in ("se3", "se3-exponential", "se3-logarithm", "se2"):
        assert f"`book/{chapter}.md`" in "".join(c.source for c in source.cells)
        assert (ROOT / "book" / f"{chapter}.md").is_file()


def test_every_function_is_graded_in_several_regimes_and_parts(assignment) -> None:
    for name in FUNCTIONS:
        assert sum(t.function == name for t in assignment.tests) >= (1 if "e2" in name else 2)
    rotation, translation = (slice(0, 3), slice(0, 3)), (slice(0, 3), 3)
    exp_parts = {repr(t.part) for t in assignment.tests if t.function == "exp_se3"}
    assert exp_parts == {repr(rotation), repr(translation)}
    log_parts = {repr(t.part) for t in assignment.tests if t.function == "log_se3"}
    assert log_parts == {repr((slice(0, 3),)), repr((slice(3, 6),)), "()"}  # () at pi


def test_the_inputs_visit_the_regimes_of_the_assignment(assignment) -> None:
    x = assignment.inputs
    tiny = x["exp_se3_tiny_translation"]
    angles = np.linalg.norm(tiny[:, 3:], axis=1)
    assert 0.0 in angles and np.any(np.isclose(angles, 1e-300, rtol=1e-12))
    assert np.all(np.linalg.norm(tiny[:, :3], axis=1) >= 0.1)  # w = 0 with a translation
    for grade_id, cosine in (
        ("exp_se3_perpendicular_translation", 0),
        ("exp_se3_screw_translation", 1),
    ):
        v, w = x[grade_id][:, :3], x[grade_id][:, 3:]
        cos = np.abs(np.sum(v * w, axis=1)) / np.linalg.norm(v, axis=1) / np.linalg.norm(w, axis=1)
        np.testing.assert_allclose(cos, cosine, atol=1e-12, err_msg=grade_id)
    sizes = np.linalg.norm(x["exp_se3_perpendicular_translation"][:, :3], axis=1)
    assert sizes.min() < 1e-7 and sizes.max() > 1e2
    generic = x["exp_se3_generic_translation"]
    v, w = generic[:, :3], generic[:, 3:]
    cos = np.abs(np.sum(v * w, axis=1)) / np.linalg.norm(v, axis=1) / np.linalg.norm(w, axis=1)
    assert np.all((cos > 0.15) & (cos < 0.99))  # neither along nor across the axis
    assert np.linalg.norm(x["exp_se3_large_rotation"][:, 3:], axis=1).max() >= 100
    half = x["log_se3_at_pi"]
    R, p = half[:, :3, :3], half[:, :3, 3]
    np.testing.assert_array_equal(R, np.transpose(R, (0, 2, 1)))  # exactly symmetric
    np.testing.assert_allclose(np.trace(R, axis1=1, axis2=2), -1.0, atol=1e-15)
    axes = np.array([np.linalg.eigh(r)[1][:, -1] for r in R])
    assert np.all(np.abs(np.sum(axes * p, axis=1)) > 1e-3 * np.linalg.norm(p, axis=1))
    plane = x["log_se2_at_pi"]
    assert np.all(plane[:, 0, 0] == -1) and np.any(np.signbit(plane[:, 1, 0]))
    thetas = x["log_se2_wide"]
    theta = np.arctan2(thetas[:, 1, 0], thetas[:, 0, 0])
    assert np.all(np.abs(theta) > np.pi / 2) and theta.min() < 0 < theta.max()
    assert np.abs(x["exp_se2_large_translation"][:, 2]).max() >= 1e3


def test_expected_values_agree_with_scipy_expm(assignment) -> None:
    for test in assignment.tests:
        reference = assignment.reference(test.function)
        for i, x in enumerate(assignment.inputs[test.grade_id]):
            e = reference(x)
            where = f"{test.grade_id}[{i}]"
            if test.function == "hat_se3":
                np.testing.assert_array_equal(e, twist_matrix(x), err_msg=where)
            elif test.function == "hat_se2":
                np.testing.assert_array_equal(e, planar_matrix(x), err_msg=where)
            elif test.function == "vee_se3":
                np.testing.assert_allclose(twist_matrix(e), x, rtol=0, atol=1e-13, err_msg=where)
            elif test.function == "vee_se2":
                np.testing.assert_array_equal(planar_matrix(e), x, err_msg=where)
            elif test.function in ("exp_se3", "exp_se2"):
                hat = twist_matrix if test.function == "exp_se3" else planar_matrix
                scale = max(1.0, float(np.abs(x).max()))
                np.testing.assert_allclose(
                    e, expm(hat(x)), rtol=0, atol=1e-12 * scale, err_msg=where
                )
            else:
                hat = twist_matrix if test.function == "log_se3" else planar_matrix
                scale = max(1.0, float(np.abs(x).max()))
                np.testing.assert_allclose(
                    expm(hat(e)), x, rtol=0, atol=1e-12 * scale, err_msg=where
                )
                angle = np.linalg.norm(e[3:]) if test.function == "log_se3" else e[2]
                assert -np.pi < angle <= np.pi + 1e-15, where  # norm rounds up at pi
        if test.alternative is not None:
            inputs = assignment.inputs[test.grade_id]
            expected = np.array([reference(x) for x in inputs])
            for x, e, other in zip(
                inputs, expected, assignment.alternatives(test, inputs, expected), strict=True
            ):
                np.testing.assert_allclose(expm(twist_matrix(other)), x, atol=1e-12 * 1e3)
                assert np.max(np.abs(other + e)) > 1e-3  # the second twist is not -xi


def test_the_solution_passes_every_graded_cell(assignment) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        verdicts = grade(assignment)
    assert {g: v["status"] for g, v in verdicts.items()} == {
        t.grade_id: PASSED for t in assignment.tests
    }


@pytest.mark.parametrize("student", sorted(MISTAKES))
def test_each_mistake_fails_exactly_its_cells(assignment, student) -> None:
    answers, lose = MISTAKES[student]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        verdicts = grade(assignment, answers)
    assert {g for g, v in verdicts.items() if v["status"] != PASSED} == lose


def test_comparing_up_to_sign_at_pi_would_be_wrong_both_ways(assignment) -> None:
    test = assignment.test("log_se3_at_pi")
    up_to_sign = dataclasses.replace(test, alternative=None, either_sign=True)
    inputs = assignment.inputs[test.grade_id]
    reference = assignment.reference(test.function)
    expected = np.array([reference(x) for x in inputs])
    others = assignment.alternatives(test, inputs, expected)

    def judged(as_test, values) -> str:
        rows = [[np.asarray(v).tolist(), None] for v in values]
        return assignment.judge(as_test, [{"grade_id": test.grade_id, "results": rows}])["status"]

    # (-v, -w) is not a twist of the transform: up to sign accepts it, the catalogue does not
    assert (judged(up_to_sign, -expected), judged(test, -expected)) == (PASSED, "failed")
    # the second twist (v + w x p, -w) is: up to sign refuses it, the catalogue accepts it
    assert (judged(up_to_sign, others), judged(test, others)) == ("failed", PASSED)
