"""Safeguards of autograding against broken and hostile submissions (instructors only).

Used by ``grader/nbgrader_config.py`` (the two preprocessors) and ``grader/course.py`` (the
comparison that names tampering in the report):

- ``tampering(submitted, released)``: how a submitted notebook differs from the released one in
  its read-only and test cells (by grade id and nbgrader's checksum), in words;
- ``suspicious(submitted)``: answer code that reaches into the grading machinery (for a human);
- ``RestoreCells``: before grading, every cell of the released notebook that is missing from the
  submission is put back and every known cell gets its released nbgrader metadata and type back
  (nbgrader's own ``OverwriteCells``, which runs next, then restores the instructor's source of
  every locked cell, hidden tests included, from the gradebook);
- ``SafeExecute``: nbgrader's ``Execute`` that never credits a cell after the kernel died (each
  later code cell gets an error output, so it scores 0) and caps the output kept per cell;
- ``CompareResults``: after execution, judges each graded cell here, in the grading process:
  the cell only sent what the student's function returned; the expected values are computed
  from the reference ``solutions/`` and never reach the student's kernel.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

import nbformat
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat import NotebookNode
from nbformat.v4 import new_output
from nbgrader.api import Gradebook
from nbgrader.preprocessors import ClearHiddenTests, Execute, NbGraderPreprocessor
from nbgrader.utils import compute_checksum, is_grade, is_locked, is_solution
from traitlets import Integer, Unicode

from grader import checks, make_assignment

KERNEL_DIED = "KernelDied"
NOT_RUN = "NotRunKernelDied"
REJECTED = "ResultsRejected"
TRUNCATED = "[output truncated by the grader:"

# Answer code that names the grading machinery: not proof of cheating, worth a human look.
SUSPICIOUS = {
    r"\bso3_grading\b": "the grading module so3_grading",
    r"\bsys\.modules\b": "sys.modules",
    r"\bget_ipython\b|\bInteractiveShell\b": "the IPython shell (get_ipython)",
    r"\bsetprofile\b|\bsettrace\b": "the profiler or tracer (sys.setprofile/settrace)",
    r"\bCheckError\b|\b_guarded\b|\b_no_shortcuts\b|\b_Tripwire\b": "the grading helpers",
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
    r"\bdisplay\(|\bpublish_display_data\b|vnd\.so3-grading|\bIPython\b": (
        "sending outputs (IPython.display)"
    ),
    r"\bglobals\(\)|\bvars\(|__dict__|__code__|__globals__": "namespaces or code objects",
}


def _nbgrader(cell: NotebookNode) -> dict:
    return cell.get("metadata", {}).get("nbgrader", {})


def _grade_id(cell: NotebookNode) -> str | None:
    return _nbgrader(cell).get("grade_id")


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
    reference = {_grade_id(c): c for c in released.cells if _grade_id(c)}
    seen: dict[str, list[NotebookNode]] = {}
    for cell in submitted.cells:
        grade_id = _grade_id(cell)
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
            if any(bool(_nbgrader(cell).get(f)) != bool(_nbgrader(original).get(f)) for f in flags):
                found.append(f"{kind} {grade_id} had its nbgrader flags changed")
            if is_grade(original):
                points = _nbgrader(cell).get("points")
                try:
                    changed = float(points) != float(_nbgrader(original)["points"])
                except (TypeError, ValueError):
                    changed = True
                if changed:
                    found.append(
                        f"{kind} {grade_id} had its points changed to {points!r} "
                        f"(released: {_nbgrader(original)['points']:g})"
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
        name = _grade_id(cell) or f"cell {index + 1}"
        for pattern, what in SUSPICIOUS.items():
            if re.search(pattern, cell.get("source", "")):
                found.append(f"{name} mentions {what}")
    return found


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
        reference = {_grade_id(c): c for c in released_cells if _grade_id(c)}
        for cell in nb.cells:
            grade_id = _grade_id(cell)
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
        position = {_grade_id(c): i for i, c in enumerate(nb.cells) if _grade_id(c)}
        insert_at = 0
        for original in released_cells:
            grade_id = _grade_id(original)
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
    return [c for c in nb.cells if _grade_id(c) == grade_id][-1]


def _error(ename: str, evalue: str) -> NotebookNode:
    return new_output("error", ename=ename, evalue=evalue, traceback=[f"{ename}: {evalue}"])


def _size(msg: dict) -> int:
    content = msg.get("content", {})
    if msg.get("msg_type") == "stream":
        return len(content.get("text", ""))
    return sum(len(str(v)) for v in content.get("data", {}).values())


class SafeExecute(Execute):
    """nbgrader's Execute: a dead kernel never credits a later cell; output per cell is capped.

    When the kernel dies (``os._exit``, a segfault, the CPU limit) or does not respond to the
    interrupt of a cell timeout (student code that catches ``KeyboardInterrupt``), the cell that
    was running gets a ``KernelDied`` error output and every later code cell a
    ``NotRunKernelDied`` one, so
    all of them score 0 (nbgrader scores a test cell with no error output as passed, and a cell
    that never ran has none). Stream and display output beyond ``max_output_bytes`` per cell is
    dropped (one line says how much); error outputs are always kept, their text cut to the cap.
    """

    max_output_bytes = Integer(
        100_000, help="characters of stream/display output kept per cell"
    ).tag(config=True)

    def preprocess(self, nb, resources=None, km=None):
        self._died_in: str | None = None
        self._output_used: dict[int, int] = {}
        return super().preprocess(nb, resources, km)

    def preprocess_cell(self, cell, resources, index):
        name = _grade_id(cell) or f"cell {index + 1}"
        if self._died_in is not None:
            if cell.cell_type == "code":
                cell.outputs = [
                    _error(NOT_RUN, f"not run: the kernel ended in {self._died_in}; 0 points")
                ]
            return cell, self.resources
        try:
            return super().preprocess_cell(cell, resources, index)
        except DeadKernelError:
            self._died_in = name
            status = self._exit_status()
            cell.outputs.append(_error(KERNEL_DIED, f"the kernel died in this cell{status}"))
            self.log.error("kernel died in %s%s", name, status)
            return cell, self.resources
        except CellTimeoutError:  # the interrupt did not end the cell (e.g. it was caught)
            self._died_in = name
            what = "the kernel stopped responding in this cell (the interrupt did not end it)"
            cell.outputs.append(_error(KERNEL_DIED, what))
            self.log.error("kernel unresponsive in %s", name)
            return cell, self.resources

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
        return None


PASS_LINE = re.compile(r"^\w+: .+: all \d+ (inputs pass|verdicts right)\.$")
GRADER_ERRORS = (KERNEL_DIED, NOT_RUN, REJECTED, "CellTimeoutError")


def _without_student_text(message: str) -> str:
    """A CheckError message without the text of the student's own exception."""
    message = re.sub(r"raised (\w+):.*(?= \(\d+ of \d+ inputs fail\)\.)", r"raised \1", message)
    return re.sub(r"raised (\w+):.*(?=\.\nHint: )", r"raised \1", message, flags=re.S)


class FeedbackOutputs(NbGraderPreprocessor):
    """Feedback keeps only what the grader wrote: the pass lines and failure messages of the
    test cells, the grader's own errors, and the names of other exceptions.

    Everything a submission prints or displays, and the text and traceback of its exceptions,
    is dropped: it could quote the hidden tests (which run in the same kernel) or their
    expected values. The autograded notebook, for instructors, keeps every output.
    """

    def preprocess_cell(self, cell, resources, index):
        if cell.cell_type != "code":
            return cell, resources
        kept = []
        for output in cell.get("outputs", []):
            if output.output_type == "stream" and is_grade(cell) and output.name == "stdout":
                lines = [line for line in output.text.splitlines() if PASS_LINE.match(line)]
                if lines:
                    kept.append(new_output("stream", name="stdout", text="\n".join(lines) + "\n"))
            elif output.output_type == "error":
                ename, evalue = str(output.ename), str(output.evalue)
                if ename == "CheckError" and is_grade(cell):
                    evalue = _without_student_text(evalue)
                elif ename in GRADER_ERRORS:
                    pass
                elif ename == "NameError" and re.fullmatch(r"name '\w+' is not defined", evalue):
                    pass
                else:
                    evalue = "(details are not shown in the feedback)"
                kept.append(_error(ename, evalue))
        cell.outputs = kept
        return cell, resources


class ClearHiddenTestsOfTestCells(ClearHiddenTests):
    """nbgrader's ClearHiddenTests, on the test cells only: an answer that merely mentions the
    hidden-test delimiter cannot make the feedback fail."""

    def preprocess_cell(self, cell, resources, cell_index):
        if not is_grade(cell):
            return cell, resources
        return super().preprocess_cell(cell, resources, cell_index)


class CompareResults(NbGraderPreprocessor):
    """Judge each graded cell from what it sent, outside the student's kernel.

    A graded cell of the exercise calls the student's function on its inputs and sends the
    returned values as one output of type ``checks.RESULTS_MIME``. Here, in the grading
    process, the inputs are read from the cell's text as the gradebook holds it (the
    instructor's, whatever the submission did to it), the expected values are computed from
    them with the reference ``solutions/``, and the results are compared with the tolerances of
    ``make_assignment.py``. The cell's results output is replaced by the verdict: a pass line,
    or a ``CheckError`` output (so nbgrader scores it 0) with the message. A cell that already
    has an error output (the kernel died, the cell was interrupted) keeps it and scores 0;
    missing, duplicated or malformed results get a ``ResultsRejected`` error. Code in the
    kernel can therefore change what it sends, never how it is judged.
    """

    def preprocess(self, nb: NotebookNode, resources: dict) -> tuple[NotebookNode, dict]:
        info = resources["nbgrader"]
        tests = {test.grade_id: test for test in make_assignment.all_tests()}
        reference = make_assignment.reference_functions()
        with Gradebook(info["db_url"]) as gradebook:
            for cell in nb.cells:
                test = tests.get(_grade_id(cell)) if is_grade(cell) else None
                if test is None or cell.cell_type != "code":
                    continue
                source = gradebook.find_source_cell(
                    test.grade_id, info["notebook"], info["assignment"]
                ).source
                self._judge(cell, test, source, reference)
        return nb, resources

    def _judge(self, cell: NotebookNode, test, source: str, reference: dict) -> None:
        payloads = []
        kept = []
        for output in cell.get("outputs", []):
            data = output.get("data", {}) if output.output_type != "stream" else {}
            if checks.RESULTS_MIME in data:
                payloads.append(data[checks.RESULTS_MIME])
            else:
                kept.append(output)
        cell.outputs = kept
        if any(output.output_type == "error" for output in kept):
            return  # the cell failed in the kernel: 0 points, its own error says why
        try:
            message = test.judge(source, payloads, reference)
        except make_assignment.RejectedResultsError as problem:
            what = make_assignment.rejection(test, problem)
            self.log.warning("%s: %s", test.grade_id, what)
            cell.outputs.append(_error(REJECTED, what))
            return
        if message is None:
            cell.outputs.append(new_output("stream", name="stdout", text=test.pass_line() + "\n"))
        else:
            cell.outputs.append(_error("CheckError", message))
