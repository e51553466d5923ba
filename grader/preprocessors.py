"""The nbgrader preprocessors of the course (instructors only; named by nbgrader_config.py).

Against broken and hostile submissions, and to judge outside the student's kernel:

- ``RestoreCells``: before grading, every cell of the released notebook that is missing from the
  submission is put back and every known cell gets its released nbgrader metadata and type back
  (nbgrader's own ``OverwriteCells``, which runs next, then restores the instructor's source of
  every locked cell, hidden tests included, from the gradebook);
- ``ProvideInputs``: before execution, writes the inputs of the graded tests, made from the
  assignment's catalogue, into the folder the notebook runs in (read-only in the sandbox);
- ``SafeExecute``: nbgrader's ``Execute`` that never credits a cell after the kernel died (each
  later code cell gets an error output, so it scores 0) and caps the output kept per cell; the
  bounds the sandbox's launcher saw the kernel reach (its scratch space full, output to its
  standard streams dropped, its wall-clock limit) become faults of the record;
- ``CompareResults``: after execution, judges each graded cell here, in the grading process:
  the cell only sent what the student's function returned; the expected values are computed
  from the reference ``solutions/`` and never reach the student's kernel. It writes the
  notebook's grading record (``grader/records.py``): the verdicts (their one copy) and faults;
- ``FeedbackOutputs``: the feedback keeps only what the grader recorded;
- ``ClearHiddenTestsOfTestCells``: nbgrader's ``ClearHiddenTests`` on test cells only;
- ``FeedbackSummary``: the summary at the top of the feedback (``grader/feedback.py``);
- ``CheckCellMetadataOnce``: nbgrader's ``CheckCellMetadata``, with nbgrader's metadata schema
  checked once per process instead of once per cell.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import jsonschema
import nbformat
from jsonschema.protocols import Validator
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat import NotebookNode
from nbformat.v4 import new_output
from nbgrader.nbgraderformat import common as nbgrader_format
from nbgrader.preprocessors import (
    CheckCellMetadata,
    ClearHiddenTests,
    Execute,
    NbGraderPreprocessor,
)
from nbgrader.utils import is_grade
from traitlets import Dict, Integer, Unicode

from grader.catalogue import Assignment, verdict
from grader.feedback import summary
from grader.inspection import grade_id_of
from grader.kernel import grading
from grader.records import Record, record_of_resources, record_path, write_record
from grader.verdicts import Status, Verdict

KERNEL_DIED = "KernelDied"
NOT_RUN = "NotRunKernelDied"
RESULTS_REJECTED = "ResultsRejected"
TRUNCATED = "[output truncated by the grader:"
# Outputs by which the kernel talks to the grader; in a graded cell they are the kernel's to
# send only as results, and are replaced by the grader's messages.
GRADER_MIMES = (grading.RESULTS_MIME, grading.CHECK_MIME)


class RestoreCells(NbGraderPreprocessor):
    """Put back missing released cells; reset the nbgrader metadata and type of known cells.

    Runs in autograde's sanitizing stage before nbgrader's ``OverwriteCells``, which then
    restores the gradebook's source (with the hidden tests) of every locked cell. Cells with a
    grade id the assignment does not have lose their nbgrader metadata (they run as plain code).
    A missing answer cell comes back as released (``raise NotImplementedError()``).
    """

    release_directory = Unicode(
        "", help="absolute path of the release folder (<release>/<assignment>/<notebook>.ipynb)"
    ).tag(config=True)

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        info = resources["nbgrader"]
        path = Path(self.release_directory) / info["assignment"] / f"{info['notebook']}.ipynb"
        released_cells = nbformat.read(path, as_version=4).cells
        reference = {grade_id_of(c): c for c in released_cells if grade_id_of(c)}
        for cell in nb.cells:
            grade_id = grade_id_of(cell)
            if grade_id is None:
                cell.metadata.pop("nbgrader", None)  # e.g. emptied by DeduplicateIds
                continue
            if grade_id not in reference:
                self.log.warning("cell with unknown grade id %r: made a plain cell", grade_id)
                del cell.metadata["nbgrader"]
                continue
            original = reference[grade_id]
            cell.metadata.nbgrader = copy.deepcopy(original.metadata.nbgrader)
            if cell.cell_type != original.cell_type:
                cell.cell_type = original.cell_type
                if original.cell_type == "code":
                    cell.outputs, cell.execution_count = [], None
                else:
                    cell.pop("outputs", None)
                    cell.pop("execution_count", None)
        position = {grade_id_of(c): i for i, c in enumerate(nb.cells) if grade_id_of(c)}
        insert_at = 0
        for original in released_cells:
            grade_id = grade_id_of(original)
            if grade_id is None:
                continue
            if grade_id in position:
                target = _cell_with(nb, grade_id)
                insert_at = next(i for i, c in enumerate(nb.cells) if c is target) + 1
                continue
            self.log.warning("cell %s missing from the submission: put back", grade_id)
            restored = copy.deepcopy(original)
            if restored.cell_type == "code":
                restored.outputs, restored.execution_count = [], None
            nb.cells.insert(insert_at, restored)
            position[grade_id] = insert_at
            insert_at += 1
        return nb, resources


def _cell_with(nb: NotebookNode, grade_id: str) -> NotebookNode:
    """The last cell with this grade id (the one nbgrader's DeduplicateIds keeps)."""
    return [c for c in nb.cells if grade_id_of(c) == grade_id][-1]


def _error(ename: str, evalue: str) -> NotebookNode:
    return new_output("error", ename=ename, evalue=evalue, traceback=[f"{ename}: {evalue}"])


def _size(msg: dict) -> int:
    content = msg.get("content", {})
    if msg.get("msg_type") == "stream":
        return len(content.get("text", ""))
    return sum(len(str(v)) for v in content.get("data", {}).values())


def _record(resources: dict) -> Record:
    """The grading record of the notebook being graded, kept in nbconvert's resources."""
    return resources.setdefault("grading_record", Record())


def _fault(resources: dict, kind: str, index: int, cell: str, text: str) -> None:
    _record(resources).fault(kind, index, cell, text)


def _grader_error(resources: dict, index: int, ename: str, evalue: str) -> NotebookNode:
    """An error output written by the grader, remembered as such (the feedback keeps it)."""
    _record(resources).grader_outputs.append((index, ename, evalue))
    return _error(ename, evalue)


def _payloads(cell: NotebookNode, mime: str) -> list:
    return [
        output["data"][mime]
        for output in cell.get("outputs", [])
        if output.get("output_type") in ("display_data", "execute_result")
        and mime in output.get("data", {})
    ]


def sandbox_findings(connection_file: str | None) -> list[tuple[str, str]]:
    """(kind, text) of each bound the sandbox's launcher (``grader/sandbox/launch.py``) saw the
    kernel of ``connection_file`` reach, from ``<connection file>.sandbox``, which it removes."""
    if not connection_file:
        return []
    path = Path(connection_file + ".sandbox")
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    finally:
        path.unlink(missing_ok=True)
    found = record.get("findings", []) if isinstance(record, dict) else []
    return [
        (f["kind"], f["text"])
        for f in found
        if isinstance(f, dict)
        and isinstance(f.get("kind"), str)
        and f["kind"].startswith("sandbox_")
        and isinstance(f.get("text"), str)
    ]


def _finding_faults(resources, index: int, label: str, function: str, findings: list) -> None:
    """Faults for the shortcuts and endless loops a failed check of ``function`` found in a
    cell, e.g. 'shortcut in exp_so3_tiny: exp_so3 calls SymPy's Matrix.exp'."""
    kinds = {f.get("kind"): f for f in findings if isinstance(f, dict)}
    if grading.SHORTCUT in kinds:
        routine = str(kinds[grading.SHORTCUT].get("routine", "a library routine"))
        what = f"shortcut in {label}: {function} calls {routine}"
        _fault(resources, "shortcut", index, label, what)
    elif grading.TIMEOUT in kinds:
        what = f"{label}: a call did not return in time (an endless loop?)"
        _fault(resources, "call_timeout", index, label, what)


class SafeExecute(Execute):
    """nbgrader's Execute: a dead kernel never credits a later cell; output per cell is capped.

    When the kernel dies (``os._exit``, a segfault, the CPU limit) or does not respond to the
    interrupt of a cell timeout (student code that catches ``KeyboardInterrupt``), the cell that
    was running gets a ``KernelDied`` error output and every later code cell a
    ``NotRunKernelDied`` one, so
    all of them score 0 (nbgrader scores a test cell with no error output as passed, and a cell
    that never ran has none). Stream and display output beyond ``max_output_bytes`` per cell is
    dropped (one line says how much); error outputs are always kept, their text cut to the cap.
    Each of these events, and each error of a cell that is not a test, is a fault in the record,
    as is each bound of the sandbox the kernel reached (``sandbox_findings``).
    """

    max_output_bytes = Integer(
        100_000, help="characters of stream/display output kept per cell"
    ).tag(config=True)

    def preprocess(self, nb, resources=None, km=None):
        self._died_in: str | None = None
        self._not_run = 0
        self._output_used: dict[int, int] = {}
        self._connection_file: str | None = None
        try:
            nb, resources = super().preprocess(nb, resources, km)
        finally:
            # read once the kernel (and its launcher) ended: nbclient shut it down
            found = sandbox_findings(self._connection_file)
        for kind, text in found:
            _fault(resources, kind, len(nb.cells), "", text)
        if self._not_run:
            _fault(
                resources,
                "not_run",
                len(nb.cells),
                "",
                f"{self._not_run} later code cell(s) not run",
            )
        return nb, resources

    def preprocess_cell(self, cell, resources, index):
        if self._connection_file is None and self.km is not None:
            self._connection_file = self.km.connection_file
        name = grade_id_of(cell) or f"cell {index + 1}"
        if self._died_in is not None:
            if cell.cell_type == "code":
                self._not_run += 1
                what = f"not run: the kernel ended in {self._died_in}; 0 points"
                cell.outputs = [_grader_error(resources, index, NOT_RUN, what)]
            return cell, self.resources
        try:
            cell, _ = super().preprocess_cell(cell, resources, index)
        except DeadKernelError:
            self._died_in = name
            status = self._exit_status()
            what = f"the kernel died in this cell{status}"
            cell.outputs.append(_grader_error(resources, index, KERNEL_DIED, what))
            text = f"the kernel died in {name}{status}; later cells score 0"
            _fault(resources, "kernel_died", index, name, text)
            self.log.error("kernel died in %s%s", name, status)
            return cell, self.resources
        except CellTimeoutError:  # the interrupt did not end the cell (e.g. it was caught)
            self._died_in = name
            what = "the kernel stopped responding in this cell (the interrupt did not end it)"
            cell.outputs.append(_grader_error(resources, index, KERNEL_DIED, what))
            text = f"{what.replace('this cell', name)}; later cells score 0"
            _fault(resources, "unresponsive", index, name, text)
            self.log.error("kernel unresponsive in %s", name)
            return cell, self.resources
        self._faults_of(cell, resources, index, name)
        return cell, self.resources

    def _faults_of(self, cell, resources, index: int, name: str) -> None:
        """The faults of a cell that ran: cut output, cell timeout, errors outside the tests,
        shortcuts and endless loops that a visible test found."""
        if index in getattr(self, "_cut", set()):
            _fault(resources, "output_cut", index, name, f"output of {name} cut (too long)")
        for output in cell.get("outputs", []):
            if output.get("output_type") != "error":
                continue
            ename, evalue = str(output.ename), " ".join(str(output.evalue).split())
            if ename == "CellTimeoutError":
                text = f"{name} ran past the cell time limit and was interrupted"
                _fault(resources, "cell_timeout", index, name, text)
            elif ename != "KeyboardInterrupt" and not is_grade(cell):
                _fault(resources, "error", index, name, f"{name} raised {ename}: {evalue}"[:200])
        if is_grade(cell):
            for payload in _payloads(cell, grading.CHECK_MIME):
                if isinstance(payload, dict) and not payload.get("passed", True):
                    function = str(payload.get("function", ""))
                    _finding_faults(resources, index, name, function, payload.get("findings", []))

    def _exit_status(self) -> str:
        process = getattr(getattr(self.km, "provisioner", None), "process", None)
        code = getattr(process, "returncode", None)
        if code is None:
            return ""
        if code < 0 or code > 128:
            signal_number = -code if code < 0 else code - 128
            return f" (signal {signal_number})"
        return f" (exit status {code})"

    def output(self, outs, msg, display_id, cell_index):
        if msg.get("msg_type") == "error":
            content = msg["content"]
            content["evalue"] = str(content.get("evalue", ""))[: self.max_output_bytes]
            content["traceback"] = [line[: self.max_output_bytes] for line in content["traceback"]]
            return super().output(outs, msg, display_id, cell_index)
        used = self._output_used.get(cell_index, 0)
        size = _size(msg)
        self._output_used[cell_index] = used + size
        cap = self.max_output_bytes
        if used + size <= cap:
            return super().output(outs, msg, display_id, cell_index)
        if used <= cap:
            if msg.get("msg_type") == "stream":
                msg["content"]["text"] = msg["content"]["text"][: cap - used]
                super().output(outs, msg, display_id, cell_index)
            note = f"{TRUNCATED} more than {cap} characters in this cell]\n"
            outs.append(new_output("stream", name="stderr", text=note))
            self._cut = getattr(self, "_cut", set()) | {cell_index}
        return None


class _AssignmentPreprocessor(NbGraderPreprocessor):
    """A preprocessor that reads the catalogue of the assignment being graded."""

    source_directory = Unicode(
        "", help="absolute path of the folder of the assignments (notebooks/)"
    ).tag(config=True)

    def assignment(self, resources: dict) -> Assignment:
        return Assignment.load(Path(self.source_directory) / resources["nbgrader"]["assignment"])


class ProvideInputs(_AssignmentPreprocessor):
    """Before execution: the inputs of the graded tests, made from the catalogue, into the
    folder the notebook runs in (``grading.INPUTS_FILE``; the sandbox mounts it read-only)."""

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        folder = Path(resources.get("metadata", {}).get("path") or ".")
        self.assignment(resources).write_inputs(folder / grading.INPUTS_FILE)
        return nb, resources


class CompareResults(_AssignmentPreprocessor):
    """Judge each graded cell from what it sent, outside the student's kernel; record it all.

    A graded cell calls the student's function on the inputs of its catalogue entry and sends
    the returned values as one output of type ``grading.RESULTS_MIME``. Here, in the grading
    process, the expected values are computed from the same inputs with the reference
    ``solutions/``, and the results are compared with the tolerances of the catalogue. The
    cell's results output is replaced by the grader's message: a pass line, or a ``CheckError``
    output (so nbgrader scores it 0) with the message; the verdict itself goes to the record. A cell
    that already has an error output (the kernel died, the cell was interrupted) keeps it and
    scores 0; missing, duplicated or malformed results get a ``ResultsRejected`` error. Code
    in the kernel can therefore change what it sends, never how it is judged. The record of
    the notebook (verdicts and faults) is written to ``record_directory``.
    """

    record_directory = Unicode("", help="folder of the grading records (JSON)").tag(config=True)

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        assignment = self.assignment(resources)
        record = _record(resources)
        for index, cell in enumerate(nb.cells):
            if cell.cell_type != "code":
                continue
            test = assignment.test(grade_id_of(cell)) if is_grade(cell) else None
            if test is not None:
                self._judge(assignment, test, cell, index, resources)
        folder = Path(resources.get("metadata", {}).get("path") or ".")
        (folder / grading.INPUTS_FILE).unlink(missing_ok=True)
        record.faults.sort(key=lambda fault: fault["index"])
        info = resources["nbgrader"]
        if self.record_directory:
            path = record_path(
                self.record_directory, info["assignment"], info["student"], info["notebook"]
            )
            write_record(path, record)
        return nb, resources

    def _judge(self, assignment: Assignment, test, cell, index: int, resources: dict) -> None:
        payloads = _payloads(cell, grading.RESULTS_MIME)
        kept = [
            o
            for o in cell.get("outputs", [])
            if not any(m in o.get("data", {}) for m in GRADER_MIMES)
        ]
        cell.outputs = kept
        errors = [o for o in kept if o.output_type == "error"]
        if errors:  # the cell failed in the kernel: 0 points, its own error says why
            what = f"{test.grade_id}: the cell raised {errors[0].ename}; 0 points"
            failure = f"cell raised {errors[0].ename}"
            found = _verdict_of(test, Status.ERROR, what, failure=failure)
        else:
            found = assignment.judge(test, payloads)
        _record(resources).verdicts[test.grade_id] = found
        if found.status == Status.REJECTED:
            self.log.warning("%s: %s", test.grade_id, found.message)
            _fault(
                resources,
                "rejected",
                index,
                test.grade_id,
                f"{test.grade_id}: {found.message}"[:300],
            )
            cell.outputs.append(_grader_error(resources, index, RESULTS_REJECTED, found.message))
        elif found.status == Status.PASSED:
            line = assignment.pass_line(test)
            cell.outputs.append(new_output("stream", name="stdout", text=line + "\n"))
        elif found.status == Status.FAILED:
            _finding_faults(resources, index, test.grade_id, test.function, found.findings)
            cell.outputs.append(_error("CheckError", found.message))


def _verdict_of(test, status: Status, message: str, failure: str | None = None) -> Verdict:
    return verdict(test, status, message=message, public_message=message, failure=failure)


def _pass_output(found: Verdict | dict) -> NotebookNode:
    """The pass line of a passed check or verdict, rebuilt from its data."""
    line = grading.pass_line(
        str(found.get("function", "")),
        str(found.get("regime", "")),
        int(found.get("total", 0)),
        verdicts=found.get("kind") == "verdicts",
    )
    return new_output("stream", name="stdout", text=line + "\n")


class FeedbackOutputs(NbGraderPreprocessor):
    """Feedback keeps only what the grader wrote: the verdicts of the graded cells (from the
    grader's record), the outcomes of the visible tests, the grader's own errors, and the names
    of other exceptions.

    Everything a submission prints or displays, and the text and traceback of its exceptions,
    is dropped: it could quote the hidden tests (which run in the same kernel) or their
    expected values. The autograded notebook, for instructors, keeps every output.
    """

    record_directory = Unicode("", help="folder of the grading records (JSON)").tag(config=True)

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        record = record_of_resources(self.record_directory, resources) or Record()
        self._verdicts = record.verdicts
        self._grader_outputs = set(record.grader_outputs)
        return super().preprocess(nb, resources)

    def preprocess_cell(self, cell, resources, index):
        if cell.cell_type != "code":
            return cell, resources
        found = self._verdicts.get(grade_id_of(cell)) if is_grade(cell) else None
        outputs = cell.get("outputs", [])
        kept = []
        checks = _payloads(cell, grading.CHECK_MIME) if is_grade(cell) and found is None else []
        for payload in checks:
            if not isinstance(payload, dict):
                continue
            if payload.get("passed"):
                kept.append(_pass_output(payload))
        failed_checks = [p for p in checks if isinstance(p, dict) and not p.get("passed")]
        for output in outputs:
            if output.output_type != "error":
                continue
            ename, evalue = str(output.ename), str(output.evalue)
            if (index, ename, evalue) in self._grader_outputs:
                pass
            elif found is not None and ename == "CheckError":
                evalue = str(found.get("public_message") or "")
            elif ename == "CheckError" and failed_checks:
                evalue = str(failed_checks.pop(0).get("public_message") or "")
            elif ename == "NameError" and re.fullmatch(r"name '\w+' is not defined", evalue):
                pass
            else:
                evalue = "(details are not shown in the feedback)"
            kept.append(_error(ename, evalue))
        if found is not None and found.status == Status.PASSED:
            kept.insert(0, _pass_output(found))
        cell.outputs = kept
        return cell, resources


class ClearHiddenTestsOfTestCells(ClearHiddenTests):
    """nbgrader's ClearHiddenTests, on the test cells only: an answer that merely mentions the
    hidden-test delimiter cannot make the feedback fail."""

    def preprocess_cell(self, cell, resources, cell_index):
        if not is_grade(cell):
            return cell, resources
        return super().preprocess_cell(cell, resources, cell_index)


class FeedbackSummary(NbGraderPreprocessor):
    """After ``GetGrades``: the summary of the feedback page in ``resources['course_summary']``
    (``feedback.summary``: functions in the order of the notebook, their points and regimes)."""

    record_directory = Unicode("", help="folder of the grading records (JSON)").tag(config=True)
    book_url = Unicode(
        "",
        help="address of the built book as students read it (default: SO3_BOOK_URL, or the "
        "book built in the course folder, seen from the feedback folder)",
    ).tag(config=True)

    lateness = Dict(
        {}, help="student id -> how late the submission was, in words (set by the feedback "
        "command from the deadlines; a student not named: nothing said)",
    ).tag(config=True)  # fmt: skip

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        record = record_of_resources(self.record_directory, resources) or Record()
        base = self.book_url or os.environ.get("SO3_BOOK_URL", "../../../../_build/html")
        resources["course_summary"] = summary(nb, record.verdicts, base)
        student = resources.get("nbgrader", {}).get("student", "")
        resources["course_summary"]["late"] = self.lateness.get(student, "")
        return nb, resources


# -- nbgrader's metadata check, its schema checked once ------------------------------------


@functools.cache
def _schema_validator(schema_json: str) -> Validator:
    """A validator of the schema ``schema_json``, the schema checked against its meta-schema
    once (as ``jsonschema.validate`` does on every call)."""
    schema = json.loads(schema_json)
    kind = jsonschema.validators.validator_for(schema)
    kind.check_schema(schema)
    return kind(schema)


def _validate(instance: object, schema: dict) -> None:
    """``jsonschema.validate(instance, schema)``: the same best-matching error raised."""
    validator = _schema_validator(json.dumps(schema, sort_keys=True))
    error = jsonschema.exceptions.best_match(validator.iter_errors(instance))
    if error is not None:
        raise error


@contextlib.contextmanager
def _schema_checked_once() -> Iterator[None]:
    """nbgrader's metadata validator (``nbgraderformat.common``) calls ``jsonschema.validate``
    once per cell, which checks nbgrader's schema against the JSON Schema meta-schema each
    time: half a second per notebook of about 60 cells, paid twice per graded submission and
    twice per released notebook. Within this block the validator finds ``_validate`` instead,
    the same check with the schema checked once."""
    saved = nbgrader_format.jsonschema
    nbgrader_format.jsonschema = SimpleNamespace(validate=_validate)
    try:
        yield
    finally:
        nbgrader_format.jsonschema = saved


class CheckCellMetadataOnce(CheckCellMetadata):
    """nbgrader's ``CheckCellMetadata`` (every cell's nbgrader metadata against nbgrader's
    schema, unique grade ids), with the schema itself checked once per process."""

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        with _schema_checked_once():
            return super().preprocess(nb, resources)
