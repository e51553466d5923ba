"""Test helpers of the course's notebooks (read-only; released beside the student notebook).

They call your functions and compare what they return; they hold no solution and no expected
value of a graded test. Each call of one of your functions may compute for at most
``CALL_TIME_LIMIT`` seconds of CPU time (2 s, or what the environment variable
``SO3_CALL_TIME_LIMIT`` says: the grader may set it) and, waiting included, at most
``CALL_WALL_FACTOR`` times as long on the clock. Warnings and text printed to stderr inside
your functions are captured, so they cannot fail a test by themselves (NaN, an exception or a
wrong number does).
A call that uses a library routine doing the job of the exercise (SciPy's expm/logm,
scipy.spatial.transform's Rotation, mpmath's expm/logm, SymPy's Matrix.exp/log, Quaternion or
frame rotations) fails the test, however the routine was imported.

- ``check`` and ``check_verdicts``: the visible tests, compared here, in your kernel;
- ``report`` and ``report_verdicts``: the graded tests. They only call your functions (on the
  inputs the grader provides while grading) and send what came back to the grader, which
  compares it with the reference outside your kernel, with ``compare`` and
  ``compare_verdicts`` of this module.

A result row is ``[value, None]`` or ``[None, problem]``, where ``problem`` is a dict with a
``kind`` (one of ``PROBLEM_KINDS``) and a ``text`` (what went wrong, in words).
Only NumPy and the standard library are needed (SymPy for the verdicts, if it is imported).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import sys
import textwrap
import threading
import time
import warnings

import numpy as np

# The environment variable that sets CALL_TIME_LIMIT (the grader passes it into the kernel).
CALL_TIME_SETTING = "SO3_CALL_TIME_LIMIT"
CALL_TIME_DEFAULT = 2.0


def seconds_from_env(name: str, default: float) -> float:
    """A positive, finite number of seconds from the environment variable ``name``, or
    ``default`` when it is unset or empty."""
    raw = os.environ.get(name, "").strip()
    if not raw:
        return default
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number of seconds, got {raw!r}")
    return value


# seconds of CPU time per call of one of your functions
CALL_TIME_LIMIT = seconds_from_env(CALL_TIME_SETTING, CALL_TIME_DEFAULT)
CALL_WALL_FACTOR = 10  # a call that waits ends after this many times its CPU limit on the clock
LINE_WIDTH = 95
MAX_PROBLEM_CHARS = 2000
# The file, in the notebook's folder, from which the graded tests read their inputs while
# grading (written by the grader from the assignment's catalogue: one array per grade id).
INPUTS_FILE = "grading-inputs.npz"
# Beside the inputs of a test whose function takes several arguments, the file holds their
# shapes (JSON text) under the grade id followed by this suffix; each input row is then the
# arguments raveled and concatenated (``split_arguments``).
ARGUMENTS_SUFFIX = ".arguments"
# Outputs by which the kernel talks to the grader: the results of a graded test, and the
# outcome of a visible test (for the feedback and the report).
RESULTS_MIME = "application/vnd.course-grading.results+json"
CHECK_MIME = "application/vnd.course-grading.check+json"
# What can go wrong in one call: kinds of problem in a result row.
RAISED, TIMEOUT, SHORTCUT, NOT_FINITE = "raised", "timeout", "shortcut", "not_finite"
PROBLEM_KINDS = (RAISED, TIMEOUT, SHORTCUT, NOT_FINITE)
PROFILER_OFF = "sys.setprofile"
MISSING = {"kind": "missing", "text": "was not called"}  # fewer results than inputs
# What kind of failure a failed check had (its worst input), as data for the class report:
# ``failure`` of an outcome is one of these, or "raised <ExceptionType>".
ABOVE_TOLERANCE, NAN_OR_INF, WRONG_SHAPE, TIMED_OUT = (
    "error above tolerance",
    "NaN or infinity",
    "wrong shape",
    "timed out",
)
NOT_CALLED, NOT_AN_ARRAY, USES_SHORTCUT, WRONG_VERDICT = (
    "not called",
    "not an array",
    "library shortcut",
    "wrong verdict",
)
_FAILURE_OF_PROBLEM = {
    TIMEOUT: TIMED_OUT,
    SHORTCUT: USES_SHORTCUT,
    NOT_FINITE: NAN_OR_INF,
    "shape": WRONG_SHAPE,
    "missing": NOT_CALLED,
    "not_array": NOT_AN_ARRAY,
    "wrong": WRONG_VERDICT,
}


class CheckError(AssertionError):
    """A failed check, shown as one message (no traceback)."""

    def _render_traceback_(self) -> list[str]:
        return [f"CheckError: {self}"]


class _CallTimeout(BaseException):
    """Raised inside a call that takes too long: args[0] is "cpu" or "wall"."""


class _Shortcut(BaseException):
    """Raised when a call reaches a library routine that does the job of the exercise."""


def _raise_timeout(signum, frame):
    raise _CallTimeout("cpu" if signum == signal.SIGPROF else "wall")


def problem(kind: str, text: str, **details: str) -> dict:
    """A problem of one call, as sent to the grader: its kind, its text and details."""
    return {"kind": kind, "text": text[:MAX_PROBLEM_CHARS], **details}


@contextlib.contextmanager
def _time_limit(seconds: float):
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
_MATFUNCS = ("expm", "logm", "funm", "expm_frechet", "sqrtm", "cosm", "sinm")
_SHORTCUT_ATTRIBUTES = {
    "scipy.linalg": _MATFUNCS,
    "scipy.linalg._matfuncs": _MATFUNCS,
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


def _shortcut_of(code) -> str | None:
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

    def __init__(self, label: str, found: list[str]) -> None:
        self._label, self._found = label, found

    def _fire(self):
        self._found.append(self._label)
        raise _Shortcut(self._label)

    def __call__(self, *args, **kwargs):
        self._fire()

    def __getattr__(self, name):
        self._fire()


@contextlib.contextmanager
def _no_shortcuts(func, found: list[str]):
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
                found.append(label)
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
            found.append(PROFILER_OFF)
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
        for (owner, name), value in originals.items():
            setattr(owner, name, value)
        for key, value in bound.items():
            if isinstance(namespace.get(key), _Tripwire):
                namespace[key] = value


def _guarded(func, arg, seconds: float, watched=None, quiet: bool = False):
    """Return (value, problem): func(arg) under a time limit, warnings and stderr captured
    (stdout too when quiet). With watched (the student's function), a call that reaches a
    forbidden library routine is a problem too."""
    found: list[str] = []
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
            text = f"did not return within {wall:g} s on the clock (is it waiting?)"
        else:
            text = f"did not return within {seconds:g} s of CPU time (an endless loop?)"
        return None, problem(TIMEOUT, text)
    except _Shortcut:
        pass  # reported below
    except Exception as error:  # the student's exception is the finding, not a crash
        if not found:
            name = type(error).__name__
            return None, problem(RAISED, f"raised {name}: {error}", error=name)
    if found:
        return None, problem(SHORTCUT, f"calls {found[0]}", routine=found[0])
    return value, None


def value_array(value) -> np.ndarray:
    """A function's value as a float array. A tuple or list of arrays of different shapes (a
    function returning several values, e.g. (T, S)) is its elements raveled and concatenated."""
    try:
        return np.asarray(value, dtype=float)
    except ValueError:
        if not isinstance(value, tuple | list):
            raise
        return np.concatenate([np.ravel(np.asarray(part, dtype=float)) for part in value])


def split_arguments(row, shapes) -> tuple:
    """The arguments packed in one input row: consecutive raveled blocks of these shapes (a
    shape () is a float)."""
    row = np.asarray(row, dtype=float).ravel()
    sizes = [math.prod(shape) for shape in shapes]
    if sum(sizes) != row.size:
        raise ValueError(f"an input of {row.size} numbers cannot hold arguments of shapes {shapes}")
    found, start = [], 0
    for shape, size in zip(shapes, sizes, strict=True):
        block = row[start : start + size].reshape(shape)
        found.append(float(block) if block.ndim == 0 else block.copy())
        start += size
    return tuple(found)


def pack_arguments(arguments) -> tuple[np.ndarray, list[list[int]]]:
    """One input row from a tuple of arguments, and their shapes (the inverse of
    ``split_arguments``)."""
    parts = [np.asarray(a, dtype=float) for a in arguments]
    row = np.concatenate([p.ravel() for p in parts]) if parts else np.zeros(0)
    return row, [list(p.shape) for p in parts]


def _call(func, x, quiet: bool = False):
    """Return (value, problem): func(x) as a float array (``value_array``), or what went wrong;
    x a tuple is several arguments, func(*x). A value with NaN or infinite entries is returned
    as it is: ``compare`` fails it, on the part it judges."""
    arguments = x if isinstance(x, tuple) else (np.array(x, dtype=float),)

    def as_array(args):
        return value_array(func(*args))

    value, found = _guarded(as_array, arguments, CALL_TIME_LIMIT, watched=func, quiet=quiet)
    if found is not None:
        return None, found
    return value, None


def _each_input(inputs) -> list:
    """The inputs one by one: a list of tuples (several arguments each) as it is, else the rows
    of a float array."""
    if isinstance(inputs, list | tuple) and inputs and all(isinstance(x, tuple) for x in inputs):
        return list(inputs)
    return list(np.asarray(inputs, dtype=float))


def collect(func, inputs, quiet: bool = False) -> list:
    """(value, problem) of func on each input, in order (an input that is a tuple holds several
    arguments); stops at an endless loop or a forbidden routine (one is enough)."""
    results = []
    for x in _each_input(inputs):
        value, found = _call(func, x, quiet)
        results.append((value, found))
        if found is not None and found["kind"] in (TIMEOUT, SHORTCUT):
            break
    return results


def _as_verdict(value):
    """NumPy's and SymPy's True and False count as bools; any other value becomes a text that
    says what it is."""
    if isinstance(value, np.bool_):
        return bool(value)
    boolalg = sys.modules.get("sympy.logic.boolalg")
    if boolalg is not None and isinstance(value, boolalg.BooleanAtom):
        return bool(value)
    if isinstance(value, bool):
        return value
    return f"{value!r:.150} (of type {type(value).__name__}, not a bool)"


def collect_verdicts(func, arguments, seconds: float, quiet: bool = False) -> list:
    """(verdict, problem) of func on each argument; stops at an endless loop."""
    results = []
    for argument in arguments:
        value, found = _guarded(func, argument, seconds, quiet=quiet)
        results.append((None if found else _as_verdict(value), found))
        if found is not None and found["kind"] == TIMEOUT:
            break
    return results


# -- judging: the same code in the kernel (visible tests) and in the grader (graded tests) ----


def show(x, shapes=None) -> str:
    """An input, printed so that it can be pasted back (shortest round-trip digits); with
    ``shapes``, or x a tuple, the arguments it holds, one per line."""
    if shapes is not None:
        x = split_arguments(x, shapes)
    if isinstance(x, tuple):
        return "\n".join(f"argument {i + 1}: {show(a)}" for i, a in enumerate(x))
    text = np.array2string(
        np.asarray(x), separator=", ", floatmode="unique", prefix="np.array(", max_line_width=100
    )
    return f"np.array({text})"


def _fill(text: str) -> str:
    return textwrap.fill(text, LINE_WIDTH)


def failure_of(found: dict) -> str:
    """The kind of failure of a problem of one call, e.g. "timed out", "raised ValueError"."""
    if found.get("kind") == RAISED:
        return f"raised {found.get('error') or 'an exception'}"
    return _FAILURE_OF_PROBLEM.get(str(found.get("kind")), str(found.get("kind")))


def _said(found: dict, public: bool) -> str:
    """A problem in words; public leaves out the text of the student's own exception."""
    if public and found.get("kind") == RAISED and found.get("error"):
        return f"raised {found['error']}"
    return found["text"]


def findings_of(results) -> list[dict]:
    """Shortcuts and endless loops among the problems of these results (for the report)."""
    kinds = {}
    for _value, found in results:
        if found is not None and found.get("kind") in (SHORTCUT, TIMEOUT):
            kinds.setdefault(found["kind"], found)
    return list(kinds.values())


def outcome(name: str, regime: str, total: int, **fields) -> dict:
    """What a check found, as data: passed, message (and public_message, for the feedback),
    the error, the worst input, how many inputs failed, findings."""
    base = {
        "kind": "values",
        "function": name,
        "regime": regime,
        "passed": True,
        "message": None,
        "public_message": None,
        "error": None,
        "allowed": None,
        "worst_input": None,
        "failing": 0,
        "failure": None,
        "total": total,
        "findings": [],
    }
    base.update(fields)
    return base


def error_and_allowed(
    value, expected, atol: float, rtol: float, *, either_sign: bool = False, alternative=None
) -> tuple[float, float]:
    """The error of one value and what is allowed: max |value - expected| (the smaller with
    -expected when either_sign, with the alternative when there is one) and
    atol + rtol * max |expected|. The value passes when error <= allowed."""
    value, expected = np.asarray(value, dtype=float), np.asarray(expected, dtype=float)
    error = float(np.max(np.abs(value - expected)))
    if either_sign:
        error = min(error, float(np.max(np.abs(value + expected))))
    if alternative is not None:
        error = min(error, float(np.max(np.abs(value - np.asarray(alternative, dtype=float)))))
    return error, atol + rtol * float(np.max(np.abs(expected)))


def compare(
    name, regime, inputs, results, expected, *, atol, rtol=0.0, either_sign=None, hint="",
    advice="write it yourself with NumPy", alternatives=None, arguments=None,
) -> dict:  # fmt: skip
    """The outcome of these results (``outcome``): passed when every input passes.

    Input i passes when max |value_i - expected_i| <= atol + rtol * max |expected_i| (with
    either_sign[i] true, -expected_i is accepted too; with alternatives[i] not None, so is
    alternatives[i], another representation of the same answer), value_i has the expected
    shape and is finite. A missing result (fewer results than inputs) fails. The message names
    the function, the regime, the size of the error, the worst input and the hint. With
    ``arguments`` (their shapes), each input row packs several arguments (``split_arguments``).
    """
    inputs = np.asarray(inputs, dtype=float)
    expected = np.asarray(expected, dtype=float)
    findings = findings_of(results)
    for _value, found in results:
        if found is not None and found.get("kind") == SHORTCUT:
            why = advice
            if found.get("routine") == PROFILER_OFF:
                why = "a graded function may not switch off the profiler of the grading helpers"
            message = _fill(f"{name} {found['text']}: {why} ({regime}).")
            return outcome(
                name, regime, len(inputs), passed=False, message=message,
                public_message=message, failing=len(inputs), findings=findings,
                failure=USES_SHORTCUT,
            )  # fmt: skip
    failures = []  # (badness, what happened, what the feedback may say, input index, error,
    # kind of failure)
    for i in range(len(inputs)):
        value, found = results[i] if i < len(results) else (None, MISSING)
        if found is None:
            value = np.asarray(value, dtype=float)
            if value.shape != expected[i].shape:
                text = f"returned an array of shape {value.shape} (expected {expected[i].shape})"
                found = problem("shape", text)
            elif not np.all(np.isfinite(value)):
                found = problem(NOT_FINITE, "returned NaN or infinity")
        if found is not None:
            what = f"the function {_said(found, public=False)}"
            public = f"the function {_said(found, public=True)}"
            failures.append((np.inf, what, public, i, None, failure_of(found)))
            continue
        error, allowed = error_and_allowed(
            value, expected[i], atol, rtol,
            either_sign=either_sign is not None and bool(either_sign[i]),
            alternative=None if alternatives is None else alternatives[i],
        )  # fmt: skip
        if error > allowed:
            badness = error / allowed if allowed > 0 else np.inf
            what = f"the result is off by {error:.2g} (allowed {allowed:.1g})"
            failures.append((badness, what, what, i, (error, allowed), ABOVE_TOLERANCE))
    if not failures:
        return outcome(name, regime, len(inputs), findings=findings)
    _badness, what, public, i, sizes, kind = max(failures, key=lambda failure: failure[0])

    def said(what: str) -> str:
        summary = f"{name}: {regime} {what} ({len(failures)} of {len(inputs)} inputs fail)."
        worst = show(inputs[i], arguments)
        return f"{_fill(summary)}\nWorst input:\n{worst}\n" + _fill(f"Hint: {hint}")

    return outcome(
        name, regime, len(inputs), passed=False, message=said(what), public_message=said(public),
        error=None if sizes is None else sizes[0], allowed=None if sizes is None else sizes[1],
        worst_input=inputs[i].tolist(), failing=len(failures), findings=findings, failure=kind,
    )  # fmt: skip


def compare_verdicts(name, regime, labels, results, expected, *, hint="") -> dict:
    """The outcome of these verdicts: passed when each is the expected True/False.

    ``results[i]`` is ``(value, problem)`` for the case ``labels[i]``; a value that is not the
    bool ``expected[i]`` (a string stands for a value of another type) fails.
    """
    wrong, public, kinds = [], [], []
    for i, (label, want) in enumerate(zip(labels, expected, strict=True)):
        value, found = results[i] if i < len(results) else (None, MISSING)
        if found is None and value is not want:
            shown = value if isinstance(value, str) else repr(value)
            found = problem("wrong", f"returned {shown} (expected {want})")
        if found is not None:
            wrong.append(f"for {label} the function {_said(found, public=False)}")
            kinds.append(failure_of(found))
            public.append(f"for {label} the function {_said(found, public=True)}")
    if not wrong:
        return outcome(name, regime, len(labels), kind="verdicts", findings=findings_of(results))

    def said(parts: list[str]) -> str:
        return _fill(f"{name}: {regime}: {'; '.join(parts)}.") + "\n" + _fill(f"Hint: {hint}")

    return outcome(
        name, regime, len(labels), kind="verdicts", passed=False, message=said(wrong),
        public_message=said(public), failing=len(wrong), findings=findings_of(results),
        failure=kinds[0],
    )  # fmt: skip


def pass_line(name: str, regime: str, count: int, verdicts: bool = False) -> str:
    """The line a passed check prints, e.g. 'hat: for generic vectors: all 12 inputs pass.'"""
    what = "verdicts right" if verdicts else "inputs pass"
    return f"{name}: {regime}: all {count} {what}."


# -- visible tests ------------------------------------------------------------------------------


def _publish(mime: str, payload: dict) -> None:
    """Send data to the grader, as one output of the running cell (nothing outside IPython)."""
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:
        return
    if get_ipython() is not None:  # an empty text/plain: Jupyter shows nothing for the data
        display({mime: payload, "text/plain": ""}, raw=True)


def _finish_check(result: dict, line: str) -> None:
    _publish(CHECK_MIME, result)
    if not result["passed"]:
        raise CheckError(result["message"])
    print(line)


def check(name, regime, func, inputs, expected, *, atol, rtol=0.0, either_sign=None, hint=""):
    """Visible test: compare func(x) with the expected value for every input x (see compare);
    an input that is a tuple holds several arguments, func(*x), and an expected value that is
    a tuple several values (``value_array``)."""
    results = collect(func, inputs)
    shapes = None
    if isinstance(inputs, list | tuple) and inputs and isinstance(inputs[0], tuple):
        packed = [pack_arguments(x) for x in inputs]
        inputs, shapes = np.array([row for row, _ in packed]), packed[0][1]
    expected = [value_array(e) for e in expected]
    result = compare(name, regime, inputs, results, expected, atol=atol, rtol=rtol,
                     either_sign=either_sign, hint=hint, arguments=shapes)  # fmt: skip
    _finish_check(result, pass_line(name, regime, len(inputs)))


def check_verdicts(name, regime, func, cases, *, seconds=30.0, hint=""):
    """Visible test: func(argument) must be the expected True or False for each
    (label, argument, expected)."""
    results = collect_verdicts(func, [argument for _label, argument, _want in cases], seconds)
    labels, wanted = [c[0] for c in cases], [c[2] for c in cases]
    result = compare_verdicts(name, regime, labels, results, wanted, hint=hint)
    _finish_check(result, pass_line(name, regime, len(cases), verdicts=True))


# -- graded tests -------------------------------------------------------------------------------


def _sendable(value) -> object:
    """A value as nested lists for JSON: NaN and infinite entries become None (read back as
    NaN by the grader)."""
    value = np.asarray(value, dtype=float)
    return np.where(np.isfinite(value), value, None).tolist()


def _rows(results) -> list:
    return [[None if v is None else _sendable(v), found] for v, found in results]


def inputs_of(grade_id: str, path: str | None = None) -> np.ndarray:
    """The inputs of a graded test, from the file the grader provides while grading
    (``INPUTS_FILE`` in the current folder unless ``path`` is given)."""
    path = INPUTS_FILE if path is None else path
    if not os.path.isfile(path):
        raise FileNotFoundError(
            f"no {path} here: the inputs of {grade_id} are provided by the grader while grading"
        )
    with np.load(path, allow_pickle=False) as data:
        if grade_id not in data.files:
            raise KeyError(f"{path} has no inputs for {grade_id}")
        return data[grade_id]


def arguments_of(grade_id: str, path: str | None = None) -> list | None:
    """The shapes of the arguments of a graded test's function, when it takes several (from
    the grader's inputs file, as ``inputs_of``); None when it takes one, the input itself."""
    path = INPUTS_FILE if path is None else path
    with np.load(path, allow_pickle=False) as data:
        key = grade_id + ARGUMENTS_SUFFIX
        return json.loads(str(data[key])) if key in data.files else None


def report(grade_id, func):
    """Graded test: call func on each input of this test and send what it returned to the
    grader, which compares it with the reference outside this kernel (a function of several
    arguments gets them unpacked from each input row). Text printed inside func is dropped."""
    inputs = inputs_of(grade_id)
    shapes = arguments_of(grade_id)
    if shapes is not None:
        inputs = [split_arguments(x, shapes) for x in inputs]
    results = collect(func, inputs, quiet=True)
    _publish(RESULTS_MIME, {"grade_id": grade_id, "results": _rows(results)})
    print(f"{grade_id}: the results for {len(results)} inputs were sent to the grader.")


def report_verdicts(grade_id, func, cases, *, seconds=30.0):
    """Graded test: func(argument) for each (label, argument); the verdicts go to the grader."""
    results = collect_verdicts(func, [argument for _label, argument in cases], seconds, True)
    _publish(RESULTS_MIME, {"grade_id": grade_id, "results": [list(row) for row in results]})
    print(f"{grade_id}: {len(results)} verdicts were sent to the grader.")
