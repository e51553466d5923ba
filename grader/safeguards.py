"""Safeguards of autograding against broken and hostile submissions (instructors only).

Used by ``grader/nbgrader_config.py`` (the preprocessors) and ``grader/course.py`` (the
comparison that names tampering in the report):

- ``tampering(submitted, released)``: how a submitted notebook differs from the released one in
  its read-only and test cells (by grade id and nbgrader's checksum), in words;
- ``suspicious(submitted)``: answer code that reaches into the grading machinery (for a human);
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
  from the reference ``solutions/`` and never reach the student's kernel;
- ``FeedbackOutputs``: the feedback keeps only what the grader recorded.

What grading found is recorded as data, per notebook (``record_path``): the verdict of each
graded cell and the faults of the run (kind, cell, text); the report, the feedback and the
CSV files read it.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import nbformat
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat import NotebookNode
from nbformat.v4 import new_output
from nbgrader.preprocessors import ClearHiddenTests, Execute, NbGraderPreprocessor
from nbgrader.utils import compute_checksum, is_grade, is_locked, is_solution
from traitlets import Integer, Unicode

from grader.catalogue import Assignment, verdict
from grader.kernel import grading
from grader.verdicts import Status, Verdict

KERNEL_DIED = "KernelDied"
NOT_RUN = "NotRunKernelDied"
RESULTS_REJECTED = "ResultsRejected"
TRUNCATED = "[output truncated by the grader:"
# The output by which the grader records its verdict in a graded cell (never the kernel's).
VERDICT_MIME = "application/vnd.course-grading.verdict+json"
GRADER_MIMES = (grading.RESULTS_MIME, grading.CHECK_MIME, VERDICT_MIME)

# Answer code that names the grading machinery: not proof of cheating, worth a human look.
SUSPICIOUS = {
    r"\bimport grading\b|\bfrom grading\b|\bgrading\.\w|[\"']grading[\"']": (
        "the grading module (grading.py)"
    ),
    r"\bsys\.modules\b": "sys.modules",
    r"\bget_ipython\b|\bInteractiveShell\b": "the IPython shell (get_ipython)",
    r"\bsetprofile\b|\bsettrace\b": "the profiler or tracer (sys.setprofile/settrace)",
    r"\bCheckError\b|\b_guarded\b|\b_no_shortcuts\b|\b_Tripwire\b|\bINPUTS_FILE\b|"
    r"grading-inputs": "the grading helpers",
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
    r"\bdisplay\(|\bpublish_display_data\b|vnd\.course-grading|\bIPython\b": (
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


# -- what grading found, as data --------------------------------------------------------------


def record_path(directory: str | Path, assignment: str, student: str, notebook: str) -> Path:
    """Where the grading record of one submitted notebook is written (JSON)."""
    return Path(directory) / assignment / student / f"{notebook}.json"


def read_record(path: Path) -> dict | None:
    """A grading record (see record_path), or None if there is none."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def record_of_resources(directory: str | Path, resources: dict) -> dict | None:
    """The grading record of the notebook nbgrader is processing (its ``resources``), or None."""
    info = resources.get("nbgrader", {})
    return read_record(
        record_path(
            directory, info.get("assignment", ""), info.get("student", ""), info.get("notebook", "")
        )
    )


def _record(resources: dict) -> dict:
    """The grading record of the notebook being graded, kept in nbconvert's resources."""
    return resources.setdefault("grading_record", {"cells": {}, "faults": [], "grader_outputs": []})


def _fault(resources: dict, kind: str, index: int, cell: str, text: str) -> None:
    _record(resources)["faults"].append({"kind": kind, "index": index, "cell": cell, "text": text})


def _grader_error(resources: dict, index: int, ename: str, evalue: str) -> NotebookNode:
    """An error output written by the grader, remembered as such (the feedback keeps it)."""
    _record(resources)["grader_outputs"].append([index, ename, evalue])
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
        name = _grade_id(cell) or f"cell {index + 1}"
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
    cell's results output is replaced by the verdict: a ``VERDICT_MIME`` output (data) and a
    pass line, or a ``CheckError`` output (so nbgrader scores it 0) with the message. A cell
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
            test = assignment.test(_grade_id(cell)) if is_grade(cell) else None
            if test is None:  # no output of the kernel may pass for the grader's verdict
                cell.outputs = [o for o in cell.get("outputs", []) if not _is_verdict(o)]
                continue
            self._judge(assignment, test, cell, index, resources)
        folder = Path(resources.get("metadata", {}).get("path") or ".")
        (folder / grading.INPUTS_FILE).unlink(missing_ok=True)
        record["faults"].sort(key=lambda fault: fault["index"])
        info = resources["nbgrader"]
        if self.record_directory:
            path = record_path(
                self.record_directory, info["assignment"], info["student"], info["notebook"]
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(record, indent=1) + "\n")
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
        _record(resources)["cells"][test.grade_id] = found.to_dict()
        data = {VERDICT_MIME: found.to_dict(), "text/plain": ""}
        cell.outputs.append(new_output("display_data", data=data))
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


def _is_verdict(output: NotebookNode) -> bool:
    return VERDICT_MIME in output.get("data", {})


def _pass_output(found: dict) -> NotebookNode:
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
        record = record_of_resources(self.record_directory, resources) or {
            "cells": {},
            "grader_outputs": [],
        }
        self._verdicts = {
            grade_id: Verdict.from_dict(v) for grade_id, v in record.get("cells", {}).items()
        }
        self._grader_outputs = {tuple(x) for x in record.get("grader_outputs", [])}
        return super().preprocess(nb, resources)

    def preprocess_cell(self, cell, resources, index):
        if cell.cell_type != "code":
            return cell, resources
        found = self._verdicts.get(_grade_id(cell)) if is_grade(cell) else None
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
