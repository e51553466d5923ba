"""Write the nbgrader source notebook of the exercise ``so3-exp-log``.

This script is the one place the notebook ``notebooks/so3-exp-log/so3_exp_log.ipynb`` comes
from: cell texts, nbgrader cell metadata (solution, locked, grade cells with points and
grade ids) and the hidden tests. It is also the grader's catalogue of the graded tests
(``all_tests``): a hidden test cell holds only its inputs (base64 text of zlib-compressed
``.npy`` arrays) and sends what the student's function returns to the grader; the grader
(``safeguards.CompareResults``) computes the expected values with the reference module
``solutions`` and compares, outside the student's kernel, with the tolerances and hints kept
here. Neither the expected values nor the verdicts of the SymPy part are in the notebook.

    python grader/make_assignment.py            # (re)write the source notebook
    python grader/make_assignment.py --check    # exit 1 if the committed notebook is stale
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import re
import sys
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import checks
import nbformat
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ASSIGNMENT = "so3-exp-log"
NOTEBOOK = ROOT / "notebooks" / ASSIGNMENT / "so3_exp_log.ipynb"
SEED = 20260514

BOOK_SO3 = '"SO(3) and so(3)" (`book/so3.md`)'
BOOK_RODRIGUES = '"Rodrigues\' formula" (`book/rodrigues.md`)'
BOOK_LOG = '"The logarithm" (`book/logarithm.md`)'


def pack(array: np.ndarray) -> str:
    """float64 array -> base64 text of the zlib-compressed ``.npy`` bytes (decoded by unpack)."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype="<f8"), allow_pickle=False)
    return base64.b64encode(zlib.compress(buffer.getvalue(), 9)).decode("ascii")


def unpack(text: str) -> np.ndarray:
    """Inverse of pack (the notebook's grading helpers hold the same function)."""
    raw = zlib.decompress(base64.b64decode(text))
    return np.load(io.BytesIO(raw), allow_pickle=False)


SAME_INPUTS_RTOL = 1e-12
"""Embedded arrays that agree to this, relative to the size of each input, are the same inputs:
a few ulps, since another CPU's libm may round the reference's sines and square roots
differently in the last bit; any intended change of an input is far larger."""


def same_inputs(x: np.ndarray, y: np.ndarray, rtol: float = SAME_INPUTS_RTOL) -> bool:
    """Equal shapes, and every entry of input ``k`` (``y[k]``, along the first axis) within
    ``rtol * max |y[k]|`` of ``x`` (equal infinities and NaNs match)."""
    if x.shape != y.shape:
        return False
    scale = np.abs(y)
    if y.ndim >= 2 and y.size:
        scale = scale.max(axis=tuple(range(1, y.ndim)), keepdims=True)
    with np.errstate(invalid="ignore"):
        close = np.abs(x - y) <= rtol * scale
    return bool((close | (x == y) | (np.isnan(x) & np.isnan(y))).all())


# --------------------------------------------------------------------------------------------
# Cell texts
# --------------------------------------------------------------------------------------------

HELPERS_HEAD = """\
\"\"\"Grading helpers (read-only). They call your functions and compare what they return; they
contain no solution and no expected value of a graded test. Each call of one of your functions
may compute for at most CALL_TIME_LIMIT seconds of CPU time (and, waiting included, at most
CALL_WALL_FACTOR times as long on the clock). Warnings and text printed to stderr inside your
functions are captured here, so they cannot fail a test by themselves (NaN, an exception or a
wrong number does). A call that uses a library routine doing the job of the exercise (SciPy's
expm/logm, scipy.spatial.transform's Rotation, mpmath's expm/logm, SymPy's Matrix.exp/log,
Quaternion or frame rotations) fails the test, however the routine was imported.

The visible tests compare here, in your kernel. The graded (hidden) tests only call your
functions and send what they return to the grader, which compares it with the reference
outside this notebook.\"\"\"

import base64
import contextlib
import io
import os
import signal
import sys
import textwrap
import threading
import time
import types
import warnings
import zlib

import numpy as np
import sympy as sp

CALL_TIME_LIMIT = 2.0  # seconds of CPU time per call of one of your functions
CALL_WALL_FACTOR = 10  # a call that waits ends after this many times its CPU limit on the clock
"""

HELPERS_TAIL = '''

class CheckError(AssertionError):
    """A failed check, shown as one message (no traceback)."""

    def _render_traceback_(self):
        return [f"CheckError: {self}"]


class _CallTimeout(BaseException):
    """Raised inside a call that takes too long: args[0] is "cpu" or "wall"."""


def _raise_timeout(signum, frame):
    raise _CallTimeout("cpu" if signum == signal.SIGPROF else "wall")


def unpack(text):
    """base64 text of a zlib-compressed .npy file -> float64 array."""
    raw = zlib.decompress(base64.b64decode(text))
    return np.load(io.BytesIO(raw), allow_pickle=False)


@contextlib.contextmanager
def _time_limit(seconds):
    """Raise _CallTimeout("cpu") after the given seconds of this process's CPU time
    (ITIMER_PROF: the same on a busy machine as on an idle one), or _CallTimeout("wall") after
    CALL_WALL_FACTOR times as long on the clock (ITIMER_REAL: a call that waits). Timers that
    were running before are put back with what is left of them. No limit where there is no
    setitimer (Windows: nbgrader's cell timeout is the limit)."""
    if not hasattr(signal, "setitimer"):
        yield
        return
    clocks = (
        (signal.ITIMER_PROF, signal.SIGPROF, seconds, time.process_time),
        (signal.ITIMER_REAL, signal.SIGALRM, seconds * CALL_WALL_FACTOR, time.monotonic),
    )
    saved = []
    try:
        for timer, signum, limit, clock in clocks:
            handler = signal.signal(signum, _raise_timeout)
            saved.append((timer, signum, handler, clock(), clock, signal.setitimer(timer, limit)))
        yield
    finally:
        for timer, signum, handler, start, clock, (left, interval) in reversed(saved):
            signal.setitimer(timer, 0)
            signal.signal(signum, handler)
            if left > 0:  # a timer that ran before this call: what is left of it
                signal.setitimer(timer, max(left - (clock() - start), 1e-3), interval)


class _Shortcut(BaseException):
    """Raised when a call reaches a library routine that does the job of the exercise."""


# Library routines that would do the student's job, by the source file of their Python code
# (a call is recognised whatever name it was imported under) and by where they are bound.
_SHORTCUT_FILES = (
    (os.path.join("scipy", "linalg", "_matfuncs"), "scipy.linalg"),
    (os.path.join("scipy", "sparse", "linalg", "_expm_multiply"), "scipy.sparse.linalg"),
    (os.path.join("scipy", "sparse", "linalg", "_matfuncs"), "scipy.sparse.linalg"),
    (os.path.join("scipy", "spatial", "transform") + os.sep, "scipy.spatial.transform"),
    (os.path.join("mpmath", "matrices", "calculus"), "mpmath"),
    (os.path.join("sympy", "algebras", "quaternion"), "SymPy's Quaternion"),
)
_SHORTCUT_ATTRIBUTES = {
    "scipy.linalg": ("expm", "logm", "funm", "expm_frechet", "sqrtm", "cosm", "sinm"),
    "scipy.linalg._matfuncs": ("expm", "logm", "funm", "expm_frechet", "sqrtm", "cosm", "sinm"),
    "scipy.sparse.linalg": ("expm", "expm_multiply"),
    "scipy.spatial.transform": ("Rotation", "Slerp", "RotationSpline"),
    "scipy.spatial.transform._rotation": ("Rotation",),
}
_SYMPY_MATRIX = os.path.join("sympy", "matrices") + os.sep
# SymPy's frames and coordinate systems rotate about an axis by Rodrigues' formula.
_SYMPY_ORIENTERS = (
    (os.path.join("sympy", "physics", "vector", "frame.py"), "orient", "ReferenceFrame"),
    (os.path.join("sympy", "vector", "coordsysrect.py"), "orient_new", "CoordSys3D"),
    (os.path.join("sympy", "vector", "orienters.py"), "", "sympy.vector's orienters"),
)


def _shortcut_of(code):
    """The public name of a forbidden routine whose code object this is, or None."""
    filename = code.co_filename
    for fragment, prefix, owner in _SYMPY_ORIENTERS:
        if filename.endswith(fragment) and code.co_name.startswith(prefix):
            return f"SymPy's {owner}.{code.co_name}" if prefix else f"SymPy's {owner}"
    for fragment, package in _SHORTCUT_FILES:
        if fragment in filename:
            if package == "scipy.spatial.transform":
                return f"{package}.{code.co_qualname}"
            if package == "SymPy's Quaternion":
                return package
            return f"{package}.{code.co_name}"
    if _SYMPY_MATRIX in filename and code.co_name in ("exp", "log"):
        return f"SymPy's Matrix.{code.co_name}"
    return None


class _Tripwire:
    """Stands in for a forbidden routine during a call: any use of it is recorded."""

    def __init__(self, label, found):
        self._label, self._found = label, found

    def _fire(self):
        self._found.append(f"calls {self._label}")
        raise _Shortcut(self._label)

    def __call__(self, *args, **kwargs):
        self._fire()

    def __getattr__(self, name):
        self._fire()


@contextlib.contextmanager
def _no_shortcuts(func, found):
    """While func runs: calls of forbidden routines raise _Shortcut and are listed in found.

    Three layers: a profile hook that recognises the routines' own code (any alias, any
    import), tripwires in place of the routines in the modules already imported, and
    tripwires in place of names bound to them in the student's namespace (e.g. by
    `from scipy.linalg import expm`). Everything is put back afterwards.
    """
    originals = {}
    for module_name, names in _SHORTCUT_ATTRIBUTES.items():
        module = sys.modules.get(module_name)
        for name in names if module is not None else ():
            if name in vars(module):
                originals[(module, name)] = vars(module)[name]
    matrix_base = getattr(sys.modules.get("sympy.matrices.matrixbase"), "MatrixBase", None)
    for name in ("exp", "log") if matrix_base is not None else ():
        originals[(matrix_base, name)] = vars(matrix_base)[name]
    labels = {}
    for (owner, name), value in originals.items():
        where = "SymPy's Matrix" if owner is matrix_base else owner.__name__
        labels.setdefault(id(value), f"{where}.{name}")  # the public module comes first
    namespace = getattr(func, "__globals__", {})
    bound = {
        key: value
        for key, value in namespace.items()
        if id(value) in labels and not key.startswith("__")
    }

    def profile(frame, event, arg):
        if event == "call":
            label = _shortcut_of(frame.f_code)
            if label is not None:
                found.append(f"calls {label}")
                raise _Shortcut(label)

    try:
        for (owner, name), value in originals.items():
            setattr(owner, name, _Tripwire(labels[id(value)], found))
        for key, value in bound.items():
            namespace[key] = _Tripwire(labels[id(value)], found)
        threading.setprofile(profile)
        sys.setprofile(profile)
        yield
        if sys.getprofile() is not profile and not found:
            found.append("calls sys.setprofile")
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
        for (owner, name), value in originals.items():
            setattr(owner, name, value)
        for key, value in bound.items():
            if isinstance(namespace.get(key), _Tripwire):
                namespace[key] = value


def _guarded(func, arg, seconds, watched=None, quiet=False):
    """Return (value, problem): func(arg) under a time limit, warnings and stderr captured
    (stdout too when quiet). With watched (the student's function), a call that reaches a
    forbidden library routine is a problem too."""
    found = []
    watch = contextlib.nullcontext() if watched is None else _no_shortcuts(watched, found)
    out = contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext()
    try:
        with warnings.catch_warnings(record=True), contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("always")
            with out, _time_limit(seconds), watch:
                value = func(arg)
    except _CallTimeout as timeout:
        if timeout.args == ("wall",):
            wall = seconds * CALL_WALL_FACTOR
            return None, f"did not return within {wall:g} s on the clock (is it waiting?)"
        return None, f"did not return within {seconds:g} s of CPU time (an endless loop?)"
    except _Shortcut:
        pass  # reported below
    except Exception as error:  # the student's exception is the finding, not a crash
        if not found:
            return None, f"raised {type(error).__name__}: {error}"[:2000]
    if found:
        return None, found[0]
    return value, None


def _call(func, x, quiet=False):
    """Return (value, problem): func(x) as a finite float array, or what went wrong."""

    def as_array(arg):
        return np.asarray(func(arg), dtype=float)

    value, problem = _guarded(
        as_array, np.array(x, dtype=float), CALL_TIME_LIMIT, watched=func, quiet=quiet
    )
    if problem is not None:
        return None, problem
    if not np.all(np.isfinite(value)):
        return None, "returned NaN or infinity"
    return value, None


def _collect(func, inputs, quiet=False):
    """(value, problem) of func on each input, in order; stops at an endless loop or a
    forbidden routine (one is enough)."""
    results = []
    for x in np.asarray(inputs, dtype=float):
        value, problem = _call(func, x, quiet)
        results.append((value, problem))
        if problem is not None and problem.startswith(("did not return", "calls ")):
            break
    return results


def _verdicts(func, arguments, seconds, quiet=False):
    """(value, problem) of func on each argument. NumPy's and SymPy's True and False count as
    bools; any other value that is not a bool becomes a text that says what it is."""
    results = []
    for argument in arguments:
        value, problem = _guarded(func, argument, seconds, quiet=quiet)
        if problem is None and isinstance(value, (np.bool_, sp.logic.boolalg.BooleanAtom)):
            value = bool(value)
        if problem is None and not isinstance(value, bool):
            value = f"{value!r:.150} (of type {type(value).__name__}, not a bool)"
        results.append((value, problem))
        if problem is not None and problem.startswith("did not return"):
            break
    return results


def check(name, regime, func, inputs, expected, *, atol, rtol=0.0, either_sign=None, hint=""):
    """Visible test: compare func(x) with the expected value for every input x (see compare)."""
    results = _collect(func, inputs)
    message = compare(name, regime, inputs, results, expected, atol=atol, rtol=rtol,
                      either_sign=either_sign, hint=hint)  # fmt: skip
    if message is not None:
        raise CheckError(message)
    print(pass_line(name, regime, len(inputs)))


def check_verdicts(name, regime, func, cases, *, seconds=30.0, hint=""):
    """Visible test: func(argument) must be the expected True or False for each
    (label, argument, expected)."""
    results = _verdicts(func, [argument for _label, argument, _want in cases], seconds)
    labels, wanted = [c[0] for c in cases], [c[2] for c in cases]
    message = compare_verdicts(name, regime, labels, results, wanted, hint=hint)
    if message is not None:
        raise CheckError(message)
    print(pass_line(name, regime, len(cases), verdicts=True))


def _publish(payload):
    """Send the results to the grader, as one output of the running cell."""
    from IPython.display import display

    display({RESULTS_MIME: payload}, raw=True)


def report(grade_id, func, inputs):
    """Graded test: call func on each input and send what it returned to the grader, which
    compares it with the reference outside this kernel. Text printed inside func is dropped."""
    results = _collect(func, inputs, quiet=True)
    rows = [[None if value is None else value.tolist(), problem] for value, problem in results]
    _publish({"grade_id": grade_id, "results": rows})
    print(f"{grade_id}: the results for {len(results)} inputs were sent to the grader.")


def report_verdicts(grade_id, func, cases, *, seconds=30.0):
    """Graded test: func(argument) for each (label, argument); the verdicts go to the grader."""
    results = _verdicts(func, [argument for _label, argument in cases], seconds, quiet=True)
    _publish({"grade_id": grade_id, "results": [list(row) for row in results]})
    print(f"{grade_id}: {len(results)} verdicts were sent to the grader.")


def _private_copy(namespace):
    """The helpers, rebound to a private copy of this cell's names: a name of yours (np, check,
    unpack, ...) defined later does not change what the graded cells call."""
    private = dict(namespace)

    def rebind(func):
        if isinstance(func, types.FunctionType) and func.__globals__ is namespace:
            copy = types.FunctionType(
                func.__code__, private, func.__name__, func.__defaults__, func.__closure__
            )
            copy.__kwdefaults__ = func.__kwdefaults__
            return copy
        wrapped = getattr(func, "__wrapped__", None)  # contextlib.contextmanager
        if isinstance(wrapped, types.FunctionType) and wrapped.__globals__ is namespace:
            return contextlib.contextmanager(rebind(wrapped))
        return func

    for key, value in namespace.items():
        if isinstance(value, type) and value.__module__ == namespace.get("__name__"):
            for attr, member in list(vars(value).items()):
                if isinstance(member, types.FunctionType):
                    setattr(value, attr, rebind(member))
        else:
            private[key] = rebind(value)
    return private


# The graded cells call these through the module so3_grading, so that a function of yours that
# happens to be called check or report does not change how you are graded.
_private = _private_copy(globals())
sys.modules["so3_grading"] = types.SimpleNamespace(
    **{
        key: _private[key]
        for key in ("check", "check_verdicts", "report", "report_verdicts", "unpack")
    },
    sp=sp,
)
'''


def _checks_code() -> str:
    """The code of grader/checks.py without its docstring and imports (the cell has them)."""
    text = (Path(__file__).resolve().parent / "checks.py").read_text()
    head, sep, body = text.partition("import numpy as np\n")
    if not sep:
        raise RuntimeError("grader/checks.py must import numpy as np before its code")
    return body.strip("\n")


HELPERS = HELPERS_HEAD + "\n" + _checks_code() + "\n" + HELPERS_TAIL


SOLUTION_HAT = '''\
def hat(w):
    """[w]x, the skew-symmetric matrix with hat(w) @ b == np.cross(w, b)."""
    ### BEGIN SOLUTION
    x, y, z = np.asarray(w, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    ### END SOLUTION
'''

SOLUTION_VEE = '''\
def vee(W):
    """The vector w with hat(w) == W, for a skew-symmetric 3x3 matrix W."""
    ### BEGIN SOLUTION
    W = np.asarray(W, dtype=float)
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
    ### END SOLUTION
'''

SOLUTION_EXP = '''\
def exp_so3(w):
    """Rotation matrix exp([w]x) of a rotation vector w = omega * tau (any length)."""
    ### BEGIN SOLUTION
    w = np.asarray(w, dtype=float)
    tau = np.linalg.norm(w)
    # sin(tau)/tau and (1 - cos tau)/tau^2 = (sin(tau/2)/(tau/2))^2 / 2, without 0/0 at tau = 0
    a = np.sinc(tau / np.pi)
    b = 0.5 * np.sinc(tau / (2.0 * np.pi)) ** 2
    W = hat(w)
    return np.eye(3) + a * W + b * (W @ W)
    ### END SOLUTION
'''

SOLUTION_LOG = '''\
def log_so3(R):
    """Rotation vector w = omega * tau of a rotation matrix R, with the angle tau in [0, pi]."""
    ### BEGIN SOLUTION
    R = np.asarray(R, dtype=float)
    a = vee(0.5 * (R - R.T))  # sin(tau) * omega
    s = np.linalg.norm(a)
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    tau = np.arctan2(s, c)
    if c > 0.0:  # tau < pi/2: the skew part is accurate
        return a * (1.0 + s**2 / 6.0 if s < 1e-4 else tau / s)
    # tau >= pi/2: the axis from the symmetric part, v_tau * omega omega^T
    B = 0.5 * (R + R.T) - c * np.eye(3)
    k = int(np.argmax(np.diag(B)))
    omega = B[:, k] / np.linalg.norm(B[:, k])
    if omega @ a < 0.0:
        omega = -omega
    return tau * omega
    ### END SOLUTION
'''

VISIBLE_HAT = """\
# Visible tests of hat (0 points: the graded tests are hidden). They use only worked examples.
a, b = np.array([0.3, -1.2, 2.0]), np.array([1.5, 0.4, -0.7])
check("hat", "on w = (1, 2, 3)", hat, [[1, 2, 3]], [[[0, -3, 2], [3, 0, -1], [-2, 1, 0]]], atol=0)


def hat_times_b(w):
    return hat(w) @ b


check("hat", "hat(a) @ b against np.cross(a, b)", hat_times_b, [a], [np.cross(a, b)], atol=1e-15)
"""

VISIBLE_VEE = """\
# Visible tests of vee (0 points: the graded tests are hidden).
check("vee", "on hat((1, 2, 3))", vee, [[[0, -3, 2], [3, 0, -1], [-2, 1, 0]]], [[1, 2, 3]], atol=0)
W = [[0, -4, -0.25], [4, 0, -0.5], [0.25, 0.5, 0]]
check("vee", "on hat((0.5, -0.25, 4))", vee, [W], [[0.5, -0.25, 4]], atol=0)
"""

VISIBLE_EXP = """\
# Visible tests of exp_so3 (0 points: the graded tests are hidden).
quarter_turn_z = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
check("exp_so3", "at w = 0", exp_so3, [[0, 0, 0]], [np.eye(3)], atol=1e-15)
check("exp_so3", "a quarter turn", exp_so3, [[0, 0, np.pi / 2]], [quarter_turn_z], atol=1e-15)
w = np.array([0.3, -0.5, 0.8])


def rotate_own_axis(v):
    return exp_so3(v) @ v


def gram(v):
    return exp_so3(v).T @ exp_so3(v)


check("exp_so3", "exp_so3(w) @ w == w (the axis is fixed)", rotate_own_axis, [w], [w], atol=1e-14)
check("exp_so3", "R^T R == I", gram, [w], [np.eye(3)], atol=1e-14)
"""

VISIBLE_LOG = """\
# Visible tests of log_so3 (0 points: the graded tests are hidden).
check("log_so3", "at R = I", log_so3, [np.eye(3)], [[0, 0, 0]], atol=1e-15)
quarter_turn_z = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
check("log_so3", "a quarter turn", log_so3, [quarter_turn_z], [[0, 0, np.pi / 2]], atol=1e-14)
w = np.array([0.3, -0.5, 0.8])


def round_trip(v):
    return log_so3(exp_so3(v))


check("log_so3", "log_so3(exp_so3(w)) == w", round_trip, [w], [w], atol=1e-14)
"""

SOLUTION_LEMMA = '''\
def hat_sym(a):
    """[a]x for a SymPy column vector a (shape 3x1), as a SymPy 3x3 Matrix."""
    ### BEGIN SOLUTION
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    ### END SOLUTION


def verify_lemma(hat_fn):
    """True if M = hat_fn(a) obeys M^2 = a a^T - |a|^2 I and M^3 = -|a|^2 M for a symbolic a."""
    ### BEGIN SOLUTION
    a = sp.Matrix(sp.symbols("a1:4", real=True))
    M = sp.Matrix(hat_fn(a))
    norm_sq = (a.T * a)[0, 0]
    square = (M**2 - (a * a.T - norm_sq * sp.eye(3))).applyfunc(sp.expand)
    cube = (M**3 + norm_sq * M).applyfunc(sp.expand)
    return bool(square.is_zero_matrix and cube.is_zero_matrix)
    ### END SOLUTION
'''

VISIBLE_LEMMA = """\
# Visible tests of verify_lemma (0 points: the graded test is hidden).
def zero_map(a):
    return sp.zeros(3, 3)


check_verdicts(
    "verify_lemma",
    "on your hat_sym and on the zero map",
    verify_lemma,
    [("your hat_sym", hat_sym, True), ("the zero map", zero_map, False)],
    hint="hat_sym must be the SymPy form of hat; verify_lemma must expand both differences.",
)
"""

LEMMA_MAPS = """\
def _right(a):
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _minus(a):  # the transpose of the hat map obeys the Lemma too
    return -_right(a)


def _doubled(a):
    return 2 * _right(a)


def _permuted(a):  # skew-symmetric, but the hat of another vector
    return sp.Matrix([[0, -a[1], a[2]], [a[1], 0, -a[0]], [-a[2], a[0], 0]])


def _one_sign_wrong(a):  # not skew-symmetric
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [a[1], a[0], 0]])


def _diagonal(a):
    return sp.diag(a[0], a[1], a[2])
"""

# (label, map defined in LEMMA_MAPS, the verdict verify_lemma must return): the verdicts stay
# with the grader, the notebook has only the maps.
LEMMA_CASES = (
    ("the hat map", "_right", True),
    ("minus the hat map", "_minus", True),
    ("twice the hat map", "_doubled", False),
    ("a hat map with permuted entries", "_permuted", False),
    ("a map with one sign wrong", "_one_sign_wrong", False),
    ("diag(a)", "_diagonal", False),
)

HIDDEN_HEADER = (
    "# Graded (hidden during the exercise): {function} {regime} ({points} point{plural}).\n"
    "# Your function is called here; the grader compares what it returns, outside this kernel.\n"
    "### BEGIN HIDDEN TESTS\n"
    "import so3_grading as grading\n\n"
)


def _header(function: str, regime: str, points: int) -> str:
    plural = "s" if points != 1 else ""
    return HIDDEN_HEADER.format(function=function, regime=regime, points=points, plural=plural)


Results = list[tuple[object, str | None]]
MAX_PROBLEM_CHARS = 2000


class RejectedResultsError(ValueError):
    """What a graded cell sent is not what its own report call sends."""


def results_of(payloads: Sequence[object], grade_id: str, count: int, verdicts: bool) -> Results:
    """The (value, problem) pairs a graded cell sent, checked; RejectedResultsError if malformed.

    payloads are the data of every results output of the cell: there must be exactly one, for
    this grade id, with at most ``count`` rows of ``[value, problem]``; a value is a nested
    list of numbers (or a bool or a text for verdicts), a problem a text.
    """
    if len(payloads) != 1:
        what = "no results" if not payloads else f"{len(payloads)} sets of results"
        raise RejectedResultsError(f"the test cell sent {what} (expected one set)")
    payload = payloads[0]
    if not isinstance(payload, dict) or payload.get("grade_id") != grade_id:
        raise RejectedResultsError("the test cell sent results for another test")
    rows = payload.get("results")
    if not isinstance(rows, list) or len(rows) > count:
        raise RejectedResultsError("the test cell sent more results than it has inputs")
    results: Results = []
    for row in rows:
        if not isinstance(row, list) or len(row) != 2:
            raise RejectedResultsError("the test cell sent results in an unknown form")
        value, problem = row
        if problem is not None:
            if not isinstance(problem, str) or value is not None:
                raise RejectedResultsError("the test cell sent results in an unknown form")
            results.append((None, problem[:MAX_PROBLEM_CHARS]))
        elif verdicts:
            if not isinstance(value, bool | str):
                raise RejectedResultsError("the test cell sent verdicts in an unknown form")
            results.append((value, None))
        else:
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                results.append((None, "returned something that is not an array of numbers"))
                continue
            results.append((array, None))
    return results


@dataclass
class LemmaTest:
    """The graded cell of the SymPy part: verdicts of verify_lemma on hat maps."""

    grade_id: str = "verify_lemma_verdicts"
    function: str = "verify_lemma"
    points: int = 2
    regime: str = "on right and wrong hat maps"
    hint: str = (
        "Both identities must hold for a symbolic a: expand (or simplify) each difference "
        f"and test that every entry is zero; see the course book, chapter {BOOK_SO3}, "
        "the Lemma."
    )
    cases: tuple[tuple[str, str, bool], ...] = LEMMA_CASES

    def source(self) -> str:
        pairs = "".join(f"        ({label!r}, {name}),\n" for label, name, _ in self.cases)
        call = (
            f'grading.report_verdicts(\n    "{self.grade_id}",\n    {self.function},\n'
            f"    [\n{pairs}    ],\n)"
        )
        return (
            _header(self.function, self.regime, self.points)
            + "sp = grading.sp\n\n\n"
            + LEMMA_MAPS
            + "\n\n"
            + call
            + "\n### END HIDDEN TESTS"
        )

    def judge(self, source: str, payloads: Sequence[object], reference: dict) -> str | None:
        """The failure message for what the cell sent, or None if every verdict is right."""
        results = results_of(payloads, self.grade_id, len(self.cases), verdicts=True)
        labels = [label for label, _name, _want in self.cases]
        wanted = [want for _label, _name, want in self.cases]
        return checks.compare_verdicts(
            self.function, self.regime, labels, results, wanted, hint=self.hint
        )

    def pass_line(self) -> str:
        return checks.pass_line(self.function, self.regime, len(self.cases), verdicts=True)


# --------------------------------------------------------------------------------------------
# Hidden tests: inputs, expected values from the reference, tolerances and hints
# --------------------------------------------------------------------------------------------

INPUTS = re.compile(r'grading\.unpack\("([A-Za-z0-9+/=]+)"\)')


@dataclass
class HiddenTest:
    """One graded cell: a function called on one regime of inputs.

    The cell holds the inputs only. The grader computes the expected values from the inputs
    in the released cell with the reference module and compares (``judge``).
    """

    grade_id: str
    function: str
    points: int
    regime: str
    inputs: np.ndarray
    atol: float
    rtol: float = 0.0
    either_sign: np.ndarray | None = None
    hint: str = ""

    def source(self) -> str:
        call = (
            f'grading.report(\n    "{self.grade_id}",\n    {self.function},\n'
            f'    grading.unpack("{pack(self.inputs)}"),\n)'
        )
        return _header(self.function, self.regime, self.points) + call + "\n### END HIDDEN TESTS"

    def judge(self, source: str, payloads: Sequence[object], reference: dict) -> str | None:
        """The failure message for what the cell sent, or None if every input passes.

        The inputs are read from ``source``, the released text of the cell (as the gradebook
        holds it), and the expected values computed from them with ``reference[function]``.
        Inputs that are not those of this catalogue (other shape or values, ``same_inputs``)
        raise RuntimeError: the assignment changed after the release.
        """
        found = INPUTS.findall(source)
        inputs = unpack(found[0]) if len(found) == 1 else None
        if inputs is None or not same_inputs(inputs, self.inputs):
            raise RuntimeError(
                f"the released test cell {self.grade_id} does not match grader/make_assignment.py"
                " (changed after the release?): release the assignment again"
            )
        results = results_of(payloads, self.grade_id, len(inputs), verdicts=False)
        expected = np.array([reference[self.function](x) for x in inputs])
        return checks.compare(
            self.function,
            self.regime,
            inputs,
            results,
            expected,
            atol=self.atol,
            rtol=self.rtol,
            either_sign=self.either_sign,
            hint=self.hint,
        )

    def pass_line(self) -> str:
        return checks.pass_line(self.function, self.regime, len(self.inputs))


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random unit vectors, none close to a coordinate axis (all entries >= 0.15 in size)."""
    out = []
    while len(out) < n:
        v = rng.normal(size=3)
        v /= np.linalg.norm(v)
        if np.min(np.abs(v)) >= 0.15:
            out.append(v)
    return np.array(out)


def pi_rotation(axis: Sequence[float]) -> np.ndarray:
    """The half turn 2 omega omega^T - I about a unit axis (exactly symmetric)."""
    omega = np.asarray(axis, dtype=float)
    omega = omega / np.linalg.norm(omega)
    return 2.0 * np.outer(omega, omega) - np.eye(3)


def hidden_tests(hat, vee, exp_so3, log_so3) -> list[HiddenTest]:
    """Every hidden test, with inputs from a fixed seed and expected values from the reference."""
    rng = np.random.default_rng(SEED)
    axes = unit_vectors(rng, 40)
    tests: list[HiddenTest] = []

    # hat
    generic = rng.normal(size=(12, 3)) * rng.choice([0.1, 1.0, 7.0], size=(12, 1))
    tests.append(
        HiddenTest(
            "hat_generic",
            "hat",
            2,
            "for generic vectors",
            generic,
            atol=0.0,
            rtol=1e-15,
            hint=f"[w]x b must equal w x b; see the course book, chapter {BOOK_SO3}.",
        )
    )
    special = np.array(
        [
            [0, 0, 0],
            [1, 0, 0],
            [0, 1, 0],
            [0, 0, 1],
            [-2, 5, -3],
            [1e-300, -2e-300, 3e-300],
            [1e200, -3e150, 2e100],
        ]
    )
    tests.append(
        HiddenTest(
            "hat_special",
            "hat",
            1,
            "for zero, coordinate, integer, tiny and huge vectors",
            special,
            atol=0.0,
            rtol=1e-15,
            hint=f"See the course book, chapter {BOOK_SO3}, the hat map.",
        )
    )

    # vee
    w = rng.normal(size=(12, 3)) * rng.choice([0.1, 1.0, 7.0], size=(12, 1))
    tests.append(
        HiddenTest(
            "vee_generic",
            "vee",
            2,
            "for generic skew-symmetric matrices",
            np.array([hat(v) for v in w]),
            atol=0.0,
            rtol=1e-15,
            hint=f"vee reads the entries (2,1), (0,2), (1,0) of hat(w); "
            f"see the course book, chapter {BOOK_SO3}.",
        )
    )
    w = rng.normal(size=(6, 3))
    noisy = np.array([hat(v) + 1e-14 * rng.normal(size=(3, 3)) for v in w])
    tests.append(
        HiddenTest(
            "vee_rounding",
            "vee",
            1,
            "for skew-symmetric matrices with rounding noise (1e-14)",
            noisy,
            atol=1e-13,
            hint="vee must not fail on matrices skew-symmetric up to rounding.",
        )
    )

    # exp_so3
    angles = rng.uniform(0.05, np.pi - 0.05, size=16)
    tests.append(
        HiddenTest(
            "exp_so3_generic",
            "exp_so3",
            3,
            "for generic rotation vectors (angles 0.05 to pi - 0.05)",
            axes[:16] * angles[:, None],
            atol=1e-13,
            hint=f"w = omega tau has length tau, not 1: divide by |w| (or use the "
            f"non-unit form); see the course book, chapter {BOOK_RODRIGUES}.",
        )
    )
    tiny = np.array([0.0, 1e-300, 1e-200, 1e-12, 1e-8, 1e-5])
    tiny_w = np.array(axes[16:22] * tiny[:, None])
    tiny_w[0] = 0.0
    tests.append(
        HiddenTest(
            "exp_so3_tiny",
            "exp_so3",
            2,
            "for tiny angles (|w| = 0, 1e-300 ... 1e-5)",
            tiny_w,
            atol=1e-15,
            hint=f"sin(tau)/tau and (1 - cos tau)/tau^2 are 0/0 at tau = 0: use their "
            f"series (or another form without division) for small tau; "
            f"see the course book, chapter {BOOK_RODRIGUES}.",
        )
    )
    near = np.pi + np.array([-1e-4, -1e-8, 0.0, 1e-8, 1e-4, np.pi])
    tests.append(
        HiddenTest(
            "exp_so3_near_pi",
            "exp_so3",
            1,
            "for angles near pi and 2 pi",
            axes[22:28] * near[:, None],
            atol=1e-13,
            hint=f"See the course book, chapter {BOOK_RODRIGUES}.",
        )
    )
    large = np.array([0.3, 2.5, 4.0, 10.0, 100.0, 1e3, 1e4])
    tests.append(
        HiddenTest(
            "exp_so3_large",
            "exp_so3",
            2,
            "for rotation vectors of non-unit and large length (0.3 ... 1e4)",
            axes[28:35] * large[:, None],
            atol=1e-10,
            hint=f"exp must take any rotation vector: the angle is |w|, the axis "
            f"w / |w|; see the course book, chapter {BOOK_RODRIGUES}.",
        )
    )

    # log_so3
    angles = rng.uniform(0.05, np.pi - 0.05, size=16)
    axes = unit_vectors(rng, 40)
    rotations = np.array([exp_so3(v) for v in axes[:16] * angles[:, None]])
    tests.append(
        HiddenTest(
            "log_so3_generic",
            "log_so3",
            3,
            "for generic rotations (angles 0.05 to pi - 0.05)",
            rotations,
            atol=1e-11,
            hint=f"With a = vee((R - R^T)/2) = sin(tau) omega and c = (tr R - 1)/2 = "
            f"cos(tau), the angle in radians is tau = atan2(|a|, c) (accurate at every angle, "
            f"unlike arccos(c)) and w = a tau / sin(tau); see the course book, chapter "
            f"{BOOK_LOG}.",
        )
    )
    tiny = np.array([0.0, 1e-300, 1e-200, 1e-12, 1e-8])
    rotations = np.array([exp_so3(v) for v in axes[16:21] * tiny[:, None]])
    tests.append(
        HiddenTest(
            "log_so3_tiny",
            "log_so3",
            2,
            "for tiny angles (0, 1e-300 ... 1e-8)",
            rotations,
            atol=1e-18,
            rtol=1e-7,
            hint=f"Near tau = 0, tau/sin(tau) is 0/0 and arccos loses half the digits: "
            f"use tau/sin tau = 1 + tau^2/6 + ... with sin(tau) omega from the skew "
            f"part; see the course book, chapter {BOOK_LOG}.",
        )
    )
    gaps = np.array([1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14])
    rotations = np.array([exp_so3(v) for v in axes[21:27] * (np.pi - gaps)[:, None]])
    tests.append(
        HiddenTest(
            "log_so3_near_pi",
            "log_so3",
            3,
            "for rotations within 1e-4 ... 1e-14 of pi",
            rotations,
            atol=1e-7,
            hint=f"Near pi, dividing by 2 sin(tau) divides two tiny numbers: take the "
            f"axis from the symmetric part (R + R^T)/2 - cos(tau) I = (1 - cos tau) omega "
            f"omega^T instead (not (R + I)/2, which equals omega omega^T only at tau = pi): "
            f"its column of largest diagonal entry, normalized, with the sign that makes "
            f"a . omega = sin(tau) > 0 for a = vee((R - R^T)/2); see the course book, "
            f"chapter {BOOK_LOG}.",
        )
    )
    half_turns = np.array(
        [
            pi_rotation(axis)
            for axis in [
                [1, 0, 0],
                [0, 1, 0],
                [0, 0, 1],
                [1, 1, 0],
                [2, 3, 6],
                [-1, 2, 2],
                *axes[27:31],
            ]
        ]
    )
    tests.append(
        HiddenTest(
            "log_so3_at_pi",
            "log_so3",
            2,
            "for rotations by exactly pi (either sign of the axis accepted)",
            half_turns,
            atol=1e-7,
            either_sign=np.ones(len(half_turns), dtype=bool),
            hint=f"At tau = pi, sin(tau) = 0 and R is symmetric: omega omega^T = (R + I)/2, "
            f"so omega is a nonzero column of (R + I)/2, normalized; see the course "
            f"book, chapter {BOOK_LOG}.",
        )
    )
    noisy = [
        np.eye(3) + np.diag([2e-16, 4e-16, 4e-16]),  # trace slightly above 3
        np.eye(3) * (1.0 + 1e-15),
        pi_rotation([1, 2, 2]) * (1.0 + 2e-15),  # trace slightly below -1
        pi_rotation(axes[31]) * (1.0 + 4e-16),
        pi_rotation([0, 0, 1]) - np.diag([0.0, 0.0, 3e-16]),
    ]
    sign_free = [False, False, True, True, True]
    for axis, angle in zip(axes[32:37], [0.3, 1.2, 2.0, 2.9, np.pi - 1e-9], strict=True):
        noisy.append(exp_so3(axis * angle) + 1e-15 * rng.normal(size=(3, 3)))
        sign_free.append(False)
    tests.append(
        HiddenTest(
            "log_so3_rounding",
            "log_so3",
            2,
            "for rotations with rounding noise (trace slightly outside [-1, 3])",
            np.array(noisy),
            atol=1e-7,
            either_sign=np.array(sign_free),
            hint=f"Rounding can put (tr R - 1)/2 just outside [-1, 1], where arccos is NaN: "
            f"clip it (or use arctan2); see the course book, chapter {BOOK_LOG}.",
        )
    )

    return tests


def reference_functions() -> dict[str, Callable]:
    """The reference implementations of the graded functions, from ``solutions/``."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from solutions import exp_so3, hat, log_so3, vee

    return {"hat": hat, "vee": vee, "exp_so3": exp_so3, "log_so3": log_so3}


def all_tests() -> list[HiddenTest | LemmaTest]:
    """Every graded test of the assignment, in the notebook's order per function."""
    reference = reference_functions()
    functions = (reference[name] for name in ("hat", "vee", "exp_so3", "log_so3"))
    return [*hidden_tests(*functions), LemmaTest()]


# --------------------------------------------------------------------------------------------
# The notebook
# --------------------------------------------------------------------------------------------


def _meta(
    grade_id: str,
    *,
    solution: bool = False,
    grade: bool = False,
    locked: bool = False,
    points: int | None = None,
) -> dict:
    meta = {
        "grade": grade,
        "grade_id": grade_id,
        "locked": locked,
        "schema_version": 3,
        "solution": solution,
    }
    if grade:
        meta["points"] = points or 0
    return {"nbgrader": meta}


def markdown(cell_id: str, text: str) -> nbformat.NotebookNode:
    cell = nbformat.v4.new_markdown_cell(text, metadata=_meta(cell_id, locked=True))
    cell.id = cell_id
    return cell


def code(cell_id: str, text: str, **meta: object) -> nbformat.NotebookNode:
    cell = nbformat.v4.new_code_cell(text.rstrip("\n"), metadata=_meta(cell_id, **meta))
    cell.id = cell_id
    return cell


INTRO = """\
# Exercise: the exponential and the logarithm of SO(3)

You write four functions in plain NumPy, each taking a single input, and (part 4) a SymPy
check of the Lemma. Notation as in the book: a rotation vector $w = \\omega\\tau$ (unit axis
$\\omega$, angle $\\tau = \\lVert w\\rVert$), $W = [\\omega]_\\times$.

| function | input | output | book chapter |
| --- | --- | --- | --- |
| `hat(w)` | vector, shape (3,) | skew-symmetric $[w]_\\times$, shape (3, 3) | {so3} |
| `vee(W)` | skew-symmetric matrix, shape (3, 3) | the vector $w$ with `hat(w) == W` | {so3} |
| `exp_so3(w)` | rotation vector, any length | rotation matrix, shape (3, 3) | {rod} |
| `log_so3(R)` | rotation matrix, shape (3, 3) | rotation vector, angle in $[0, \\pi]$ | {log} |
| `verify_lemma(hat_fn)` | a SymPy hat map | `True` if the Lemma holds for it | {so3} |

**Points: {total} in total** ({per_function}).

Each function is graded on its own, on several kinds of input (generic, tiny angles, angles
near and at $\\pi$, long rotation vectors, matrices with rounding noise); the graded tests are
hidden. The visible test cells after each function check worked examples only (0 points):
passing them is necessary, not sufficient.

Rules: write your code in the answer cells (replace `raise NotImplementedError()`), use NumPy
only (SymPy in part 4; no SciPy, no `solutions` module), do not rename the functions, and do
not edit the read-only cells. A function that does not return within a few seconds, returns
NaN or raises an exception fails the test that called it. Warnings alone cost nothing.

Before you submit, restart the kernel and run all cells, then run `nbgrader validate
so3_exp_log.ipynb` in a terminal (see the last cell).
"""

PART_HAT = """\
## 1. The hat map and its inverse

Read the chapter {so3} of the course book: its section "The hat map" defines $[w]_\\times$ by
$[w]_\\times b = w \\times b$ for every $b$. Write `hat(w)` and its inverse `vee(W)`, which reads
the three independent entries of a skew-symmetric matrix back into a vector (for an input that
is skew-symmetric only up to rounding, averaging each pair of entries is a good choice).
"""

PART_EXP = """\
## 2. The exponential: Rodrigues' formula

Read the chapter {rod}, including its section "A vector of any length". For $w = \\omega\\tau$,

$$
\\exp([w]_\\times) = I + \\sin\\tau\\, W + (1 - \\cos\\tau)\\, W^2, \\qquad W = [\\omega]_\\times.
$$

Your `exp_so3(w)` must work for every $w$: $w = 0$, tiny angles (from $10^{{-300}}$ up),
angles near and beyond $\\pi$, and long vectors ($\\lVert w\\rVert = 10^4$). Watch the divisions
by $\\tau$.
"""

PART_LOG = """\
## 3. The logarithm

Read the chapter {log}. `log_so3(R)` returns the rotation vector $\\tau\\omega$ with
$\\tau \\in [0, \\pi]$. The textbook formula

$$
\\tau = \\arccos\\frac{{\\operatorname{{tr}} R - 1}}{{2}}, \\qquad
[\\omega]_\\times = \\frac{{R - R^\\top}}{{2\\sin\\tau}}
$$

fails in four places that the hidden tests visit: tiny angles ($0/0$), angles near $\\pi$ (the
axis is lost to rounding), exactly $\\pi$ ($\\sin\\tau = 0$; either sign of the axis is accepted
there), and matrices whose trace lies slightly outside $[-1, 3]$ by rounding. Handle each.
"""

PART_LEMMA = """\
## 4. The Lemma, with SymPy

The chapter {so3} states the Lemma: for every $a \\in \\mathbb{{R}}^3$,

$$
[a]_\\times^2 = a a^\\top - \\lVert a\\rVert^2 I, \\qquad
[a]_\\times^3 = -\\lVert a\\rVert^2 [a]_\\times.
$$

Write `hat_sym(a)`, the hat map for a SymPy column vector `a` (a 3×1 `sp.Matrix`), and
`verify_lemma(hat_fn)`, which takes any function like `hat_sym` and returns `True` if both
identities hold for a symbolic vector (symbols `a1, a2, a3`) and `False` otherwise: expand or
simplify each difference and check that it is the zero matrix. SymPy is imported as `sp` in the
first code cell. The hidden test gives `verify_lemma` right and wrong maps.
"""

OUTRO = """\
## Before you submit

1. *Kernel → Restart & Run All*, and read the messages of the visible tests.
2. In a terminal, in the folder of this notebook: `nbgrader validate so3_exp_log.ipynb`.
"""


def build_notebook(tests: list[HiddenTest | LemmaTest]) -> nbformat.NotebookNode:
    """The source notebook: instructions, answer cells, visible and hidden test cells."""
    total = sum(test.points for test in tests)
    per_function = {}
    for test in tests:
        per_function[test.function] = per_function.get(test.function, 0) + test.points
    books = {"so3": BOOK_SO3, "rod": BOOK_RODRIGUES, "log": BOOK_LOG}
    intro = INTRO.format(
        total=total,
        per_function=", ".join(f"`{name}` {points}" for name, points in per_function.items()),
        **books,
    )
    by_function = {name: [t for t in tests if t.function == name] for name in per_function}

    def graded(name: str) -> list[nbformat.NotebookNode]:
        return [
            code(t.grade_id, t.source(), grade=True, locked=True, points=t.points)
            for t in by_function[name]
        ]

    cells = [
        markdown("intro", intro),
        code("grading_helpers", HELPERS, locked=True),
        markdown("part_hat", PART_HAT.format(**books)),
        code("hat_answer", SOLUTION_HAT, solution=True),
        code("hat_visible", VISIBLE_HAT, grade=True, locked=True, points=0),
        *graded("hat"),
        code("vee_answer", SOLUTION_VEE, solution=True),
        code("vee_visible", VISIBLE_VEE, grade=True, locked=True, points=0),
        *graded("vee"),
        markdown("part_exp", PART_EXP.format(**books)),
        code("exp_so3_answer", SOLUTION_EXP, solution=True),
        code("exp_so3_visible", VISIBLE_EXP, grade=True, locked=True, points=0),
        *graded("exp_so3"),
        markdown("part_log", PART_LOG.format(**books)),
        code("log_so3_answer", SOLUTION_LOG, solution=True),
        code("log_so3_visible", VISIBLE_LOG, grade=True, locked=True, points=0),
        *graded("log_so3"),
        markdown("part_lemma", PART_LEMMA.format(**books)),
        code("verify_lemma_answer", SOLUTION_LEMMA, solution=True),
        code("verify_lemma_visible", VISIBLE_LEMMA, grade=True, locked=True, points=0),
        *graded("verify_lemma"),
        markdown("outro", OUTRO),
    ]
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata = {
        "kernelspec": {
            "display_name": "Python 3 (ipykernel)",
            "language": "python",
            "name": "python3",
        },
        "language_info": {"name": "python"},
    }
    nbformat.validate(nb)
    return nb


SOLUTIONS = (SOLUTION_HAT, SOLUTION_VEE, SOLUTION_EXP, SOLUTION_LOG, SOLUTION_LEMMA)


def failed_checks(
    tests: list[HiddenTest | LemmaTest], solutions: Sequence[str] = SOLUTIONS
) -> list[str]:
    """Messages of the hidden tests that the given answer code fails, judged as the grader
    judges them: each graded cell's text runs here (no kernel) and what it sends is compared
    with the reference."""
    namespace: dict = {"__name__": "__main__"}
    exec(HELPERS, namespace)  # this script's own cell texts
    for answer in solutions:
        exec(answer, namespace)
    sent: list[object] = []
    grading = sys.modules["so3_grading"]
    for helper in (grading.report, grading.report_verdicts):
        helper.__globals__["_publish"] = sent.append
    reference = reference_functions()
    failures = []
    for test in tests:
        sent.clear()
        with contextlib.redirect_stdout(io.StringIO()):
            exec(test.source(), namespace)
        message = judge(test, test.source(), list(sent), reference)
        if message is not None:
            failures.append(f"{test.grade_id}: {message}")
    return failures


def judge(
    test: HiddenTest | LemmaTest, source: str, payloads: Sequence[object], reference: dict
) -> str | None:
    """The failure message of a graded cell from what it sent (malformed results fail), or
    None when it passes."""
    try:
        return test.judge(source, payloads, reference)
    except RejectedResultsError as problem:
        return rejection(test, problem)


def rejection(test: HiddenTest | LemmaTest, problem: RejectedResultsError) -> str:
    """The message for results the grader refuses to judge, e.g. sent twice."""
    return f"{test.function}: {test.regime}: results rejected: {problem}; 0 points."


def generate() -> nbformat.NotebookNode:
    """The notebook as this script writes it.

    Before the notebook is built, the notebook's own solution is run against the hidden tests
    and judged with the reference ``solutions``: the two must agree, or this raises
    RuntimeError.
    """
    tests = all_tests()
    failures = failed_checks(tests)
    if failures:
        raise RuntimeError(
            "the notebook's solution fails hidden tests judged with the reference "
            "solutions/ (one of the two is wrong):\n" + "\n".join(failures)
        )
    return build_notebook(tests)


BLOB = re.compile(r'unpack\(\\?"([A-Za-z0-9+/=]+)\\?"\)')  # in cell text or JSON


def differences(committed: str, generated: str, rtol: float = SAME_INPUTS_RTOL) -> list[str]:
    """How two notebook texts differ, with embedded arrays compared to rtol.

    Everything but the embedded arrays must be equal character for character; the arrays must
    be the same inputs (``same_inputs``: equal shapes, agreement to ``rtol``).
    """
    if committed == generated:
        return []
    if BLOB.sub("blob(...)", committed) != BLOB.sub("blob(...)", generated):
        return ["the notebooks differ outside the embedded arrays"]
    found = []
    for k, (a, b) in enumerate(zip(BLOB.findall(committed), BLOB.findall(generated), strict=True)):
        x, y = unpack(a), unpack(b)
        if not same_inputs(x, y, rtol):
            found.append(f"embedded array {k} differs")
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only compare with the file")
    args = parser.parse_args(argv)
    text = nbformat.writes(generate())
    if args.check:
        current = NOTEBOOK.read_text() if NOTEBOOK.exists() else ""
        found = differences(current, text)
        if found:
            print(
                f"{NOTEBOOK.relative_to(ROOT)} is stale ({'; '.join(found)}): "
                "run python grader/make_assignment.py"
            )
            return 1
        print(f"{NOTEBOOK.relative_to(ROOT)} is up to date")
        return 0
    NOTEBOOK.parent.mkdir(parents=True, exist_ok=True)
    NOTEBOOK.write_text(text)
    print(f"wrote {NOTEBOOK.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
