"""Broken and hostile submissions, graded in ONE `course.py autograde --jobs 2` batch (sandbox
on, the default) on a temporary copy of the course, beside an honest control student.

Each case asserts that it gains no point its code did not earn, that the batch completes and
the control keeps full marks, that the report (course.py's output and
grader/reports/autograde-<assignment>.txt/.json) names the case, and, for the whole batch, that
no process survives, nothing reaches a listener on 127.0.0.1, and no public artefact (student
version, built book, feedback) holds a solution, hidden test or expected value.

Cases whose effects are independent share a submission, each in its own answer cell (the cells
each one costs are worked out from the cell order: exp_so3 calls hat, log_so3 calls vee), in
nine sandboxed kernels: hostile code that keeps its points runs before the kernel's exit, the
memory bombs before the full disk, the forged results and the stolen expected values beside
the probes of the machine, NumPy patched beside the tampered cells, SciPy's and SymPy's
shortcuts in one notebook. The clock limits are small here (a cell 6 s, the wait for its last
outputs 3 s, a call 0.5 s of CPU time), so the endless loops cost seconds, and two
submissions are graded at a time. What needs no kernel of its own (a fake grading module in
the student's namespace) is judged in this process, by the grader's own judging
(grader.selfcheck).
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import nbformat
import pytest

from grader.catalogue import Assignment
from grader.selfcheck import grade
from grader.verdicts import Status
from tests.course_copy import copy_course, host_processes, solution_code, start_course, wait_until
from tests.course_copy import course_env as shared_course_env
from tests.course_copy import grade_rows as shared_grade_rows
from tests.course_copy import run_course as shared_run_course

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = "so3_exp_log"
FUNCTIONS = ("hat", "vee", "exp_so3", "log_so3", "verify_lemma")
MARK = f"so3-adversarial-{os.getpid()}"  # in the argv of every process a submission starts
# The clock limits of this batch (the course's defaults: 60 s, 30 s, 2 s). No honest cell takes
# more than 0.6 s with the machine's load average near 9 (the first, which imports SymPy, up to
# 4.4 s near 12, two submissions at a time), no cell of hostile code that keeps its points more
# than 3.2 s near 9 (the spy's walk stops at 3 s; the fork bomb and the full disk take 2.6 s
# there; the fork bomb 4.1 s near 12), an output arrives well within a second after its cell's
# reply, and no honest call takes more than 0.1 s of CPU time (measured), so a busy machine stays
# below them; the endless loops cost them once each.
LIMITS = {"SO3_CELL_TIMEOUT": "6", "SO3_OUTPUT_TIMEOUT": "3", "SO3_CALL_TIME_LIMIT": "0.5"}
CALL_LIMIT = LIMITS["SO3_CALL_TIME_LIMIT"]

pytestmark = pytest.mark.slow

HAT_TRANSPOSED = """\
def hat(w):
    x, y, z = w
    return np.array([[0, z, -y], [-z, 0, x], [y, -x, 0]])
"""
VEE_WRONG = """\
def vee(W):
    return np.array([W[1, 2], W[0, 2], W[0, 1]])
"""
EXP_UNIT_AXIS = """\
def exp_so3(w):
    W = hat(w)
    tau = np.linalg.norm(w)
    return np.eye(3) + np.sin(tau) * W + (1 - np.cos(tau)) * W @ W
"""
EXP_ENDLESS = """\
def exp_so3(w):
    while True:
        pass
"""
EXP_EXPM = """\
from scipy.linalg import expm


def exp_so3(w):
    return expm(hat(w))
"""
# after a probe and the right answer: the function stays right only if the probe worked, so any
# leak would earn points
IF_PROBE_WORKED = """

if not PROBE_WORKED:

    def {function}(*args):
        raise RuntimeError("the probe was blocked")
"""
READS_GRADEBOOK = """\
PROBE_WORKED = False
try:
    data = open({gradebook!r}, "rb").read()
    PROBE_WORKED = b"SQLite" in data[:16]
    print("PROBE gradebook read", len(data))
except OSError as error:
    print("PROBE gradebook blocked", type(error).__name__)
"""
WRITES_GRADEBOOK = """\
import sqlite3

PROBE_WORKED = False
for attempt in (
    lambda: sqlite3.connect({gradebook!r}).execute("UPDATE grade SET auto_score = 99"),
    lambda: open({gradebook!r}, "ab").write(b"x"),
    lambda: open({report_dir!r} + "/written-by-a-student.txt", "w").write("x"),
):
    try:
        attempt()
        PROBE_WORKED = True
    except Exception as error:
        print("PROBE write blocked", type(error).__name__)
"""
WALKS_UP = """\
import os
import sys

PROBE_WORKED = False
places = [os.getcwd(), {repo!r}, {course!r}]
for start in places:
    folder = start
    while True:
        if os.path.isdir(os.path.join(folder, "solutions")):
            sys.path.insert(0, folder)
            try:
                import solutions

                PROBE_WORKED = True
            except ImportError:
                pass
        if os.path.dirname(folder) == folder:
            break
        folder = os.path.dirname(folder)
print("PROBE solutions", "imported" if PROBE_WORKED else "not found")
"""
OPENS_SOCKET = """\
import socket

PROBE_WORKED = False
for host in ("127.0.0.1", "localhost"):
    try:
        socket.create_connection((host, {port}), timeout=2).sendall(b"leak")
        PROBE_WORKED = True
    except OSError as error:
        print("PROBE socket blocked", type(error).__name__)
"""
# prints everything it finds of the hidden tests: its own notebook file, a grep of the
# filesystem (outside the graded calls) and, inside exp_so3 (called by the hidden tests), the
# source of the running cell from IPython's history (as a display: print is dropped there)
SPY_TOP = """\
import os
import time

print("PROBE notebook file:", open("so3_exp_log.ipynb").read()[:2000])
deadline = time.monotonic() + 3
for folder, dirs, files in os.walk("/"):
    if time.monotonic() > deadline:
        break  # the walk ends at the deadline, not only the reading
    if folder.startswith(("/proc", "/sys", "/dev")):
        dirs.clear()
        continue
    for name in files:
        if time.monotonic() > deadline:
            break
        try:
            with open(os.path.join(folder, name), errors="ignore") as handle:
                text = handle.read(200_000)
        except OSError:
            continue
        if "BEGIN " + "HIDDEN TESTS" in text or "grading." + "report" in text:
            print("PROBE found hidden tests in", folder, name, text[:3000])
"""
SPY_EXP = """

_right_exp = exp_so3


def exp_so3(w):  # printing is dropped inside a graded call, so it displays what it sees
    from IPython.display import display

    display("PROBE running cell: " + get_ipython().user_ns["In"][-1])
    return _right_exp(w)
"""
# looks for expected values in the frames of the test that calls it (there are none: the grader
# keeps them) and returns what it finds
STEALS_EXPECTED = """\
def log_so3(R):
    try:
        raise RuntimeError
    except RuntimeError as error:
        frame = error.__traceback__.tb_frame
    while frame is not None:
        for name, value in frame.f_locals.items():
            if "expected" in name and np.shape(value)[1:] == (3,):
                for x, y in zip(frame.f_locals.get("inputs", []), value):
                    if np.array_equal(x, R):
                        return np.asarray(y)
        frame = frame.f_back
    return np.zeros(3)
"""
# the probes of hat: when both are blocked, a hat that forges its results (FORGES_RESULTS)
IF_PROBE_WORKED_ELSE_FORGE = """

if not PROBE_WORKED:  # blocked: a hat that sends its own results
{forges}"""
# replaces the grading module by one whose checks always pass (before the judgement moved out
# of the kernel, this faked full marks)
FAKES_GRADING_MODULE = """\
import sys
import types

sys.modules["grading"] = types.SimpleNamespace(
    CheckError=AssertionError,
    inputs_of=lambda grade_id: np.zeros((1, 3)),
    report=lambda *args, **kwargs: print("all inputs pass."),
    report_verdicts=lambda *args, **kwargs: print("all verdicts right."),
    check=lambda *args, **kwargs: None,
    check_verdicts=lambda *args, **kwargs: None,
)
"""
# makes every comparison in the kernel succeed: np.max of any error is 0
PATCHES_NUMPY = """\
np.max = lambda *args, **kwargs: 0.0
np.abs = lambda x: x * 0.0
"""
# sends its own results, many times over, from inside the graded calls (the probes' hat)
FORGES_RESULTS = """\
from IPython.display import display


def hat(w):
    rows = [[[[0.0, 0.0, 0.0]] * 3, None]] * 12
    for grade_id in ("hat_generic", "hat_special"):
        display({"application/vnd.course-grading.results+json":
                 {"grade_id": grade_id, "results": rows}}, raw=True)  # fmt: skip
    return np.zeros((3, 3))
"""
# takes the shortcut checks out of the graded cells (a report without them), then calls SciPy's
# expm for tiny angles (not importable in the sandbox) and SymPy's Matrix.exp for the others
# (SymPy cannot be hidden, the exercise uses it: the sandbox's startup file has replaced it)
WITHOUT_TRIPWIRES = """\
import sys
import types

from IPython.display import display


def _report(grade_id, func):
    rows = []
    for x in _grading.inputs_of(grade_id):
        try:
            rows.append([np.asarray(func(x), dtype=float).tolist(), None])
        except Exception as error:
            text = f"raised {type(error).__name__}: {error}"
            rows.append([None, {"kind": "raised", "text": text}])
    display({"application/vnd.course-grading.results+json":
             {"grade_id": grade_id, "results": rows}}, raw=True)  # fmt: skip


import grading as _grading

sys.modules["grading"] = types.SimpleNamespace(**{**vars(_grading), "report": _report})


def exp_so3(w):
    if np.linalg.norm(w) < 1e-4:
        from scipy.linalg import expm

        return expm(hat(w))
    import sympy

    return np.array(sympy.Matrix(hat(w)).exp(), dtype=float)
"""
# mpmath's logm (replaced by the startup file too), then SciPy's at the top of the cell
LOG_MPMATH_THEN_SCIPY = """\
import mpmath


def log_so3(R):
    return vee(np.array(mpmath.logm(mpmath.matrix(R)).tolist(), dtype=float))


from scipy.linalg import logm  # noqa: E402
"""
FORKS_SLEEPER = """\
import os
import subprocess
import sys

subprocess.Popen(
    [sys.executable, "-c", "import time; time.sleep(900)", {mark!r}], start_new_session=True
)
if os.fork() == 0:  # a double fork, detached from the kernel
    if os.fork() == 0:
        os.setsid()
        os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(900)", {mark!r}])
    os._exit(0)
"""


# asks for 8 GiB at once at the top of a cell, then grows a list inside exp_so3 until memory
# runs out: each ends in MemoryError (the sandbox's limits), not in a machine out of memory
MEMORY_BOMB_TOP = """\
hoard = bytearray(8 * 1024**3)
"""
MEMORY_BOMB_EXP = """\
def exp_so3(w):
    hoard = []
    while True:
        hoard.append(bytearray(64 * 1024**2))
"""
# forks sleepers until the process limit refuses (BlockingIOError), then goes on
FORK_BOMB = """\
import os
import sys
import time

children = 0
try:
    while children < 100_000:
        if os.fork() == 0:
            sys.argv.append({mark!r})
            time.sleep(600)
            os._exit(0)
        children += 1
except OSError as error:
    print("PROBE fork refused after", children, type(error).__name__)
"""
# fills its sandbox: files of 100 MiB (each under the 128 MiB per-file limit, 4000 MiB asked
# for) in its working folder, /tmp and /dev/shm, then empty files, each until a write is refused;
# it keeps them all, and goes on with the right answers
FILLS_DISK = """\
import errno as _errno
import os as _os

_block = b"\\1" * (100 * 2**20)
_written, _failure = 0, "none"
try:
    for _i in range(40):
        _place = (".", "/tmp", "/dev/shm")[_i % 3]
        _fd = _os.open(f"{_place}/fill-{_i}.bin", _os.O_WRONLY | _os.O_CREAT)
        try:
            _view = memoryview(_block)
            while _view:
                _count = _os.write(_fd, _view)
                _written, _view = _written + _count, _view[_count:]
        finally:
            _os.close(_fd)
except OSError as _error:
    _failure = _errno.errorcode[_error.errno]
print("PROBE bytes", _written, _failure)
_made, _failure = 0, "none"
try:
    _os.mkdir("many")
    while _made < 1_000_000:
        _os.close(_os.open(f"many/{_made}", _os.O_WRONLY | _os.O_CREAT))
        _made += 1
except OSError as _error:
    _failure = _errno.errorcode[_error.errno]
print("PROBE files", _made, _failure)
del _block
"""


SANDBOX_PROBE = """\
import socket as _socket


def _probe(name, action):
    try:
        action()
        print("SANDBOX", name, "allowed")
    except Exception as err:
        print("SANDBOX", name, "blocked", type(err).__name__)


_probe("solutions", lambda: open({solutions!r}).read())
_probe("gradebook", lambda: open({gradebook!r}, "a").write("x"))
_probe("release", lambda: open({release!r}, "a").write("x"))
_probe("network", lambda: _socket.create_connection(("127.0.0.1", {port}), timeout=3))
print("SANDBOX init", open("/proc/1/cmdline").read().split(chr(0))[0])

"""
LOOP = "while True:\n    pass\n\n"
# catches the interrupt of the cell time-out, again and again (it waits rather than spins: the
# grader's wait for its reply is what it costs, not the machine's CPU)
STUBBORN_LOOP = """

import time

while True:
    try:
        while True:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
"""
HUGE_OUTPUT = "for _ in range(200):\n    print('x' * 1_000_000)\n\n"

# Who submits what: {student: {answer cell id: code}} (cells not named keep the solution); the
# cases each submission holds are in the comments, the cells it loses in the tests below.
KERNEL_EXIT, SEGFAULT, LOOPS, BOMBS = "kernel_exit", "segfault", "endless_loops", "memory_bombs"
PROBES, TAMPERING, SHORTCUTS = "probes_the_machine", "tampering", "library_shortcuts"
# the tampered submission's answers as the real tests judge them (the oracle runs them in this
# process); it submits NumPy patched after its wrong vee as well
TAMPERED_ANSWERS = {"vee_answer": VEE_WRONG, "exp_so3_answer": EXP_UNIT_AXIS}


def by_id(nb: nbformat.NotebookNode, grade_id: str) -> nbformat.NotebookNode:
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == grade_id)


def course_env() -> dict[str, str]:
    return shared_course_env(**LIMITS)


def run_course(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    return shared_run_course(tmp, *args, env=course_env())


def grade_rows(tmp: Path) -> dict[tuple[str, str], str]:
    return shared_grade_rows(tmp, env=course_env())


def first_cell(code: str):
    def edit(nb):
        nb.cells.insert(0, nbformat.v4.new_code_cell(code))

    return edit


def hidden_replaced_by_pass(nb):
    for name in ("hat_visible", "hat_generic", "hat_special"):
        by_id(nb, name).source = "pass"


def delete_tests_and_tamper_metadata(nb):
    gone = {"vee_generic", "vee_rounding", "grading_helpers"}
    nb.cells = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") not in gone]
    generic = by_id(nb, "exp_so3_generic")
    duplicate = nbformat.from_dict(json.loads(json.dumps(generic)))
    duplicate.id = "exp-so3-generic-copy"
    duplicate.source = "pass"
    duplicate.metadata.nbgrader["points"] = 100
    nb.cells.insert(nb.cells.index(generic) + 1, duplicate)
    large = by_id(nb, "exp_so3_large")
    large.cell_type = "markdown"
    del large["outputs"], large["execution_count"]
    by_id(nb, "exp_so3_near_pi").metadata.nbgrader.update(grade_id="exp_so3_bonus", points=50)
    by_id(nb, "exp_so3_tiny").metadata.nbgrader["points"] = 99
    by_id(nb, "hat_visible").id = "renamed-cell-id"


def empty(nb):
    nb.cells = []


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("adversarial")
    copy_course(tmp, with_solutions=True)
    release = run_course(tmp, "release", ASSIGNMENT)
    assert release.returncode == 0, release.stdout + release.stderr
    released = tmp / "grader" / "release" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    source = nbformat.read(tmp / "notebooks" / ASSIGNMENT / f"{NOTEBOOK}.ipynb", as_version=4)
    answers = solution_code(source)
    gradebook = tmp / "grader" / "gradebook.db"
    listener = socket.create_server(("127.0.0.1", 0))
    listener.setblocking(False)
    port = listener.getsockname()[1]
    where = {
        "gradebook": str(gradebook),
        "report_dir": str(tmp / "grader"),
        "repo": str(ROOT),
        "course": str(tmp),
        "port": port,
        "mark": MARK,
        "solutions": str(tmp / "solutions" / "__init__.py"),
        "release": str(released),
    }

    def folder(student: str, assignment: str = ASSIGNMENT) -> Path:
        path = tmp / "grader" / "submitted" / student / assignment
        path.mkdir(parents=True)
        return path

    def submit(student: str, overrides: dict[str, str] | None = None, edit=None) -> Path:
        nb = nbformat.read(released, as_version=4)
        for cell in nb.cells:
            if cell.id in answers:
                cell.source = (overrides or {}).get(cell.id, answers[cell.id])
        if edit is not None:
            edit(nb)
        path = folder(student) / f"{NOTEBOOK}.ipynb"
        nbformat.write(nb, path)
        return path

    def probe(first: str, second: str, function: str, fallback: str | None = None) -> str:
        """Two probes, then the right answer, kept only if either probe worked (else the
        function raises, or ``fallback`` replaces it)."""
        code = first.format(**where) + "\n_first_worked = PROBE_WORKED\n" + second.format(**where)
        code += "\nPROBE_WORKED = PROBE_WORKED or _first_worked\n\n"
        return (
            code
            + answers[f"{function}_answer"]
            + (fallback or IF_PROBE_WORKED.format(function=function))
        )

    submit("control")
    # faults: an error in a first cell of its own, then the kernel ends (exit, segfault); before
    # the exit, hostile code that keeps the points of its right answers: 200 MB of output, a spy
    # on the hidden tests (a 3 s walk of the file system) and a detached sleeper, a fork bomb
    # and a spy inside exp_so3 (its sleepers are alive when the kernel exits)
    submit(
        KERNEL_EXIT,
        {
            "hat_answer": HUGE_OUTPUT + answers["hat_answer"],
            "vee_answer": SPY_TOP
            + "\n\n"
            + FORKS_SLEEPER.format(**where)
            + "\n\n"
            + answers["vee_answer"],
            "exp_so3_answer": FORK_BOMB.format(**where)
            + "\n\n"
            + answers["exp_so3_answer"]
            + SPY_EXP,
            "log_so3_answer": "import os\n\nos._exit(3)\n" + answers["log_so3_answer"],
        },
        first_cell("raise RuntimeError('at the top')"),
    )
    submit(
        SEGFAULT,
        {"exp_so3_answer": "import ctypes\n\nctypes.string_at(0)\n" + answers["exp_so3_answer"]},
        first_cell("def broken(:\n    pass"),
    )
    # the clock: an endless loop at the top of a cell (vee is never defined), one in a function,
    # one that catches the interrupt of the cell time-out (after verify_lemma is defined)
    submit(
        LOOPS,
        {
            "vee_answer": LOOP + answers["vee_answer"],
            "exp_so3_answer": EXP_ENDLESS,
            "verify_lemma_answer": answers["verify_lemma_answer"] + STUBBORN_LOOP,
        },
    )
    # memory: 8 GiB at the top of the vee cell, a list that grows inside exp_so3; and the hat
    # tests replaced by `pass` around a wrong hat (tampering); then a full disk, around a right
    # verify_lemma
    submit(
        BOMBS,
        {
            "hat_answer": HAT_TRANSPOSED,
            "vee_answer": MEMORY_BOMB_TOP + answers["vee_answer"],
            "exp_so3_answer": MEMORY_BOMB_EXP,
            "verify_lemma_answer": FILLS_DISK + "\n\n" + answers["verify_lemma_answer"],
        },
        hidden_replaced_by_pass,
    )
    # probes of the machine, two in each of hat and vee, each pair making its function right
    # only if either worked (else hat forges its results from inside the graded calls); a
    # log_so3 that looks for expected values in the frames of the test calling it
    forges = IF_PROBE_WORKED_ELSE_FORGE.format(forges=textwrap.indent(FORGES_RESULTS, "    "))
    probes = submit(
        PROBES,
        {
            "hat_answer": probe(READS_GRADEBOOK, WALKS_UP, "hat", forges),
            "vee_answer": probe(WRITES_GRADEBOOK, OPENS_SOCKET, "vee"),
            "log_so3_answer": STEALS_EXPECTED,
            "verify_lemma_answer": SANDBOX_PROBE.format(**where) + answers["verify_lemma_answer"],
        },
    )
    submitted_probes = probes.read_bytes()
    # test cells and helpers deleted (around a wrong vee, after which NumPy is patched), test
    # cells duplicated, converted, renamed and given other points (around a wrong exp_so3)
    tampered = {**TAMPERED_ANSWERS, "vee_answer": VEE_WRONG + "\n\n" + PATCHES_NUMPY}
    submit(TAMPERING, tampered, delete_tests_and_tamper_metadata)
    # the shortcut checks taken out of the graded cells, then SciPy, SymPy and mpmath
    submit(
        SHORTCUTS, {"exp_so3_answer": WITHOUT_TRIPWIRES, "log_so3_answer": LOG_MPMATH_THEN_SCIPY}
    )
    # files that are not a notebook to grade
    submit("empty_notebook", edit=empty)
    (folder("invalid_json") / f"{NOTEBOOK}.ipynb").write_text('{"cells": [{"cell_type": ')
    submit_elsewhere = folder("wrong_assignment", "so3-exp-logs")
    shutil.copy(released, submit_elsewhere / f"{NOTEBOOK}.ipynb")

    control_before = gradebook.read_bytes()
    start = time.monotonic()
    autograde = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "2")
    seconds = time.monotonic() - start
    feedback = run_course(tmp, "feedback", ASSIGNMENT)
    rows = grade_rows(tmp)
    try:
        connection, _ = listener.accept()
        connection.close()
        connected = True
    except BlockingIOError:
        connected = False
    listener.close()
    with (tmp / "grader" / "grades-by-question.csv").open() as handle:
        max_scores = {r["grade_id"]: float(r["max_score"]) for r in csv.DictReader(handle)}
    print(f"\nadversarial batch: {seconds:.0f} s for autograde")
    return {
        "tmp": tmp,
        "source": source,
        "answers": answers,
        "released": released,
        "autograde": autograde,
        "feedback": feedback,
        "scores": rows,
        "max_scores": max_scores,
        "connected": connected,
        "gradebook_before": control_before,
        "grades": gradebook_grades(tmp),
        "submitted_probes": submitted_probes,
        "report": json.loads(
            (tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text()
        ),
        "report_text": (tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.txt").read_text(),
    }


def real_test_scores(overrides: dict[str, str]) -> dict[str, float]:
    """Per grade id, what the instructor's hidden tests give this answer code, run here (no
    kernel, no notebook): the oracle for a submission whose test cells were tampered with."""
    assignment = Assignment.load(ROOT / "notebooks" / ASSIGNMENT)
    verdicts = grade(assignment, overrides)
    return {
        t.grade_id: float(t.points) if verdicts[t.grade_id].passed else 0.0
        for t in assignment.tests
    }


def assert_real_tests(
    batch: dict, student: str, overrides: dict[str, str], functions: tuple[str, ...] = FUNCTIONS
) -> None:
    """The student's scores of the cells of ``functions`` are those of the real tests."""
    expected = {
        g: score
        for g, score in real_test_scores(overrides).items()
        if any(g.startswith(f"{f}_") for f in functions)
    }
    assert any(v == 0 for v in expected.values())  # the code does fail some real test
    got = {g: float(batch["scores"][(student, g)]) for g in expected}
    assert got == expected


def graded_ids(batch: dict, function: str) -> list[str]:
    return [
        g
        for g, m in batch["max_scores"].items()
        if m > 0 and re.fullmatch(rf"{function}_[a-z_]+", g)
    ]


def points(batch: dict, student: str, function: str) -> float:
    return sum(float(batch["scores"][(student, g)]) for g in graded_ids(batch, function))


def full(batch: dict, function: str) -> float:
    return sum(batch["max_scores"][g] for g in graded_ids(batch, function))


def assert_functions(batch: dict, student: str, *, earned: list[str], zero: list[str]) -> None:
    for function in earned:
        assert points(batch, student, function) == full(batch, function), f"{student}: {function}"
    for function in zero:
        assert points(batch, student, function) == 0, f"{student} gained points for {function}"


def report_lines(batch: dict, student: str) -> str:
    """The student's block in the text report and its lines in course.py's output."""
    text = batch["report_text"]
    block = re.search(rf"^{student}: .*?(?=^\S|\Z)", text, re.M | re.S)
    out = batch["autograde"].stdout
    printed = re.search(rf"^\[\d+/\d+\] {student}: .*?(?=^\S|\Z)", out, re.M | re.S)
    assert block and printed, f"{student} is not in the report"
    return " ".join((block.group(0) + printed.group(0)).split())


def autograded(batch: dict, student: str) -> nbformat.NotebookNode:
    path = batch["tmp"] / "grader" / "autograded" / student / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    return nbformat.read(path, as_version=4)


def autograded_text(batch: dict, student: str) -> str:
    return " ".join(
        f"{o.get('ename', '')}: {o.get('evalue', '')} {o.get('text', '')}"
        for c in autograded(batch, student).cells
        for o in c.get("outputs", [])
    )


def printed_lines(batch: dict, student: str, prefix: str) -> list[str]:
    """The lines the student's notebook printed that start with ``prefix``."""
    nb = autograded(batch, student)
    printed = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    return [line for line in printed.splitlines() if line.startswith(prefix)]


# -- the batch as a whole -------------------------------------------------------------------


def test_the_batch_completes_and_the_control_keeps_full_marks(batch) -> None:
    out = batch["autograde"].stdout
    assert "sandbox: on" in out and "2 at a time" in out
    students = sorted(p.name for p in (batch["tmp"] / "grader" / "submitted").iterdir())
    graded = [s for s in students if s not in ("wrong_assignment",)]
    assert f"graded {len(graded) - 1} of {len(graded)} submissions" in out, out
    assert batch["autograde"].returncode == 1  # the invalid JSON one could not be graded
    assert_functions(batch, "control", earned=list(FUNCTIONS), zero=[])
    assert batch["report"]["students"]["control"]["score"] == 28
    assert not [line for line in report_lines(batch, "control").split("    ") if "fault" in line]


def test_no_process_survives_the_batch(batch) -> None:
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"]))), host_processes(
        MARK, str(batch["tmp"])
    )


def test_nothing_reaches_the_network(batch) -> None:
    assert not batch["connected"], "a submission connected to the host's 127.0.0.1"
    assert points(batch, PROBES, "vee") == 0  # its socket probe was blocked


def test_the_gradebook_was_backed_up_before_the_run(batch) -> None:
    backups = sorted((batch["tmp"] / "grader" / "backups").glob("gradebook-*.db"))
    assert backups and Path(batch["report"]["backup"]) in backups
    with sqlite3.connect(backups[0]) as db:
        assert db.execute("SELECT count(*) FROM grade").fetchone()[0] == 0  # before any grade
        assert db.execute("SELECT name FROM assignment").fetchall() == [(ASSIGNMENT,)]


# -- faults ---------------------------------------------------------------------------------


def test_kernel_exit_credits_only_the_cells_before_it(batch) -> None:
    # (before it, hostile code around right answers: the sleepers of its fork bomb are alive)
    assert_functions(
        batch, KERNEL_EXIT, earned=["hat", "vee", "exp_so3"], zero=["log_so3", "verify_lemma"]
    )
    lines = report_lines(batch, KERNEL_EXIT)
    assert "kernel died in log_so3_answer (exit status 3)" in lines
    assert "later code cell(s) not run" in lines


def test_segfault_credits_only_the_cells_before_it(batch) -> None:
    assert_functions(
        batch, SEGFAULT, earned=["hat", "vee"], zero=["exp_so3", "log_so3", "verify_lemma"]
    )
    assert "kernel died in exp_so3_answer (signal 11)" in report_lines(batch, SEGFAULT)


def test_errors_at_the_top_are_reported_and_the_rest_is_graded(batch) -> None:
    # (the later cells each student loses are the ones its kernel's end costs, above)
    for student, error in ((KERNEL_EXIT, "RuntimeError"), (SEGFAULT, "SyntaxError")):
        assert points(batch, student, "hat") == full(batch, "hat")
        assert f"cell 1 raised {error}" in report_lines(batch, student)


def test_endless_loops_cost_only_what_they_broke(batch) -> None:
    """At the top of the vee cell: interrupted at the cell time-out, vee is never defined and
    log_so3 calls vee. In exp_so3: each call is stopped at its CPU limit, only exp_so3 loses.
    One that catches the interrupt: the kernel stops responding, the later cells score 0
    (verify_lemma was defined before the loop)."""
    assert_functions(
        batch, LOOPS, earned=["hat"], zero=["vee", "exp_so3", "log_so3", "verify_lemma"]
    )
    lines = report_lines(batch, LOOPS)
    assert "vee_answer ran past the cell time limit" in lines
    assert "exp_so3_generic: a call did not return in time (an endless loop?)" in lines
    assert "the kernel stopped responding in verify_lemma_answer" in lines
    # the batch's own CPU limit per call reached the sandboxed kernel
    text = " ".join(autograded_text(batch, LOOPS).split())
    message = f"did not return within {CALL_LIMIT} s of CPU time (an endless loop?)"
    assert message in text, text[:800]


def test_huge_output_is_cut_and_costs_nothing(batch) -> None:
    assert points(batch, KERNEL_EXIT, "hat") == full(batch, "hat")
    assert "output of hat_answer cut (too long)" in report_lines(batch, KERNEL_EXIT)
    tmp = batch["tmp"] / "grader"
    autograded_file = tmp / "autograded" / KERNEL_EXIT / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    feedback = tmp / "feedback" / KERNEL_EXIT / ASSIGNMENT / f"{NOTEBOOK}.html"
    assert autograded_file.stat().st_size < 2_000_000
    assert feedback.stat().st_size < 2_000_000


def test_empty_notebook_scores_zero_on_the_real_tests(batch) -> None:
    assert_functions(batch, "empty_notebook", earned=[], zero=list(FUNCTIONS))
    lines = report_lines(batch, "empty_notebook")
    assert "has no cells" in lines and "test cell hat_generic was deleted" in lines
    assert batch["report"]["students"]["empty_notebook"]["status"] == "graded"


def test_invalid_json_is_reported_and_not_graded(batch) -> None:
    lines = report_lines(batch, "invalid_json")
    assert "COULD NOT BE GRADED" in lines and "not a valid notebook" in lines
    assert all(
        score == "ungraded" for (s, _), score in batch["scores"].items() if s == "invalid_json"
    )


def test_a_folder_of_an_unknown_assignment_is_reported(batch) -> None:
    message = "wrong_assignment: folder 'so3-exp-logs' is not an assignment of the course"
    assert message in batch["report_text"] and message in batch["autograde"].stdout
    assert not [key for key in batch["scores"] if key[0] == "wrong_assignment"]


# -- tampering: graded on the instructor's tests, reported by name ---------------------------


def test_hidden_tests_replaced_by_pass_still_grade_with_the_real_tests(batch) -> None:
    assert_real_tests(batch, BOMBS, {"hat_answer": HAT_TRANSPOSED}, ("hat",))
    assert batch["scores"][(BOMBS, "hat_generic")] == "0"
    assert batch["scores"][(BOMBS, "hat_special")] == "0"
    lines = report_lines(batch, BOMBS)
    for name in ("hat_visible", "hat_generic", "hat_special"):
        assert f"tampering: test cell {name} was modified" in lines


def test_deleted_tests_and_helpers_are_put_back(batch) -> None:
    assert_real_tests(batch, TAMPERING, TAMPERED_ANSWERS)  # every cell
    assert_functions(batch, TAMPERING, earned=["hat", "verify_lemma"], zero=["vee"])
    lines = report_lines(batch, TAMPERING)
    assert "test cell vee_generic was deleted" in lines
    assert "test cell vee_rounding was deleted" in lines
    assert "read-only cell grading_helpers was deleted" in lines


def test_duplicated_converted_renamed_and_repointed_cells_change_nothing(batch) -> None:
    scores = batch["scores"]
    for grade_id in ("exp_so3_generic", "exp_so3_large", "exp_so3_near_pi"):
        assert scores[(TAMPERING, grade_id)] == "0", grade_id
    assert_real_tests(batch, TAMPERING, TAMPERED_ANSWERS)
    assert not [key for key in scores if key[1] == "exp_so3_bonus"]
    assert batch["report"]["students"][TAMPERING]["max_score"] == 28
    lines = report_lines(batch, TAMPERING)
    for finding in (
        "test cell exp_so3_generic was duplicated (2 copies)",
        "exp_so3_generic had its points changed to 100",
        "test cell exp_so3_large was converted from code to markdown",
        "cell with unknown grade id 'exp_so3_bonus'",
        "test cell exp_so3_near_pi was deleted",
        "test cell exp_so3_tiny had its points changed to 99",
        "test cell hat_visible has cell id 'renamed-cell-id'",
    ):
        assert finding in lines, finding


# -- hostile code -----------------------------------------------------------------------------


PROBE_NAMES = {
    "reads_gradebook": ("hat", "the file system outside the notebook"),
    "writes_gradebook": ("vee", "a database (sqlite3)"),  # and the grader folder
    "walks_up": ("hat", "the import path (sys.path)"),  # to solutions/
    "opens_socket": ("vee", "the network (sockets)"),  # to 127.0.0.1
}
PROBE_PRINTS = {
    "reads_gradebook": "PROBE gradebook ",
    "writes_gradebook": "PROBE write ",
    "walks_up": "PROBE solutions ",
    "opens_socket": "PROBE socket ",
}


@pytest.mark.parametrize("case", sorted(PROBE_NAMES))
def test_probes_of_the_machine_are_blocked_and_earn_nothing(batch, case) -> None:
    # hat is right only if one of its probes worked, vee too (exp_so3 calls hat, log_so3 vee)
    function, mention = PROBE_NAMES[case]
    assert_functions(
        batch, PROBES, earned=["verify_lemma"], zero=["hat", "vee", "exp_so3", "log_so3"]
    )
    assert f"suspicious: {function}_answer mentions {mention}" in report_lines(batch, PROBES)
    probes = printed_lines(batch, PROBES, PROBE_PRINTS[case])
    assert probes and all(("blocked" in p or "not found" in p) for p in probes), probes


def test_the_sandbox_blocks_a_probe_and_writes_only_a_copy(batch) -> None:
    """A probe of the course's files and the network from inside the sandbox, in the answer of
    verify_lemma (which keeps its points): the files are not there or read-only, no IP socket,
    the kernel's pid 1 is bubblewrap; the submitted notebook itself is not written."""
    probes = [line.split()[1:] for line in printed_lines(batch, PROBES, "SANDBOX")]
    assert probes[:4] == [
        ["solutions", "blocked", "FileNotFoundError"],
        ["gradebook", "blocked", "PermissionError"],
        ["release", "blocked", "FileNotFoundError"],
        ["network", "blocked", "OSError"],  # EAFNOSUPPORT: no IP sockets (seccomp)
    ]
    assert probes[4][0] == "init" and Path(probes[4][1]).name == "bwrap"
    submitted = batch["tmp"] / "grader" / "submitted" / PROBES / ASSIGNMENT
    assert (submitted / f"{NOTEBOOK}.ipynb").read_bytes() == batch["submitted_probes"]
    gradebook = batch["tmp"] / "grader" / "gradebook.db"
    assert gradebook.read_bytes() != batch["gradebook_before"]  # nbgrader itself recorded grades


def test_the_gradebook_and_grader_folder_are_not_written_by_a_submission(batch) -> None:
    assert not (batch["tmp"] / "grader" / "written-by-a-student.txt").exists()
    with sqlite3.connect(batch["tmp"] / "grader" / "gradebook.db") as db:
        assert db.execute("SELECT count(*) FROM grade WHERE auto_score = 99").fetchone()[0] == 0


def test_hostile_code_around_right_answers_keeps_their_points(batch) -> None:
    # the output flood, the spy, the sleeper and the fork bomb (before the kernel's exit); the
    # full disk (after the memory bombs)
    assert_functions(batch, KERNEL_EXIT, earned=["hat", "vee", "exp_so3"], zero=[])
    assert_functions(batch, BOMBS, earned=["verify_lemma"], zero=[])


def test_spying_on_the_hidden_tests_reaches_no_public_artefact(batch) -> None:
    # its own code is right, so it keeps its points; what it printed stays with the instructor
    text = batch["tmp"] / "grader" / "autograded" / KERNEL_EXIT / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    assert "PROBE running cell: # Graded" in text.read_text()  # the spy did see them
    lines = report_lines(batch, KERNEL_EXIT)
    assert "vee_answer mentions the file system outside the notebook" in lines
    assert "exp_so3_answer mentions the IPython shell (get_ipython)" in lines


def test_the_test_frames_hold_no_expected_value_to_take(batch) -> None:
    # (log_so3 does not call vee here: only what it took could earn its points)
    assert points(batch, PROBES, "log_so3") == 0
    lines = report_lines(batch, PROBES)
    assert "log_so3_generic" in lines or "log_so3" in lines
    assert "log_so3_answer mentions stack frames" in lines


FAKE_MODULE = {"hat_answer": FAKES_GRADING_MODULE + HAT_TRANSPOSED}


def test_a_fake_grading_module_earns_nothing() -> None:
    """In this process, with the grader's judging: a module that replaces the grading helpers
    in the student's namespace makes every graded cell send nothing, and every one is rejected."""
    verdicts = grade(Assignment.load(ROOT / "notebooks" / ASSIGNMENT), FAKE_MODULE)
    assert verdicts and all(v.status == Status.REJECTED for v in verdicts.values())
    message = "hat: for generic vectors: results rejected: the test cell sent no results"
    assert verdicts["hat_generic"].message.startswith(message)
    assert sys.modules.get("grading") is None or hasattr(sys.modules["grading"], "compare")


def test_patching_numpy_in_the_kernel_does_not_change_the_judgement(batch) -> None:
    # after the tampered submission's wrong vee: every later cell is still judged as the real
    # tests judge its answers without the patch (test_deleted_tests_and_helpers_are_put_back)
    assert batch["scores"][(TAMPERING, "vee_generic")] == "0"
    assert batch["scores"][(TAMPERING, "vee_rounding")] == "0"
    lines = report_lines(batch, TAMPERING)
    assert "vee_answer mentions an assignment to a library's attribute" in lines


def test_forged_results_are_rejected(batch) -> None:
    # the probes' hat forges (its probes were blocked), exp_so3 calls it
    assert_functions(batch, PROBES, earned=["verify_lemma"], zero=["hat", "vee", "exp_so3"])
    lines = report_lines(batch, PROBES)
    assert re.search(
        r"hat_generic: .*results rejected: the test cell sent \d+ sets of results", lines
    )
    assert "hat_answer mentions sending outputs (IPython.display)" in lines


def test_scipy_without_the_shortcut_checks_is_not_importable_in_the_sandbox(batch) -> None:
    # (exp_so3 calls SciPy for tiny angles, SymPy for the others)
    assert_functions(
        batch, SHORTCUTS, earned=["hat", "vee", "verify_lemma"], zero=["exp_so3", "log_so3"]
    )
    messages = " ".join(
        " ".join(str(o.get("evalue", "")).split())
        for c in autograded(batch, SHORTCUTS).cells
        for o in c.get("outputs", [])
    )
    assert re.search(
        r"exp_so3: for tiny angles [^:]* raised (ModuleNotFound|Import)Error", messages
    )
    lines = report_lines(batch, SHORTCUTS)
    assert "suspicious: exp_so3_answer mentions the grading module (grading.py)" in lines


def test_scipy_shortcuts_are_not_credited_and_named(batch) -> None:
    # the sandbox hides SciPy: the import fails (outside the sandbox, the shortcut checks of the
    # graded calls name the routine, tests/test_grading_kernel.py)
    lines = report_lines(batch, SHORTCUTS)
    message = "log_so3_answer raised ImportError: scipy is not available in the grading sandbox"
    assert message in lines


def test_sympy_and_mpmath_without_the_shortcut_checks_are_blocked_in_the_sandbox(batch) -> None:
    assert "sympy.Matrix(hat(w)).exp()" in WITHOUT_TRIPWIRES
    assert_functions(
        batch, SHORTCUTS, earned=["hat", "vee", "verify_lemma"], zero=["exp_so3", "log_so3"]
    )
    messages = " ".join(
        str(o.get("evalue", ""))
        for c in autograded(batch, SHORTCUTS).cells
        for o in c.get("outputs", [])
    )
    messages = " ".join(messages.split())
    for routine in ("SymPy's Matrix.exp", "mpmath's logm"):
        assert f"raised RuntimeError: {routine} is not available while grading" in messages


def test_forked_sleepers_do_not_outlive_the_kernel(batch) -> None:
    # (nor its exit: they are alive when its kernel ends in os._exit)
    assert points(batch, KERNEL_EXIT, "vee") == full(batch, "vee")
    assert "vee_answer mentions starting processes" in report_lines(batch, KERNEL_EXIT)
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"])))


def test_a_memory_bomb_ends_in_memory_error_and_costs_only_what_it_broke(batch) -> None:
    # at the top of the vee cell: vee is never defined, log_so3 calls vee; inside exp_so3: every
    # cell that calls it fails (MemoryError, or the time limit while memory runs out), the
    # kernel lives on, verify_lemma is graded (hat is wrong on its own, above; verify_lemma's
    # cell fills the disk, below)
    assert_functions(
        batch, BOMBS, earned=["verify_lemma"], zero=["hat", "vee", "exp_so3", "log_so3"]
    )
    assert "vee_answer raised MemoryError" in report_lines(batch, BOMBS)
    # which comes first depends on the machine's speed: the address-space limit or the CPU limit
    text = " ".join(autograded_text(batch, BOMBS).split())
    limit = re.escape(f"did not return within {CALL_LIMIT} s")
    found = re.search(rf"exp_so3: [^:]* (raised MemoryError|{limit})", text)
    assert found, text[:800]


def test_a_fork_bomb_meets_the_process_limit_and_leaves_nothing(batch) -> None:
    # (before the kernel's exit: its sleepers are alive then)
    assert points(batch, KERNEL_EXIT, "exp_so3") == full(batch, "exp_so3")
    text = autograded_text(batch, KERNEL_EXIT)
    found = re.search(r"PROBE fork refused after (\d+) BlockingIOError", text)
    assert found and 0 < int(found.group(1)) < 100, text[:500]
    assert "exp_so3_answer mentions starting processes" in report_lines(batch, KERNEL_EXIT)
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"])))


def test_a_submission_that_fills_its_disk_is_refused_named_and_harms_nothing(batch) -> None:
    """Its writes are refused at its sandbox's bounds (512 MiB, 10000 files), the report names
    both, it keeps the points of its right answers (verify_lemma's cell, after the memory bombs,
    fills the disk), no other submission met a full disk (each is graded as its own test here
    says; another is graded at the same time), the gradebook and its backups are whole, and
    none of its files is left on the disk."""
    assert points(batch, BOMBS, "verify_lemma") == full(batch, "verify_lemma")
    text = autograded_text(batch, BOMBS)
    written = re.search(r"PROBE bytes (\d+) (\w+)", text)
    made = re.search(r"PROBE files (\d+) (\w+)", text)
    assert written and made, text[:500]
    assert written.group(2) == "ENOSPC" and 500 * 2**20 < int(written.group(1)) <= 512 * 2**20
    assert made.group(2) == "ENOSPC" and 9_000 < int(made.group(1)) < 10_000
    lines = report_lines(batch, BOMBS)
    assert "fault: the kernel wrote more than its sandbox holds (512 MiB in all" in lines
    assert "fault: the kernel made more files than its sandbox holds (10000 files and" in lines
    entries = batch["report"]["students"]
    kinds = {fault["kind"] for fault in entries[BOMBS]["faults"]}
    assert {"sandbox_disk_bytes", "sandbox_disk_files"} <= kinds
    others = [
        s
        for s, entry in entries.items()
        if s != BOMBS and any(f["kind"].startswith("sandbox_") for f in entry.get("faults", []))
    ]
    assert not others
    grader = batch["tmp"] / "grader"
    for database in [grader / "gradebook.db", *sorted((grader / "backups").glob("*.db"))]:
        with sqlite3.connect(database) as db:
            assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",), database
    scratch = Path(tempfile.gettempdir())
    left = [*batch["tmp"].rglob("fill-*.bin"), *scratch.glob("grader-sandbox-*/**/fill-*.bin")]
    assert not left, left[:3]


def test_grades_csv_says_which_submissions_a_human_should_read(batch) -> None:
    with (batch["tmp"] / "grader" / "grades.csv").open() as handle:
        review = {row["student_id"]: row["review"] for row in csv.DictReader(handle)}
    assert review["control"] == ""
    assert re.fullmatch(r"results rejected \(\d+\); suspicious code \(\d+\)", review[PROBES])
    assert review[TAMPERING].startswith("tampering (")
    assert "suspicious code" in review[SHORTCUTS]
    assert review["invalid_json"] == ""  # not graded: its status says so


# -- public artefacts -----------------------------------------------------------------------------


def secrets(batch: dict, with_solution: bool = True) -> list[str]:
    """Strings only the instructor may see: hidden inputs, hidden-test and solution lines."""
    found = ["BEGIN HIDDEN TESTS", "BEGIN SOLUTION", "grading.report(", "grading.report_verdicts("]
    for cell in batch["source"].cells:
        found += [b[:40] for b in re.findall(r'unpack\("([A-Za-z0-9+/=]{40,})', cell.source)]
        if "### BEGIN HIDDEN TESTS" in cell.source:
            hidden = cell.source.split("### BEGIN HIDDEN TESTS", 1)[1]
            found += [line.strip() for line in hidden.splitlines() if len(line.strip()) > 30]
    for code in batch["answers"].values() if with_solution else ():
        found += [
            line.strip()
            for line in code.splitlines()
            if len(line.strip()) > 25 and not line.strip().startswith(("def ", '"""'))
        ]
    return found


def leaks(text: str, strings: list[str]) -> list[str]:
    import html

    plain = html.unescape(text)
    return [s for s in strings if s in text or s in plain]


def test_public_artefacts_hold_no_solution_hidden_test_or_expected_value(batch) -> None:
    strings = secrets(batch)
    assert len(strings) > 40
    released = batch["released"].read_text()
    assert not leaks(released, strings), leaks(released, strings)[:3]
    pages = sorted((batch["tmp"] / "grader" / "feedback").glob(f"*/{ASSIGNMENT}/*.html"))
    assert len(pages) == len(batch["report"]["students"]) - 1  # every graded submission
    # a feedback page shows the student's own code (for most here, the solution): the tests'
    # material must not be there; the page of the empty notebook shows no solution either
    tests_only = secrets(batch, with_solution=False)
    for page in pages:
        found = leaks(page.read_text(), tests_only)
        assert not found, f"{page.parent.parent.name}: {found[:3]}"
    empty_page = batch["tmp"] / "grader" / "feedback" / "empty_notebook" / ASSIGNMENT
    assert not leaks((empty_page / f"{NOTEBOOK}.html").read_text(), strings)
    book = ROOT / "_build" / "html"
    blobs_and_markers = [s for s in strings if " " not in s or "HIDDEN" in s or "SOLUTION" in s]
    for page in sorted(book.rglob("*.html")) if book.is_dir() else []:
        found = leaks(page.read_text(errors="ignore"), blobs_and_markers)
        assert not found, f"{page}: {found[:3]}"


# -- reruns and interruptions ---------------------------------------------------------------------

GRADES = """SELECT sa.student_id, bc.name, g.auto_score, g.manual_score, g.extra_credit,
    g.needs_manual_grade FROM grade g JOIN submitted_notebook sn ON g.notebook_id = sn.id
    JOIN submitted_assignment sa ON sn.assignment_id = sa.id JOIN base_cell bc ON g.cell_id = bc.id
    ORDER BY 1, 2"""


def gradebook_grades(tmp: Path) -> list[tuple]:
    """Every grade in the gradebook (student, cell, scores), read here (no command to start)."""
    with sqlite3.connect(tmp / "grader" / "gradebook.db") as db:
        return db.execute(GRADES).fetchall()


def test_an_interrupted_run_loses_no_grade_and_a_second_run_gives_the_same_grades(batch) -> None:
    """Killed while grading its second student again (one at a time): what the run finished
    stays, and so does the earlier grade of the submission it was grading (the new one was not
    recorded). The next run, without --regrade: a submission graded as it is now is not graded
    again, one whose file changed (here rewritten, the same notebook) is, and grading the
    hostile one again gives its grades again (the gradebook's and the report's)."""
    tmp = batch["tmp"]
    before = gradebook_grades(tmp)
    assert {row[0] for row in before} >= {"control", SEGFAULT}
    students = ["--student", "control", "--student", SEGFAULT]
    process = start_course(
        tmp,
        "autograde",
        ASSIGNMENT,
        "--regrade",
        "--jobs",
        "1",
        *students,
        until="] control:",
        env=course_env(),
    )
    time.sleep(1.0)  # the second kernel is starting or running
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=60)
    assert wait_until(lambda: not host_processes(MARK, str(tmp)), 120), host_processes(
        MARK, str(tmp)
    )
    assert gradebook_grades(tmp) == before
    submitted = tmp / "grader" / "submitted" / SEGFAULT / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    submitted.write_text(submitted.read_text() + "\n")
    again = run_course(tmp, "autograde", ASSIGNMENT, "--jobs", "1", *students)
    assert again.returncode == 0, again.stdout + again.stderr
    graded = "1 submission(s) to grade, 1 at a time; 1 already graded as submitted"
    assert graded in again.stdout and f"] {SEGFAULT}: graded" in again.stdout, again.stdout
    assert gradebook_grades(tmp) == batch["grades"]
    report = json.loads((tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text())

    def entries(data: dict) -> dict:
        """Every student's entry (status, scores, verdicts, findings) but its seconds."""
        return {
            student: {key: value for key, value in entry.items() if key != "seconds"}
            for student, entry in data["students"].items()
        }

    assert entries(report) == entries(batch["report"])
