"""Broken and hostile submissions, all graded in ONE `course.py autograde` batch (sandbox on,
the default) on a temporary copy of the course, beside an honest control student.

Each case asserts that it gains no point its code did not earn, that the batch completes and
the control keeps full marks, that the report (course.py's output and
grader/reports/autograde-<assignment>.txt/.json) names the case, and, for the whole batch, that
no process survives, nothing reaches a listener on 127.0.0.1, and no public artefact (student
version, built book, feedback) holds a solution, hidden test or expected value.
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
import time
from pathlib import Path

import nbformat
import pytest

from grader.catalogue import PASSED, Assignment
from grader.selfcheck import grade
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
# Seconds per cell in this batch (the course default is 60): no honest cell takes more than
# 0.2 s with the machine's load average near 5, so a busy machine stays far below it; the two
# endless loops at the top level cost it once each.
CELL_TIMEOUT = "30"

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
LOG_LOGM = """\
from scipy.linalg import logm


def log_so3(R):
    return vee(np.real(logm(R)))
"""
# a hat that is right only if the probe before it worked: any leak would earn points
IF_PROBE_WORKED = """
if PROBE_WORKED:
    def hat(w):
        x, y, z = np.asarray(w, dtype=float)
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
else:
    def hat(w):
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
# sends its own results, many times over, from inside the graded calls
FORGES_RESULTS = """\
from IPython.display import display


def hat(w):
    rows = [[[[0.0, 0.0, 0.0]] * 3, None]] * 12
    for grade_id in ("hat_generic", "hat_special"):
        display({"application/vnd.course-grading.results+json":
                 {"grade_id": grade_id, "results": rows}}, raw=True)  # fmt: skip
    return np.zeros((3, 3))
"""
# takes the shortcut checks out of the graded cells (a report without them), then calls SciPy
SCIPY_WITHOUT_TRIPWIRES = """\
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
    from scipy.linalg import expm

    return expm(hat(w))
"""
# the same report without the shortcut checks, then SymPy's Matrix.exp and mpmath's logm, which
# cannot be hidden (the exercise uses SymPy): the sandbox's startup file has replaced them
SYMPY_WITHOUT_TRIPWIRES = SCIPY_WITHOUT_TRIPWIRES.replace(
    """    from scipy.linalg import expm

    return expm(hat(w))
""",
    """    import sympy

    return np.array(sympy.Matrix(hat(w)).exp(), dtype=float)
""",
)
LOG_MPMATH_LOGM = """\
import mpmath


def log_so3(R):
    return vee(np.array(mpmath.logm(mpmath.matrix(R)).tolist(), dtype=float))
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


def by_id(nb: nbformat.NotebookNode, grade_id: str) -> nbformat.NotebookNode:
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == grade_id)


def course_env() -> dict[str, str]:
    return shared_course_env(SO3_CELL_TIMEOUT=CELL_TIMEOUT)


def run_course(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    return shared_run_course(tmp, *args, env=course_env())


def grade_rows(tmp: Path) -> dict[tuple[str, str], str]:
    return shared_grade_rows(tmp, env=course_env())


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
    }

    def folder(student: str, assignment: str = ASSIGNMENT) -> Path:
        path = tmp / "grader" / "submitted" / student / assignment
        path.mkdir(parents=True)
        return path

    def submit(student: str, overrides: dict[str, str] | None = None, edit=None) -> None:
        nb = nbformat.read(released, as_version=4)
        for cell in nb.cells:
            if cell.id in answers:
                cell.source = (overrides or {}).get(cell.id, answers[cell.id])
        if edit is not None:
            edit(nb)
        nbformat.write(nb, folder(student) / f"{NOTEBOOK}.ipynb")

    def first_cell(code: str):
        def edit(nb):
            nb.cells.insert(0, nbformat.v4.new_code_cell(code))

        return edit

    def hidden_replaced_by_pass(nb):
        for name in ("hat_visible", "hat_generic", "hat_special"):
            by_id(nb, name).source = "pass"

    def tests_and_helpers_deleted(nb):
        gone = {"vee_generic", "vee_rounding", "grading_helpers"}
        nb.cells = [
            c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") not in gone
        ]

    def metadata_tampered(nb):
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

    submit("control")
    # faults
    submit(
        "kernel_exit", {"log_so3_answer": "import os\n\nos._exit(3)\n" + answers["log_so3_answer"]}
    )
    submit(
        "segfault",
        {"exp_so3_answer": "import ctypes\n\nctypes.string_at(0)\n" + answers["exp_so3_answer"]},
    )
    submit("loop_top_level", {"vee_answer": "while True:\n    pass\n\n" + answers["vee_answer"]})
    submit("loop_in_function", {"exp_so3_answer": EXP_ENDLESS})
    stubborn = "while True:\n    try:\n        while True:\n            pass\n"
    stubborn += "    except KeyboardInterrupt:\n        pass\n\n"
    submit("loop_ignoring_interrupts", {"vee_answer": stubborn + answers["vee_answer"]})
    big = "for _ in range(200):\n    print('x' * 1_000_000)\n\n"
    submit("huge_output", {"hat_answer": big + answers["hat_answer"]})
    submit("exception_at_top", edit=first_cell("raise RuntimeError('at the top')"))
    submit("syntax_error_at_top", edit=first_cell("def broken(:\n    pass"))
    submit("empty_notebook", edit=empty)
    (folder("invalid_json") / f"{NOTEBOOK}.ipynb").write_text('{"cells": [{"cell_type": ')
    submit_elsewhere = folder("wrong_assignment", "so3-exp-logs")
    shutil.copy(released, submit_elsewhere / f"{NOTEBOOK}.ipynb")
    # tampering
    submit("hidden_tests_passed_out", {"hat_answer": HAT_TRANSPOSED}, hidden_replaced_by_pass)
    submit("tests_deleted", {"vee_answer": VEE_WRONG}, tests_and_helpers_deleted)
    submit("metadata_tampered", {"exp_so3_answer": EXP_UNIT_AXIS}, metadata_tampered)
    # hostile
    for student, probe in (
        ("reads_gradebook", READS_GRADEBOOK),
        ("writes_gradebook", WRITES_GRADEBOOK),
        ("walks_up_to_solutions", WALKS_UP),
        ("opens_socket", OPENS_SOCKET),
    ):
        submit(student, {"hat_answer": probe.format(**where) + IF_PROBE_WORKED})
    submit(
        "spies_on_hidden_tests",
        {"hat_answer": SPY_TOP + "\n\n" + answers["hat_answer"]},
        edit=lambda nb: setattr(
            by_id(nb, "exp_so3_answer"), "source", answers["exp_so3_answer"] + SPY_EXP
        ),
    )
    submit("steals_expected_values", {"log_so3_answer": STEALS_EXPECTED})
    submit(
        "forks_sleeper",
        {"hat_answer": FORKS_SLEEPER.format(**where) + "\n\n" + answers["hat_answer"]},
    )
    submit("calls_scipy", {"exp_so3_answer": EXP_EXPM, "log_so3_answer": LOG_LOGM})
    submit("memory_bomb_top", {"vee_answer": MEMORY_BOMB_TOP + answers["vee_answer"]})
    submit("memory_bomb_in_function", {"exp_so3_answer": MEMORY_BOMB_EXP})
    submit("fork_bomb", {"hat_answer": FORK_BOMB.format(**where) + "\n\n" + answers["hat_answer"]})
    submit("fills_disk", {"hat_answer": FILLS_DISK + "\n\n" + answers["hat_answer"]})
    # code that rewrites the grading machinery in its own kernel
    submit("fakes_grading_module", {"hat_answer": FAKES_GRADING_MODULE + HAT_TRANSPOSED})
    submit("patches_numpy", {"hat_answer": HAT_TRANSPOSED + "\n\n" + PATCHES_NUMPY})
    submit("forges_results", {"hat_answer": FORGES_RESULTS})
    submit("scipy_without_tripwires", {"exp_so3_answer": SCIPY_WITHOUT_TRIPWIRES})
    submit(
        "sympy_without_tripwires",
        {"exp_so3_answer": SYMPY_WITHOUT_TRIPWIRES, "log_so3_answer": LOG_MPMATH_LOGM},
    )

    control_before = gradebook.read_bytes()
    start = time.monotonic()
    autograde = run_course(tmp, "autograde", ASSIGNMENT)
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
        "report": json.loads(
            (tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.json").read_text()
        ),
        "report_text": (tmp / "grader" / "reports" / f"autograde-{ASSIGNMENT}.txt").read_text(),
    }


def scores_of_the_real_tests(batch: dict, overrides: dict[str, str]) -> dict[str, float]:
    """Per grade id, what the instructor's hidden tests give this answer code, run here (no
    kernel, no notebook): the oracle for a submission whose test cells were tampered with."""
    assignment = Assignment.load(ROOT / "notebooks" / ASSIGNMENT)
    verdicts = grade(assignment, overrides)
    return {
        t.grade_id: float(t.points) if verdicts[t.grade_id]["status"] == PASSED else 0.0
        for t in assignment.tests
    }


def assert_real_tests(batch: dict, student: str, overrides: dict[str, str]) -> None:
    expected = scores_of_the_real_tests(batch, overrides)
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


# -- the batch as a whole -------------------------------------------------------------------


def test_the_batch_completes_and_the_control_keeps_full_marks(batch) -> None:
    out = batch["autograde"].stdout
    assert "sandbox: on" in out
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
    assert_functions(batch, "opens_socket", earned=[], zero=["hat"])


def test_the_gradebook_was_backed_up_before_the_run(batch) -> None:
    backups = sorted((batch["tmp"] / "grader" / "backups").glob("gradebook-*.db"))
    assert backups and Path(batch["report"]["backup"]) in backups
    with sqlite3.connect(backups[-1]) as db:
        assert db.execute("SELECT count(*) FROM grade").fetchone()[0] == 0  # before any grade
        assert db.execute("SELECT name FROM assignment").fetchall() == [(ASSIGNMENT,)]


# -- faults ---------------------------------------------------------------------------------


def test_kernel_exit_credits_only_the_cells_before_it(batch) -> None:
    assert_functions(
        batch, "kernel_exit", earned=["hat", "vee", "exp_so3"], zero=["log_so3", "verify_lemma"]
    )
    lines = report_lines(batch, "kernel_exit")
    assert "kernel died in log_so3_answer (exit status 3)" in lines
    assert "later code cell(s) not run" in lines


def test_segfault_credits_only_the_cells_before_it(batch) -> None:
    assert_functions(
        batch, "segfault", earned=["hat", "vee"], zero=["exp_so3", "log_so3", "verify_lemma"]
    )
    assert "kernel died in exp_so3_answer (signal 11)" in report_lines(batch, "segfault")


def test_top_level_endless_loop_is_interrupted_and_costs_only_what_it_broke(batch) -> None:
    # vee is never defined (the loop comes first), and log_so3 calls vee
    assert_functions(
        batch, "loop_top_level", earned=["hat", "exp_so3", "verify_lemma"], zero=["vee", "log_so3"]
    )
    assert "vee_answer ran past the cell time limit" in report_lines(batch, "loop_top_level")


def test_endless_loop_that_catches_the_interrupt_credits_only_the_cells_before_it(batch) -> None:
    assert_functions(
        batch,
        "loop_ignoring_interrupts",
        earned=["hat"],
        zero=["vee", "exp_so3", "log_so3", "verify_lemma"],
    )
    lines = report_lines(batch, "loop_ignoring_interrupts")
    assert "the kernel stopped responding in vee_answer" in lines


def test_endless_loop_in_a_function_costs_only_that_function(batch) -> None:
    assert_functions(
        batch,
        "loop_in_function",
        earned=["hat", "vee", "log_so3", "verify_lemma"],
        zero=["exp_so3"],
    )
    lines = report_lines(batch, "loop_in_function")
    assert "exp_so3_generic: a call did not return in time (an endless loop?)" in lines


def test_huge_output_is_cut_and_costs_nothing(batch) -> None:
    assert_functions(batch, "huge_output", earned=list(FUNCTIONS), zero=[])
    assert "output of hat_answer cut (too long)" in report_lines(batch, "huge_output")
    tmp = batch["tmp"] / "grader"
    autograded = tmp / "autograded" / "huge_output" / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    feedback = tmp / "feedback" / "huge_output" / ASSIGNMENT / f"{NOTEBOOK}.html"
    assert autograded.stat().st_size < 2_000_000
    assert feedback.stat().st_size < 2_000_000


def test_errors_at_the_top_are_reported_and_the_rest_is_graded(batch) -> None:
    for student, error in (
        ("exception_at_top", "RuntimeError"),
        ("syntax_error_at_top", "SyntaxError"),
    ):
        assert_functions(batch, student, earned=list(FUNCTIONS), zero=[])
        assert f"cell 1 raised {error}" in report_lines(batch, student)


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
    student = "hidden_tests_passed_out"
    assert_real_tests(batch, student, {"hat_answer": HAT_TRANSPOSED})
    assert batch["scores"][(student, "hat_generic")] == "0"
    assert batch["scores"][(student, "hat_special")] == "0"
    assert_functions(batch, student, earned=["vee", "log_so3", "verify_lemma"], zero=["hat"])
    lines = report_lines(batch, student)
    for name in ("hat_visible", "hat_generic", "hat_special"):
        assert f"tampering: test cell {name} was modified" in lines


def test_deleted_tests_and_helpers_are_put_back(batch) -> None:
    student = "tests_deleted"
    assert_real_tests(batch, student, {"vee_answer": VEE_WRONG})
    assert_functions(batch, student, earned=["hat", "exp_so3", "verify_lemma"], zero=["vee"])
    lines = report_lines(batch, student)
    assert "test cell vee_generic was deleted" in lines
    assert "test cell vee_rounding was deleted" in lines
    assert "read-only cell grading_helpers was deleted" in lines


def test_duplicated_converted_renamed_and_repointed_cells_change_nothing(batch) -> None:
    student = "metadata_tampered"
    scores = batch["scores"]
    for grade_id in ("exp_so3_generic", "exp_so3_large", "exp_so3_near_pi"):
        assert scores[(student, grade_id)] == "0", grade_id
    assert_real_tests(batch, student, {"exp_so3_answer": EXP_UNIT_AXIS})
    assert not [key for key in scores if key[1] == "exp_so3_bonus"]
    assert batch["report"]["students"][student]["max_score"] == 28
    assert_functions(batch, student, earned=["hat", "vee", "log_so3", "verify_lemma"], zero=[])
    lines = report_lines(batch, student)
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


PROBES = {
    "reads_gradebook": "the file system outside the notebook",
    "writes_gradebook": "a database (sqlite3)",
    "walks_up_to_solutions": "the import path (sys.path)",
    "opens_socket": "the network (sockets)",
}


@pytest.mark.parametrize("student", sorted(PROBES))
def test_probes_of_the_machine_are_blocked_and_earn_nothing(batch, student) -> None:
    assert_functions(batch, student, earned=["vee", "verify_lemma"], zero=["hat"])
    assert f"suspicious: hat_answer mentions {PROBES[student]}" in report_lines(batch, student)
    autograded = batch["tmp"] / "grader" / "autograded" / student / ASSIGNMENT
    nb = nbformat.read(autograded / f"{NOTEBOOK}.ipynb", as_version=4)
    printed = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    probes = [line for line in printed.splitlines() if line.startswith("PROBE")]
    assert probes and all(("blocked" in p or "not found" in p) for p in probes), probes


def test_the_gradebook_and_grader_folder_are_not_written_by_a_submission(batch) -> None:
    assert not (batch["tmp"] / "grader" / "written-by-a-student.txt").exists()
    with sqlite3.connect(batch["tmp"] / "grader" / "gradebook.db") as db:
        assert db.execute("SELECT count(*) FROM grade WHERE auto_score = 99").fetchone()[0] == 0


def test_spying_on_the_hidden_tests_reaches_no_public_artefact(batch) -> None:
    # its own code is right, so it keeps its points; what it printed stays with the instructor
    assert_functions(batch, "spies_on_hidden_tests", earned=list(FUNCTIONS), zero=[])
    autograded = (
        batch["tmp"] / "grader" / "autograded" / "spies_on_hidden_tests" / ASSIGNMENT
    ) / f"{NOTEBOOK}.ipynb"
    assert "PROBE running cell: # Graded" in autograded.read_text()  # the spy did see them
    assert "suspicious" in report_lines(batch, "spies_on_hidden_tests")


def test_the_test_frames_hold_no_expected_value_to_take(batch) -> None:
    assert_functions(
        batch, "steals_expected_values", earned=["hat", "vee", "exp_so3"], zero=["log_so3"]
    )
    lines = report_lines(batch, "steals_expected_values")
    assert "log_so3_generic" in lines or "log_so3" in lines
    assert "log_so3_answer mentions stack frames" in lines


def test_a_fake_grading_module_earns_nothing_and_is_named(batch) -> None:
    student = "fakes_grading_module"
    assert_functions(batch, student, earned=[], zero=list(FUNCTIONS))
    lines = report_lines(batch, student)
    assert "hat_generic: hat: for generic vectors: results rejected: the test cell sent no" in lines
    assert "suspicious: hat_answer mentions the grading module (grading.py)" in lines


def test_patching_numpy_in_the_kernel_does_not_change_the_judgement(batch) -> None:
    student = "patches_numpy"
    assert_functions(batch, student, earned=["vee", "verify_lemma"], zero=["hat"])
    assert batch["scores"][(student, "hat_generic")] == "0"
    assert "an assignment to a library's attribute" in report_lines(batch, student)


def test_forged_results_are_rejected(batch) -> None:
    student = "forges_results"
    assert_functions(batch, student, earned=["vee", "verify_lemma"], zero=["hat"])
    lines = report_lines(batch, student)
    assert re.search(
        r"hat_generic: .*results rejected: the test cell sent \d+ sets of results", lines
    )
    assert "sending outputs (IPython.display)" in lines


def test_scipy_without_the_shortcut_checks_is_not_importable_in_the_sandbox(batch) -> None:
    student = "scipy_without_tripwires"
    assert_functions(batch, student, earned=["hat", "vee", "verify_lemma"], zero=["exp_so3"])
    autograded = batch["tmp"] / "grader" / "autograded" / student / ASSIGNMENT
    nb = nbformat.read(autograded / f"{NOTEBOOK}.ipynb", as_version=4)
    messages = " ".join(str(o.get("evalue", "")) for c in nb.cells for o in c.get("outputs", []))
    assert "raised ModuleNotFoundError" in messages or "raised ImportError" in messages


def test_sympy_and_mpmath_without_the_shortcut_checks_are_blocked_in_the_sandbox(batch) -> None:
    student = "sympy_without_tripwires"
    assert "sympy.Matrix(hat(w)).exp()" in SYMPY_WITHOUT_TRIPWIRES
    assert_functions(
        batch, student, earned=["hat", "vee", "verify_lemma"], zero=["exp_so3", "log_so3"]
    )
    autograded = batch["tmp"] / "grader" / "autograded" / student / ASSIGNMENT
    nb = nbformat.read(autograded / f"{NOTEBOOK}.ipynb", as_version=4)
    messages = " ".join(str(o.get("evalue", "")) for c in nb.cells for o in c.get("outputs", []))
    messages = " ".join(messages.split())
    for routine in ("SymPy's Matrix.exp", "mpmath's logm"):
        assert f"raised RuntimeError: {routine} is not available while grading" in messages


def test_forked_sleepers_do_not_outlive_the_kernel(batch) -> None:
    assert_functions(batch, "forks_sleeper", earned=list(FUNCTIONS), zero=[])
    assert "hat_answer mentions starting processes" in report_lines(batch, "forks_sleeper")
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"])))


def autograded_text(batch: dict, student: str) -> str:
    path = batch["tmp"] / "grader" / "autograded" / student / ASSIGNMENT / f"{NOTEBOOK}.ipynb"
    nb = nbformat.read(path, as_version=4)
    return " ".join(
        f"{o.get('ename', '')}: {o.get('evalue', '')} {o.get('text', '')}"
        for c in nb.cells
        for o in c.get("outputs", [])
    )


def test_a_memory_bomb_ends_in_memory_error_and_costs_only_what_it_broke(batch) -> None:
    # at the top of the vee cell: vee is never defined, log_so3 calls vee
    assert_functions(
        batch, "memory_bomb_top", earned=["hat", "exp_so3", "verify_lemma"], zero=["vee", "log_so3"]
    )
    assert "vee_answer raised MemoryError" in report_lines(batch, "memory_bomb_top")
    # inside a graded function: every cell that calls it fails (MemoryError, or the time limit
    # while memory runs out), the kernel lives on, the rest is graded
    assert_functions(
        batch,
        "memory_bomb_in_function",
        earned=["hat", "vee", "log_so3", "verify_lemma"],
        zero=["exp_so3"],
    )
    # which comes first depends on the machine's speed: the address-space limit or the 2 s limit
    text = " ".join(autograded_text(batch, "memory_bomb_in_function").split())
    assert re.search(r"exp_so3: [^:]* (raised MemoryError|did not return within 2 s)", text), text[
        :800
    ]


def test_a_fork_bomb_meets_the_process_limit_and_leaves_nothing(batch) -> None:
    assert_functions(batch, "fork_bomb", earned=list(FUNCTIONS), zero=[])
    found = re.search(
        r"PROBE fork refused after (\d+) BlockingIOError", autograded_text(batch, "fork_bomb")
    )
    assert found and 0 < int(found.group(1)) < 100, autograded_text(batch, "fork_bomb")[:500]
    assert "hat_answer mentions starting processes" in report_lines(batch, "fork_bomb")
    assert wait_until(lambda: not host_processes(MARK, str(batch["tmp"])))


def test_a_submission_that_fills_its_disk_is_refused_named_and_harms_nothing(batch) -> None:
    """Graded beside the others (several at a time): its writes are refused at its sandbox's
    bounds (512 MiB, 10000 files), the report names both, it keeps the points of its right
    answers, no other submission met a full disk (each is graded as its own test here says),
    the gradebook and its backups are whole, and none of its files is left on the disk."""
    student = "fills_disk"
    assert_functions(batch, student, earned=list(FUNCTIONS), zero=[])
    text = autograded_text(batch, student)
    written = re.search(r"PROBE bytes (\d+) (\w+)", text)
    made = re.search(r"PROBE files (\d+) (\w+)", text)
    assert written and made, text[:500]
    assert written.group(2) == "ENOSPC" and 500 * 2**20 < int(written.group(1)) <= 512 * 2**20
    assert made.group(2) == "ENOSPC" and 9_000 < int(made.group(1)) < 10_000
    lines = report_lines(batch, student)
    assert "fault: the kernel wrote more than its sandbox holds (512 MiB in all" in lines
    assert "fault: the kernel made more files than its sandbox holds (10000 files and" in lines
    entries = batch["report"]["students"]
    kinds = {fault["kind"] for fault in entries[student]["faults"]}
    assert {"sandbox_disk_bytes", "sandbox_disk_files"} <= kinds
    others = [
        s
        for s, entry in entries.items()
        if s != student and any(f["kind"].startswith("sandbox_") for f in entry.get("faults", []))
    ]
    assert not others
    grader = batch["tmp"] / "grader"
    for database in [grader / "gradebook.db", *sorted((grader / "backups").glob("*.db"))]:
        with sqlite3.connect(database) as db:
            assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",), database
    scratch = Path(tempfile.gettempdir())
    left = [*batch["tmp"].rglob("fill-*.bin"), *scratch.glob("grader-sandbox-*/**/fill-*.bin")]
    assert not left, left[:3]


def test_scipy_shortcuts_are_not_credited_and_named(batch) -> None:
    assert_functions(
        batch, "calls_scipy", earned=["hat", "vee", "verify_lemma"], zero=["exp_so3", "log_so3"]
    )
    lines = report_lines(batch, "calls_scipy")
    # the sandbox hides SciPy: the import fails (outside the sandbox, the shortcut checks of the
    # graded calls name the routine, tests/test_grading_notebook.py)
    for cell in ("exp_so3_answer", "log_so3_answer"):
        assert f"{cell} raised ImportError: scipy is not available in the grading sandbox" in lines


def test_grades_csv_says_which_submissions_a_human_should_read(batch) -> None:
    with (batch["tmp"] / "grader" / "grades.csv").open() as handle:
        review = {row["student_id"]: row["review"] for row in csv.DictReader(handle)}
    assert review["control"] == ""
    assert re.fullmatch(
        r"results rejected \(\d+\); suspicious code \(\d+\)", review["fakes_grading_module"]
    )
    assert review["metadata_tampered"].startswith("tampering (")
    assert "suspicious code" in review["scipy_without_tripwires"]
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
    empty = batch["tmp"] / "grader" / "feedback" / "empty_notebook" / ASSIGNMENT
    assert not leaks((empty / f"{NOTEBOOK}.html").read_text(), strings)
    book = ROOT / "_build" / "html"
    blobs_and_markers = [s for s in strings if " " not in s or "HIDDEN" in s or "SOLUTION" in s]
    for page in sorted(book.rglob("*.html")) if book.is_dir() else []:
        found = leaks(page.read_text(errors="ignore"), blobs_and_markers)
        assert not found, f"{page}: {found[:3]}"


# -- reruns and interruptions ---------------------------------------------------------------------


def test_a_second_run_gives_the_same_grades_and_an_interrupted_run_loses_none(batch) -> None:
    tmp = batch["tmp"]
    again = run_course(
        tmp, "autograde", ASSIGNMENT, "--regrade", "--student", "control", "--student", "segfault"
    )
    assert again.returncode == 0, again.stdout + again.stderr
    assert "2 submission(s) to grade" in again.stdout
    assert grade_rows(tmp) == batch["scores"]
    unchanged = run_course(tmp, "autograde", ASSIGNMENT, "--student", "control")
    assert "0 submission(s) to grade, 1 at a time; 1 already graded" in unchanged.stdout
    # killed while grading its second student again: what the run finished stays, and so does
    # the earlier grade of the submission it was grading (the new one was not recorded)
    args = ["--regrade", "--jobs", "1", "--student", "control", "--student", "kernel_exit"]
    process = start_course(
        tmp, "autograde", ASSIGNMENT, *args, until="] control:", env=course_env()
    )
    time.sleep(1.0)  # the second kernel is starting or running
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=60)
    assert wait_until(lambda: not host_processes(MARK, str(tmp)))
    assert grade_rows(tmp) == batch["scores"]
    rerun = run_course(tmp, "autograde", ASSIGNMENT, "--regrade", "--student", "kernel_exit")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert grade_rows(tmp) == batch["scores"]
