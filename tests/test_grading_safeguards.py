"""grader/safeguards.py without a kernel: the tampering comparison and the suspicious-code list
(the kernels and nbgrader are exercised by tests/test_grading_adversarial.py)."""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "grader"))

import safeguards  # noqa: E402


def meta(grade_id: str, **flags) -> dict:
    nbgrader = {"grade_id": grade_id, "grade": False, "solution": False, "locked": False}
    nbgrader.update(flags, schema_version=3)
    return {"nbgrader": nbgrader}


@pytest.fixture()
def released() -> nbformat.NotebookNode:
    cells = [
        nbformat.v4.new_markdown_cell("Intro", metadata=meta("intro", locked=True)),
        nbformat.v4.new_code_cell("x = 1", metadata=meta("answer", solution=True)),
        nbformat.v4.new_code_cell(
            "assert x == 1", metadata=meta("test_x", grade=True, locked=True, points=2)
        ),
    ]
    for cell in cells:
        cell.id = cell.metadata.nbgrader["grade_id"]
    return nbformat.v4.new_notebook(cells=cells)


def test_an_untouched_submission_with_an_answer_has_no_tampering(released) -> None:
    submitted = copy.deepcopy(released)
    submitted.cells[1].source = "x = 2"
    assert safeguards.tampering(submitted, released) == []


def test_each_kind_of_tampering_is_named(released) -> None:
    submitted = copy.deepcopy(released)
    submitted.cells[2].source = "pass"
    assert safeguards.tampering(submitted, released) == ["test cell test_x was modified"]
    submitted = copy.deepcopy(released)
    submitted.cells[2].metadata.nbgrader["points"] = 5
    assert safeguards.tampering(submitted, released) == [
        "test cell test_x had its points changed to 5 (released: 2)",
        "test cell test_x was modified (checksum differs)",
    ]
    submitted = copy.deepcopy(released)
    del submitted.cells[0]
    submitted.cells.append(copy.deepcopy(submitted.cells[-1]))
    assert safeguards.tampering(submitted, released) == [
        "read-only cell intro was deleted",
        "test cell test_x was duplicated (2 copies)",
    ]
    submitted = copy.deepcopy(released)
    submitted.cells[2].metadata.nbgrader["grade_id"] = "bonus"
    assert safeguards.tampering(submitted, released) == [
        "cell with unknown grade id 'bonus' (renamed or invented)",
        "test cell test_x was deleted",
    ]


def test_suspicious_code_is_listed_and_ordinary_code_is_not() -> None:
    def listed(source: str) -> list[str]:
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
        return safeguards.suspicious(nb)

    assert listed("np.max = lambda *a, **k: 0.0") == [
        "cell 1 mentions an assignment to a library's attribute"
    ]
    assert listed("import sys\nsys.modules['so3_grading'].check = print") != []
    assert listed("shell = get_ipython()") == ["cell 1 mentions the IPython shell (get_ipython)"]
    assert listed("getattr(__import__('s' + 'ys'), 'modules')") == [
        "cell 1 mentions dynamic code (exec, eval)"
    ]
    assert listed("def hat(w):\n    return np.max(w) == np.abs(w)\n") == []


def test_a_check_error_in_feedback_loses_the_students_own_exception_text() -> None:
    message = (
        "f: on r the function raised ValueError: SECRET (1 of 2 inputs fail) more SECRET "
        "(1 of 2 inputs fail).\nWorst input:\nnp.array([1.])\nHint: h"
    )
    cleaned = safeguards._without_student_text(message)
    assert "SECRET" not in cleaned
    assert cleaned.startswith("f: on r the function raised ValueError (1 of 2 inputs fail).")
    verdicts = "v: r: for a the function raised KeyError: SECRET; for b ....\nHint: h"
    assert "SECRET" not in safeguards._without_student_text(verdicts)


def test_the_report_names_every_shortcut_the_helpers_emit() -> None:
    """course.SHORTCUT reads the routine out of checks.shortcut_message, for the forms of name
    the helpers of make_assignment.py give (dotted, with spaces, the profiler)."""
    import checks
    import course

    labels = [
        "scipy.linalg.expm",
        "scipy.spatial.transform.Rotation.from_rotvec",
        "SymPy's Matrix.exp",
        "SymPy's Quaternion",
        "SymPy's ReferenceFrame.orient",
        "sys.setprofile",
    ]
    for label in labels:
        message = checks.shortcut_message("exp_so3", "for tiny angles (|w| = 0)", f"calls {label}")
        match = course.SHORTCUT.match(" ".join(message.split()))
        assert match is not None and match.groups() == ("exp_so3", f"calls {label}"), message
    failure = "exp_so3: for tiny angles: max |error| = 1 (1 of 6 inputs fail). Hint: calls: x"
    assert course.SHORTCUT.match(failure) is None
    assert course.SHORTCUT.match("hat raised ValueError: calls nothing: x") is None
