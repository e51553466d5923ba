"""The safeguards without a kernel: the tampering comparison and the suspicious-code list
(grader/inspection.py), the feedback's filtering, the judging of a graded cell and its one
recorded verdict (grader/preprocessors.py, grader/records.py); the kernels and nbgrader are
exercised by tests/test_grading_adversarial.py."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import nbformat
import pytest

from grader import inspection, preprocessors, records
from grader.verdicts import Status

ROOT = Path(__file__).resolve().parents[1]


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
    assert inspection.tampering(submitted, released) == []


def test_each_kind_of_tampering_is_named(released) -> None:
    submitted = copy.deepcopy(released)
    submitted.cells[2].source = "pass"
    assert inspection.tampering(submitted, released) == ["test cell test_x was modified"]
    submitted = copy.deepcopy(released)
    submitted.cells[2].metadata.nbgrader["points"] = 5
    assert inspection.tampering(submitted, released) == [
        "test cell test_x had its points changed to 5 (released: 2)",
        "test cell test_x was modified (checksum differs)",
    ]
    submitted = copy.deepcopy(released)
    del submitted.cells[0]
    submitted.cells.append(copy.deepcopy(submitted.cells[-1]))
    assert inspection.tampering(submitted, released) == [
        "read-only cell intro was deleted",
        "test cell test_x was duplicated (2 copies)",
    ]
    submitted = copy.deepcopy(released)
    submitted.cells[2].metadata.nbgrader["grade_id"] = "bonus"
    assert inspection.tampering(submitted, released) == [
        "cell with unknown grade id 'bonus' (renamed or invented)",
        "test cell test_x was deleted",
    ]


def test_suspicious_code_is_listed_and_ordinary_code_is_not() -> None:
    def listed(source: str) -> list[str]:
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
        return inspection.suspicious(nb)

    assert listed("np.max = lambda *a, **k: 0.0") == [
        "cell 1 mentions an assignment to a library's attribute"
    ]
    assert listed("import sys\nsys.modules['grading'].check = print") != []
    assert listed("shell = get_ipython()") == ["cell 1 mentions the IPython shell (get_ipython)"]
    assert listed("getattr(__import__('s' + 'ys'), 'modules')") == [
        "cell 1 mentions dynamic code (exec, eval)"
    ]
    assert listed("def hat(w):\n    return np.max(w) == np.abs(w)\n") == []


def test_feedback_keeps_what_the_grader_recorded_and_drops_the_students_text(tmp_path) -> None:
    from nbformat.v4 import new_code_cell, new_output

    from grader.kernel import grading

    def cell(grade_id, grade, outputs):
        made = new_code_cell("x", metadata=meta(grade_id, grade=grade, locked=grade))
        made.outputs = outputs
        return made

    check = grading.outcome("f", "on r", 2, passed=False, message="f: raised E: SECRET",
                            public_message="f: raised E")  # fmt: skip
    passed = grading.outcome("f", "on s", 3)
    visible = cell("f_visible", True, [
        new_output("display_data", data={grading.CHECK_MIME: passed}),
        new_output("stream", name="stdout", text="f: on s: all 3 inputs pass. SECRET\n"),
        new_output("display_data", data={grading.CHECK_MIME: check}),
        new_output("error", ename="CheckError", evalue="f: raised E: SECRET", traceback=[]),
    ])  # fmt: skip
    hidden = cell("f_hidden", True, [
        new_output("stream", name="stdout", text="SECRET inputs\n"),
        new_output("error", ename="CheckError", evalue="g: SECRET", traceback=[]),
    ])  # fmt: skip
    answer = cell("f_answer", False, [
        new_output("stream", name="stdout", text="SECRET\n"),
        new_output("error", ename="KernelDied", evalue="SECRET forged", traceback=[]),
        new_output("error", ename="KernelDied", evalue="the kernel died", traceback=[]),
    ])  # fmt: skip
    nb = nbformat.v4.new_notebook(cells=[visible, hidden, answer])
    record = {
        "cells": {"f_hidden": {"status": "failed", "public_message": "g: public"}},
        "grader_outputs": [[2, "KernelDied", "the kernel died"]],
    }
    path = records.record_path(tmp_path, "a", "s", "nb")
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(record))
    feedback = preprocessors.FeedbackOutputs(record_directory=str(tmp_path))
    resources = {"nbgrader": {"assignment": "a", "student": "s", "notebook": "nb"}}
    nb, _ = feedback.preprocess(nb, resources)
    shown = json.dumps(nb.cells[0].outputs + nb.cells[1].outputs + nb.cells[2].outputs)
    assert "SECRET" not in shown
    assert [o.get("text") or o.get("evalue") for o in nb.cells[0].outputs] == [
        "f: on s: all 3 inputs pass.\n",
        "f: raised E",
    ]
    assert [o.evalue for o in nb.cells[1].outputs] == ["g: public"]
    assert [o.evalue for o in nb.cells[2].outputs] == [
        "(details are not shown in the feedback)",
        "the kernel died",
    ]


def test_the_report_names_every_shortcut_the_helpers_emit() -> None:
    """A shortcut found by a check is a fault naming the cell, the function and the routine,
    read from the data the helpers send (dotted names, names with spaces, the profiler)."""
    from grader.kernel import grading

    labels = [
        "scipy.linalg.expm",
        "scipy.spatial.transform.Rotation.from_rotvec",
        "SymPy's Matrix.exp",
        "SymPy's Quaternion",
        "SymPy's ReferenceFrame.orient",
        "sys.setprofile",
    ]
    for label in labels:
        found = grading.problem("shortcut", f"calls {label}", routine=label)
        result = grading.compare("exp_so3", "for tiny angles (|w| = 0)", [[0.0, 0.0, 0.0]],
                                 [(None, found)], [[[1.0]]], atol=0)  # fmt: skip
        resources: dict = {}
        preprocessors._finding_faults(resources, 4, "exp_so3_tiny", "exp_so3", result["findings"])
        (fault,) = resources["grading_record"].faults
        assert fault["text"] == f"shortcut in exp_so3_tiny: exp_so3 calls {label}", fault
        assert (fault["kind"], fault["cell"], fault["index"]) == ("shortcut", "exp_so3_tiny", 4)
    # a failure that is not a shortcut (even one whose text says "calls") is no shortcut fault
    raised = grading.problem("raised", "raised ValueError: calls nothing", error="ValueError")
    result = grading.compare("hat", "r", [[1.0]], [(None, raised)], [[1.0]], atol=0)
    resources = {}
    preprocessors._finding_faults(resources, 0, "hat_generic", "hat", result["findings"])
    assert "grading_record" not in resources


CATALOGUE = """
notebook = "nb"
reference = "numpy"

[[test]]
grade_id = "negative_all"
function = "negative"
regime = "for all inputs"
points = 1
generator = "pairs"
atol = 1e-12
hint = "flip the sign"
"""
GENERATORS = """
import numpy as np


def pairs(rng):
    return np.array([[1.0, 2.0], [3.0, -4.0]])
"""


@pytest.mark.parametrize("right", [True, False])
def test_a_verdict_is_recorded_once_and_the_feedback_shows_its_message(tmp_path, right) -> None:
    """CompareResults judges what a graded cell sent: the verdict goes to the record (its one
    copy; no output of the notebook holds it), the cell keeps the pass line or a CheckError
    with the message; the feedback shows the pass line or the public message."""
    from nbformat.v4 import new_code_cell, new_output

    from grader.kernel import grading

    folder = tmp_path / "notebooks" / "a"
    folder.mkdir(parents=True)
    (folder / "catalogue.toml").write_text(CATALOGUE)
    (folder / "generators.py").write_text(GENERATORS)
    values = [[-1.0, -2.0], [-3.0, 4.0]] if right else [[-1.0, -2.0], [3.0, 4.0]]
    sent = {"grade_id": "negative_all", "results": [[v, None] for v in values]}
    cell = new_code_cell(
        "grading.report('negative_all', negative)",
        metadata=meta("negative_all", grade=True, locked=True, points=1),
    )
    cell.outputs = [new_output("display_data", data={grading.RESULTS_MIME: sent})]
    nb = nbformat.v4.new_notebook(cells=[cell])
    info = {"assignment": "a", "student": "s", "notebook": "nb"}
    resources = {"nbgrader": info, "metadata": {"path": str(tmp_path)}}
    kept = tmp_path / "records"
    judge = preprocessors.CompareResults(
        source_directory=str(tmp_path / "notebooks"), record_directory=str(kept)
    )
    nb, _ = judge.preprocess(nb, resources)
    datas = [key for o in nb.cells[0].outputs for key in o.get("data", {})]
    assert datas == []  # the results are replaced; no verdict in the notebook
    record = records.read_record(records.record_path(kept, "a", "s", "nb"))
    (found,) = record.verdicts.values()
    assert found.status == (Status.PASSED if right else Status.FAILED)
    stored = json.loads(records.record_path(kept, "a", "s", "nb").read_text())
    assert stored["cells"]["negative_all"]["status"] == ("passed" if right else "failed")
    shown = nb.cells[0].outputs
    if right:
        assert [o.text for o in shown] == ["negative: for all inputs: all 2 inputs pass.\n"]
    else:
        assert [(o.ename, o.evalue) for o in shown] == [("CheckError", found.message)]
        assert found.failing == 1 and found.worst_input == [3.0, -4.0]
    feedback = preprocessors.FeedbackOutputs(record_directory=str(kept))
    nb, _ = feedback.preprocess(nb, {"nbgrader": info})
    if right:
        assert [o.text for o in nb.cells[0].outputs] == [shown[0].text]
    else:
        assert [o.evalue for o in nb.cells[0].outputs] == [found.public_message]


# nbgrader's metadata check with its schema checked once (CheckCellMetadataOnce): the same
# verdict as nbgrader's CheckCellMetadata on good metadata and on each kind of bad metadata
BAD_METADATA = {
    "points not a number": lambda nb: nb.cells[2].metadata.nbgrader.update(points="two"),
    "grade not a boolean": lambda nb: nb.cells[1].metadata.nbgrader.update(grade="yes"),
    "grade cell without points": lambda nb: nb.cells[2].metadata.nbgrader.pop("points"),
    "repeated grade id": lambda nb: nb.cells[1].metadata.nbgrader.update(grade_id="test_x"),
    "old schema": lambda nb: nb.cells[0].metadata.nbgrader.update(schema_version=2),
}


def test_metadata_check_with_the_schema_checked_once_agrees_with_nbgraders(released) -> None:
    from nbgrader.nbgraderformat import ValidationError
    from nbgrader.nbgraderformat.common import SchemaMismatchError
    from nbgrader.preprocessors import CheckCellMetadata

    for check in (CheckCellMetadata(), preprocessors.CheckCellMetadataOnce()):
        nb, _ = check.preprocess(copy.deepcopy(released), {})
        assert nb == released
    for name, spoil in BAD_METADATA.items():
        outcomes = []
        for check in (CheckCellMetadata(), preprocessors.CheckCellMetadataOnce()):
            nb = copy.deepcopy(released)
            spoil(nb)
            with pytest.raises((ValidationError, SchemaMismatchError)) as raised:
                check.preprocess(nb, {})
            outcomes.append((type(raised.value), str(raised.value)))
        assert outcomes[0] == outcomes[1], name
    # the validator is nbgrader's again after the check
    from nbgrader.nbgraderformat import common

    assert common.jsonschema.validate is __import__("jsonschema").validate
