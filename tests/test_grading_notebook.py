"""The exercise so3-exp-log: its source notebook and its catalogue agree, graded per function
and regime; hidden cells that only report (no inputs, no expected value); inputs made from the
catalogue in the regimes it names; judgement by the grader with expected values that agree
with independent oracles (SciPy); malformed results rejected; the notebook's own solution
passes and realistic wrong answers fail where they should (graded in this process)."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from grader.catalogue import (
    PASSED,
    REJECTED,
    VERDICTS,
    Assignment,
    CatalogueError,
    assignment_folders,
)
from grader.kernel import grading
from grader.selfcheck import answer_cells, grade

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "notebooks" / "so3-exp-log"
FUNCTIONS = ("hat", "vee", "exp_so3", "log_so3")
GRADED = (*FUNCTIONS, "verify_lemma")


@pytest.fixture(scope="module")
def assignment() -> Assignment:
    return Assignment.load(FOLDER)


@pytest.fixture(scope="module")
def source(assignment) -> nbformat.NotebookNode:
    return nbformat.read(FOLDER / f"{assignment.notebook}.ipynb", as_version=4)


def grade_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade")]


def hidden_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in grade_cells(nb) if "### BEGIN HIDDEN TESTS" in c.source]


def hat_literal(w: np.ndarray) -> np.ndarray:
    """[w]x built from cross products with the basis vectors (column j = w x e_j)."""
    return np.column_stack([np.cross(w, e) for e in np.eye(3)])


def test_every_folder_with_a_catalogue_is_an_assignment() -> None:
    assert assignment_folders(ROOT / "notebooks") == [FOLDER]
    assert not (ROOT / "notebooks" / "derivations" / "catalogue.toml").exists()


def test_the_notebook_and_its_catalogue_agree(assignment, source) -> None:
    assert assignment.mismatches(source) == []
    hidden = {c.metadata.nbgrader.grade_id for c in hidden_cells(source)}
    assert hidden == {t.grade_id for t in assignment.tests}
    # a changed point count or a cell that reports another test is found
    changed = nbformat.from_dict(source)
    cell = next(c for c in changed.cells if c.metadata.get("nbgrader", {}).get("points") == 3)
    cell.metadata.nbgrader.points = 4
    other = next(c for c in hidden_cells(changed) if "exp_so3_tiny" in c.source)
    other.source = other.source.replace('"exp_so3_tiny"', '"exp_so3_large"')
    found = assignment.mismatches(changed)
    assert len(found) == 2 and "4 points in the notebook, 3 here" in " ".join(found), found


def test_grade_cells_are_per_function_with_points_and_total_stated(assignment, source) -> None:
    cells = grade_cells(source)
    ids = [c.metadata.nbgrader.grade_id for c in cells]
    assert len(ids) == len(set(ids))
    total = 0
    for cell in hidden_cells(source):
        meta = cell.metadata.nbgrader
        assert meta["locked"] and meta["points"] > 0, meta["grade_id"]
        assert meta["grade_id"].startswith(tuple(f"{f}_" for f in GRADED)), meta["grade_id"]
        total += meta["points"]
    for name in FUNCTIONS:
        graded = [t for t in assignment.tests if t.function == name]
        assert len(graded) >= 2, f"{name} has fewer than two graded regimes"
        assert all(re.fullmatch(rf"{name}_[a-z_]+", t.grade_id) for t in graded)
    visible = [c for c in cells if "### BEGIN HIDDEN TESTS" not in c.source]
    assert {c.metadata.nbgrader.grade_id for c in visible} == {f"{f}_visible" for f in GRADED}
    assert all(c.metadata.nbgrader.points == 0 for c in visible)
    assert total == assignment.points == 28
    assert f"Points: {total} in total" in source.cells[0].source
    per_function = ", ".join(
        f"`{f}` {sum(t.points for t in assignment.tests if t.function == f)}" for f in GRADED
    )
    assert f"({per_function})" in source.cells[0].source
    solutions = [c for c in source.cells if c.metadata.get("nbgrader", {}).get("solution")]
    assert [c.metadata.nbgrader.grade_id for c in solutions] == [f"{f}_answer" for f in GRADED]
    for cell in solutions:
        assert "### BEGIN SOLUTION" in cell.source and "### END SOLUTION" in cell.source
    assert all(not c.get("outputs") for c in source.cells if c.cell_type == "code")


def test_regimes_named_in_the_brief_are_graded(assignment) -> None:
    ids = {t.grade_id for t in assignment.tests}
    for needed in [
        "hat_generic",
        "vee_generic",
        "exp_so3_generic",
        "exp_so3_tiny",
        "exp_so3_large",
        "log_so3_generic",
        "log_so3_tiny",
        "log_so3_near_pi",
        "log_so3_at_pi",
        "log_so3_rounding",
    ]:
        assert needed in ids
    inputs = assignment.inputs
    norms = np.linalg.norm(inputs["exp_so3_tiny"], axis=1)
    assert 0.0 in norms and np.any(np.isclose(norms, 1e-300, rtol=1e-12))
    assert np.any(np.isclose(norms, 1e-12, rtol=1e-12))
    assert np.isclose(np.linalg.norm(inputs["exp_so3_large"], axis=1).max(), 1e4)
    traces = np.trace(inputs["log_so3_rounding"], axis1=1, axis2=2)
    assert traces.max() > 3.0 and traces.min() < -1.0
    gaps = np.pi - np.linalg.norm(
        Rotation.from_matrix(inputs["log_so3_near_pi"]).as_rotvec(), axis=1
    )
    assert gaps.max() < 2e-4 and gaps.min() < 1e-12
    # generic vectors are not on coordinate axes (a wrong entry of vee would hide there)
    assert np.all(np.abs(inputs["hat_generic"]) > 0)


def test_inputs_come_from_the_seeds_and_a_new_seed_changes_them(assignment) -> None:
    again = Assignment.load(FOLDER)
    for grade_id, inputs in assignment.inputs.items():
        np.testing.assert_array_equal(again.inputs[grade_id], inputs)
    test = assignment.test("exp_so3_generic")
    moved = type(test)(**{**test.__dict__, "seed": test.seed + 1})
    assert not np.allclose(assignment.make_inputs(moved), assignment.inputs["exp_so3_generic"])


def test_hidden_cells_report_only_no_inputs_expected_value_or_verdict(assignment, source) -> None:
    for cell in hidden_cells(source):
        test = assignment.test(cell.metadata.nbgrader.grade_id)
        hidden = cell.source.split("### BEGIN HIDDEN TESTS", 1)[1]
        if test.kind == VERDICTS:
            assert "True" not in hidden and "False" not in hidden
            labels = re.findall(r"\(\s*'([^']+)',\s*_\w+\)", hidden)
            assert labels == [label for label, _want in test.cases]
            continue
        assert hidden.strip() == (
            f'import grading\n\ngrading.report("{test.grade_id}", {test.function})\n'
            "### END HIDDEN TESTS"
        )


def test_a_broken_catalogue_gets_a_clear_error(tmp_path) -> None:
    text = (FOLDER / "catalogue.toml").read_text()
    for broken, message in (
        (text.replace('book = "so3"', 'book = "so4"', 1), "book 'so4' is not in"),
        (text.replace('grade_id = "hat_special"', 'grade_id = "hat_generic"'), "appears twice"),
        (text.replace("points = 2\n", "pionts = 2\n", 1), "unknown keys ['pionts']"),
        (text.replace("\n[[test]]\n", "\n[[test\n", 1), "catalogue.toml"),
    ):
        (tmp_path / "catalogue.toml").write_text(broken)
        with pytest.raises(CatalogueError, match=re.escape(message)):
            Assignment.load(tmp_path)


# -- what the grader accepts from a graded cell ------------------------------------------------


def right_rows(assignment: Assignment, grade_id: str) -> list:
    reference = assignment.reference(assignment.test(grade_id).function)
    return [[np.asarray(reference(x)).tolist(), None] for x in assignment.inputs[grade_id]]


def test_expected_values_agree_with_independent_oracles(assignment) -> None:
    for test in assignment.tests:
        if test.kind == VERDICTS:
            continue
        grade_id, inputs = test.grade_id, assignment.inputs[test.grade_id]
        either = test.either_sign_mask(len(inputs))
        reference = assignment.reference(test.function)
        for i, x in enumerate(inputs):
            e = reference(x)
            if test.function == "hat":
                np.testing.assert_array_equal(e, hat_literal(x), err_msg=grade_id)
            elif test.function == "vee":
                skew = np.array([x[2, 1] - x[1, 2], x[0, 2] - x[2, 0], x[1, 0] - x[0, 1]]) / 2
                np.testing.assert_allclose(e, skew, rtol=0, atol=1e-13, err_msg=grade_id)
            elif test.function == "exp_so3":
                scale = max(1.0, float(np.linalg.norm(x)))
                np.testing.assert_allclose(
                    e, expm(hat_literal(x)), rtol=0, atol=1e-13 * scale, err_msg=grade_id
                )
            else:
                oracle = Rotation.from_matrix(x).as_rotvec()
                error = np.max(np.abs(e - oracle))
                if either is not None and either[i]:
                    error = min(error, np.max(np.abs(e + oracle)))
                    assert abs(np.linalg.norm(e) - np.pi) < 1e-7, grade_id
                assert error < 1e-9, f"{grade_id}[{i}]: off by {error:.3g} from SciPy"
                assert np.linalg.norm(e) <= np.pi + 1e-12
        # and the grader judges SciPy's values (an independent implementation) as passing
        if test.function == "exp_so3":
            oracle = [expm(hat_literal(x)).tolist() for x in inputs]
        elif test.function == "log_so3":
            oracle = [Rotation.from_matrix(x).as_rotvec().tolist() for x in inputs]
        else:
            continue
        payload = {"grade_id": grade_id, "results": [[value, None] for value in oracle]}
        assert assignment.judge(test, [payload])["status"] == PASSED, grade_id


def test_the_grader_judges_results_with_the_reference_and_names_the_worst_input(
    assignment,
) -> None:
    test = assignment.test("exp_so3_tiny")
    rows = right_rows(assignment, "exp_so3_tiny")
    payload = {"grade_id": test.grade_id, "results": rows}
    assert assignment.judge(test, [payload])["status"] == PASSED
    rows[3][0] = (np.array(rows[3][0]) + 1e-9).tolist()
    found = assignment.judge(test, [payload])
    message = found["message"]
    assert found["status"] == "failed" and message.startswith("exp_so3: for tiny angles")
    assert "off by 1e-09" in message and "(1 of 6 inputs fail)" in message
    assert grading.show(assignment.inputs["exp_so3_tiny"][3]) in message
    assert found["worst_input"] == assignment.inputs["exp_so3_tiny"][3].tolist()
    assert found["failing"] == 1 and found["total"] == 6
    assert 0.9e-9 < found["error"] < 1.1e-9 and found["allowed"] == 1e-15
    assert found["regime"] == test.regime and found["max_points"] == 2
    rows[3] = [None, grading.problem("raised", "raised ZeroDivisionError: by zero", error="Z")]
    found = assignment.judge(test, [payload])
    assert "the function raised ZeroDivisionError: by zero" in " ".join(found["message"].split())
    assert "the function raised Z " in found["public_message"]  # without the student's text
    assert "by zero" not in " ".join(found["public_message"].split())
    shortcut = grading.problem("shortcut", "calls scipy.linalg.expm", routine="scipy.linalg.expm")
    found = assignment.judge(test, [{"grade_id": test.grade_id, "results": [[None, shortcut]]}])
    message = " ".join(found["message"].split())
    assert message.startswith("exp_so3 calls scipy.linalg.expm: implement Rodrigues' formula")
    assert found["findings"] == [shortcut]


FORGED = {
    "no results": [],
    "two sets": ["right", "right"],
    "another test": [{"grade_id": "exp_so3_generic", "results": "right"}],
    "too many rows": [{"grade_id": "exp_so3_tiny", "results": "right+1"}],
    "not a dict": [[1, 2, 3]],
    "rows not pairs": [{"grade_id": "exp_so3_tiny", "results": [[1.0, 2.0, 3.0]] * 6}],
    "value with problem": [{"grade_id": "exp_so3_tiny", "results": [[[1.0], "x"]] * 6}],
    "problem as text": [{"grade_id": "exp_so3_tiny", "results": [[None, "x"]] * 6}],
    "unknown problem": [
        {"grade_id": "exp_so3_tiny", "results": [[None, {"kind": "pass", "text": "x"}]]}
    ],
}


@pytest.mark.parametrize("case", sorted(FORGED))
def test_malformed_results_are_rejected_with_zero_points(assignment, case) -> None:
    rows = right_rows(assignment, "exp_so3_tiny")
    payloads = []
    for payload in FORGED[case]:
        if payload == "right":
            payload = {"grade_id": "exp_so3_tiny", "results": rows}
        elif isinstance(payload, dict) and payload["results"] == "right":
            payload = {**payload, "results": rows}
        elif isinstance(payload, dict) and payload["results"] == "right+1":
            payload = {**payload, "results": [*rows, rows[0]]}
        payloads.append(payload)
    found = assignment.judge(assignment.test("exp_so3_tiny"), payloads)
    assert found["status"] == REJECTED
    assert found["message"].endswith("; 0 points.") and "results rejected" in found["message"]
    assert found["message"].startswith("exp_so3: for tiny angles")


def test_verdicts_are_judged_by_the_grader_with_its_own_expected_list(assignment) -> None:
    lemma = assignment.test("verify_lemma_verdicts")
    right = [[want, None] for _label, want in lemma.cases]
    assert [want for _label, want in lemma.cases] == [True, True, False, False, False, False]

    def judged(rows):
        return assignment.judge(lemma, [{"grade_id": lemma.grade_id, "results": rows}])

    assert judged(right)["status"] == PASSED
    message = " ".join(judged([[True, None]] * len(lemma.cases))["message"].split())
    assert "for twice the hat map the function returned True (expected False)" in message
    message = " ".join(judged([["np.True_", None], *right[1:]])["message"].split())
    assert "returned np.True_ (expected True)" in message
    assert "was not called" in judged(right[:2])["message"]


# -- answer code graded in this process, as the grader judges it ---------------------------------


def failed(assignment: Assignment, answers: dict[str, str] | None = None) -> set[str]:
    return {g for g, found in grade(assignment, answers).items() if found["status"] != PASSED}


def test_source_solution_passes_every_hidden_test(assignment) -> None:
    found = grade(assignment)
    assert set(found) == {t.grade_id for t in assignment.tests}
    assert all(v["status"] == PASSED for v in found.values()), found


def test_a_verify_lemma_that_always_says_true_fails(assignment, source) -> None:
    answer = answer_cells(source)["verify_lemma_answer"]
    always = answer.replace(
        "return bool(square.is_zero_matrix and cube.is_zero_matrix)", "return True"
    )
    assert always != answer
    found = grade(assignment, {"verify_lemma_answer": always})
    assert {g for g, v in found.items() if v["status"] != PASSED} == {"verify_lemma_verdicts"}
    message = " ".join(found["verify_lemma_verdicts"]["message"].split())
    assert "for twice the hat map the function returned True (expected False)" in message


def test_a_sign_flipped_log_fails_only_where_the_sign_is_determined(assignment, source) -> None:
    answer = answer_cells(source)["log_so3_answer"]
    flipped = answer.replace("return tau * omega", "return -tau * omega")
    assert flipped != answer
    failed_ids = failed(assignment, {"log_so3_answer": flipped})
    assert "log_so3_near_pi" in failed_ids
    assert "log_so3_at_pi" not in failed_ids  # either sign is right at exactly pi


def test_regimes_separate_the_textbook_log_from_an_accurate_alternative(assignment, source):
    answer = answer_cells(source)["log_so3_answer"]
    # arccos for the angle (half the digits near pi) with the symmetric-part axis: good enough
    arccos = answer.replace("tau = np.arctan2(s, c)", "tau = np.arccos(c)")
    assert arccos != answer
    assert failed(assignment, {"log_so3_answer": arccos}) == set()
    textbook = (
        "def log_so3(R):\n"
        "    tau = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))\n"
        "    if tau == 0:\n"
        "        return np.zeros(3)\n"
        "    W = (R - R.T) / (2 * np.sin(tau))\n"
        "    return tau * np.array([W[2, 1], W[0, 2], W[1, 0]])\n"
    )
    assert failed(assignment, {"log_so3_answer": textbook}) == {
        "log_so3_tiny",
        "log_so3_near_pi",
        "log_so3_at_pi",
        "log_so3_rounding",
    }


def test_the_kernel_gets_exactly_the_catalogues_inputs_and_a_stale_release_is_refused(
    assignment, source, tmp_path
) -> None:
    """The inputs are not in any cell: the grader writes the catalogue's own arrays into the
    folder the notebook runs in (bit for bit), judges against the same arrays, and removes
    the file; a student version whose graded cells (ids, points) no longer match the
    catalogue is refused (release again)."""
    from grader import safeguards

    resources = {"nbgrader": {"assignment": "so3-exp-log"}, "metadata": {"path": str(tmp_path)}}
    provide = safeguards.ProvideInputs(source_directory=str(FOLDER.parent))
    provide.preprocess(source, resources)
    path = tmp_path / grading.INPUTS_FILE
    for test in assignment.tests:
        if test.kind != VERDICTS:
            sent = grading.inputs_of(test.grade_id, str(path))
            np.testing.assert_array_equal(sent, assignment.inputs[test.grade_id])
            assert sent.dtype == np.float64
    released = nbformat.from_dict(source)
    for cell in hidden_cells(released):  # what nbgrader's release leaves of a graded cell
        cell.source = cell.source.split("### BEGIN HIDDEN TESTS")[0]
    assert assignment.mismatches(released, calls=False) == []
    assert assignment.mismatches(released) != []  # the report calls are gone
    stale = nbformat.from_dict(released)
    cell = next(c for c in hidden_cells(source) if "exp_so3_tiny" in c.source)
    target = next(c for c in stale.cells if c.get("id") == cell.id)
    target.metadata.nbgrader.points = 1
    assert assignment.mismatches(stale, calls=False) == [
        "exp_so3_tiny: 1 points in the notebook, 2 here"
    ]


def test_a_broken_generator_is_named_before_anything_is_graded(tmp_path) -> None:
    for name in ("catalogue.toml", "generators.py"):
        (tmp_path / name).write_text((FOLDER / name).read_text())
    Assignment.load(tmp_path).check_inputs()  # the course's own generators are fine
    text = (FOLDER / "catalogue.toml").read_text()
    (tmp_path / "catalogue.toml").write_text(
        text.replace("params = { count = 12, scales = [0.1, 1.0, 7.0] }", "params = { n = 12 }", 1)
    )
    with pytest.raises(CatalogueError, match=r"hat_generic: generator 'scaled_vectors' failed"):
        Assignment.load(tmp_path).check_inputs()
    (tmp_path / "catalogue.toml").write_text(text.replace('generator = "given"', 'generator = "x"'))
    with pytest.raises(CatalogueError, match="hat_special: no generator 'x'"):
        Assignment.load(tmp_path).check_inputs()
    (tmp_path / "catalogue.toml").write_text(text.replace("[0, 0, 0], [1, 0, 0]", "[nan, 0, 0]"))
    with pytest.raises(CatalogueError, match="hat_special: the generator made NaN"):
        Assignment.load(tmp_path).check_inputs()
