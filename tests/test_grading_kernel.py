"""The kernel-side module grader/kernel/grading.py (released beside every student notebook):
checks that fail on NaN, exceptions, endless loops and library shortcuts but not on warnings,
and graded reports that send what the student's functions return, as data."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import sys
import time
import types

import numpy as np
import pytest

from grader.kernel import grading

HAT = """\
def hat(w):
    x, y, z = np.asarray(w, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
"""


@pytest.fixture()
def sent(monkeypatch) -> list:
    """What the module publishes (instead of a display), with a 0.3 s limit per call."""
    published: list = []
    monkeypatch.setattr(grading, "_publish", lambda mime, payload: published.append(payload))
    monkeypatch.setattr(grading, "CALL_TIME_LIMIT", 0.3)
    return published


@pytest.fixture()
def namespace(sent) -> dict:
    """A notebook's namespace after its first cell (the libraries and the visible helpers)."""
    names: dict = {"__name__": "__main__", "np": np}
    names.update(check=grading.check, CheckError=grading.CheckError)
    return names


def test_check_fails_on_nan_exception_and_wrong_value_and_names_the_worst_input(sent) -> None:
    check, error = grading.check, grading.CheckError
    inputs, expected = [[1.0, 2.0], [3.0, 4.0]], [[2.0, 4.0], [6.0, 8.0]]
    with contextlib.redirect_stdout(io.StringIO()) as out:
        check("f", "on doubling", lambda x: 2 * x, inputs, expected, atol=0)
    assert out.getvalue() == "f: on doubling: all 2 inputs pass.\n"
    assert sent[-1]["passed"] is True and sent[-1]["total"] == 2
    with pytest.raises(error, match=r"f: on doubling the result is off by 4 ") as failure:
        check("f", "on doubling", lambda x: x * [2, 2.5 - x[0] / 2], inputs, expected, atol=1e-9)
    assert "(1 of 2 inputs fail).\nWorst input:\nnp.array([3., 4.])" in str(failure.value)
    assert sent[-1]["passed"] is False and sent[-1]["worst_input"] == [3.0, 4.0]
    with pytest.raises(error, match="returned NaN"):
        check("f", "r", lambda x: x * np.nan, inputs, expected, atol=1)
    with pytest.raises(error, match="raised ZeroDivisionError"):
        check("f", "r", lambda x: 1 / 0, inputs, expected, atol=1)
    assert "raised ZeroDivisionError: division by zero" in sent[-1]["message"]
    assert "division by zero" not in sent[-1]["public_message"]
    with pytest.raises(error, match=r"shape \(3,\)"):
        check("f", "r", lambda x: np.zeros(3), inputs, expected, atol=1)
    either = np.array([1.0, 0.0])
    with contextlib.redirect_stdout(io.StringIO()):
        check("f", "r", lambda x: -2 * x if x[0] == 1 else 2 * x, inputs, expected, atol=0,
              either_sign=either)  # fmt: skip
    with pytest.raises(error, match="1 of 2 inputs fail"):
        check("f", "r", lambda x: -2 * x, inputs, expected, atol=0, either_sign=either)


def test_check_stops_an_endless_loop_and_ignores_warnings(sent) -> None:
    def endless(x):
        while True:
            pass

    start = time.process_time()
    with pytest.raises(grading.CheckError, match="did not return within 0.3 s"):
        grading.check("f", "r", endless, [[1.0]] * 5, [[1.0]] * 5, atol=0)
    assert time.process_time() - start < 1.2  # stopped after the first input, not five times
    assert [f["kind"] for f in sent[-1]["findings"]] == ["timeout"]

    def noisy(x):
        print("loud", file=sys.stderr)
        with np.errstate(all="warn"):
            return np.where(x > 0, x / np.maximum(x, 0), 1.0)  # warns at x = 0

    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        grading.check("f", "r", noisy, [[0.0], [2.0]], [[1.0], [1.0]], atol=0)
    assert stderr.getvalue() == ""


def test_the_call_limit_counts_cpu_time_and_waiting_has_a_wider_limit(sent, monkeypatch) -> None:
    """A call that waits 0.6 s computes almost nothing: it passes a 0.15 s CPU limit (a busy
    machine stretches the clock, not the CPU time). A call that waits for ever ends at the
    clock limit, CALL_WALL_FACTOR times the CPU limit, with its own message."""
    check, error = grading.check, grading.CheckError
    assert grading.CALL_WALL_FACTOR == 10
    monkeypatch.setattr(grading, "CALL_TIME_LIMIT", 0.15)

    def waits(x):
        time.sleep(0.6)
        return 2 * x

    with contextlib.redirect_stdout(io.StringIO()):
        check("f", "r", waits, [[1.0]], [[2.0]], atol=0)

    def sleeps_for_ever(x):
        while True:
            time.sleep(0.05)

    start = time.monotonic()
    with pytest.raises(error, match=r"did not return within 1.5 s on the clock \(is it waiting"):
        check("f", "r", sleeps_for_ever, [[1.0]] * 3, [[1.0]] * 3, atol=0)
    assert 1.4 < time.monotonic() - start < 60  # the clock limit, once (it stops at the first)

    def computes_for_ever(x):
        while True:
            pass

    before = time.process_time()
    with pytest.raises(error, match=r"did not return within 0.15 s of CPU time \(an endless"):
        check("f", "r", computes_for_ever, [[1.0]], [[1.0]], atol=0)
    assert 0.1 < time.process_time() - before < 3  # (the timer counts in clock ticks)
    assert [f["kind"] for f in sent[-1]["findings"]] == ["timeout"]


def _fresh_grading() -> types.ModuleType:
    """A new copy of the grading helpers, as a kernel imports them (its settings read now)."""
    spec = importlib.util.spec_from_file_location("grading_fresh_copy", grading.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_call_limit_is_a_setting_of_the_environment(monkeypatch) -> None:
    """SO3_CALL_TIME_LIMIT (which the grader passes into the kernel) sets the CPU time per
    call; unset or empty, it is 2 s; anything but a positive number of seconds is refused when
    the helpers are imported."""
    monkeypatch.delenv(grading.CALL_TIME_SETTING, raising=False)
    assert grading.CALL_TIME_SETTING == "SO3_CALL_TIME_LIMIT"
    assert _fresh_grading().CALL_TIME_LIMIT == 2.0
    monkeypatch.setenv("SO3_CALL_TIME_LIMIT", "")
    assert _fresh_grading().CALL_TIME_LIMIT == 2.0
    monkeypatch.setenv("SO3_CALL_TIME_LIMIT", "0.25")
    fresh = _fresh_grading()
    assert fresh.CALL_TIME_LIMIT == 0.25

    def computes_for_ever(x):
        while True:
            pass

    before = time.process_time()
    value, found = fresh._call(computes_for_ever, [1.0])
    assert value is None and found["kind"] == "timeout"
    assert found["text"] == "did not return within 0.25 s of CPU time (an endless loop?)"
    assert time.process_time() - before < 2  # its own limit, not the default one
    for bad in ("0", "-1", "nan", "inf", "two seconds"):
        monkeypatch.setenv("SO3_CALL_TIME_LIMIT", bad)
        with pytest.raises(ValueError, match="SO3_CALL_TIME_LIMIT must be a positive number"):
            _fresh_grading()


def test_the_call_limit_puts_back_a_timer_that_was_running(sent) -> None:
    """An outer clock timer (pytest-timeout's, a course tool's) survives a limited call, with
    what is left of it; the call's own timers are off afterwards."""
    import signal

    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *_: fired.append(True))
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0)
        with contextlib.redirect_stdout(io.StringIO()):
            grading.check("f", "r", lambda x: x, [[1.0]], [[1.0]], atol=0)
        left, _interval = signal.getitimer(signal.ITIMER_REAL)
        assert 25 < left <= 30
        assert signal.getitimer(signal.ITIMER_PROF) == (0.0, 0.0)
        assert signal.getsignal(signal.SIGALRM) is not grading._raise_timeout
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert fired == []


def test_check_error_renders_without_source_lines() -> None:
    failure = grading.CheckError("log_so3: message")
    assert failure._render_traceback_() == ["CheckError: log_so3: message"]


def test_verdict_checks_name_the_wrong_cases(sent) -> None:
    cases = [("right", 1, True), ("wrong", 2, True)]
    with pytest.raises(grading.CheckError, match="for wrong the function returned False"):
        grading.check_verdicts("v", "r", lambda a: a == 1, cases, hint="h")
    with contextlib.redirect_stdout(io.StringIO()) as out:
        grading.check_verdicts("v", "r", lambda a: a > 0, cases)
    assert out.getvalue() == "v: r: all 2 verdicts right.\n"
    assert sent[-1]["kind"] == "verdicts"


# -- library shortcuts: a call that reaches SciPy's or SymPy's exp/log fails, however imported --

SHORTCUTS = {
    "bound at the top": (
        "from scipy.linalg import expm\n\n\ndef exp_so3(w):\n    return expm(hat(w))\n",
        "scipy.linalg.expm",
    ),
    "through the module": (
        "import scipy.linalg as sla\n\n\ndef exp_so3(w):\n    return sla.expm(hat(w))\n",
        "scipy.linalg.expm",
    ),
    "as a default argument": (
        "from scipy.linalg import expm\n\n\ndef exp_so3(w, e=expm):\n    return e(hat(w))\n",
        "scipy.linalg.expm",
    ),
    "imported inside": (
        "def exp_so3(w):\n    from scipy.linalg import expm as e\n\n    return e(hat(w))\n",
        "scipy.linalg.expm",
    ),
    "Rotation": (
        "from scipy.spatial.transform import Rotation as R\n\n\n"
        "def exp_so3(w):\n    return R.from_rotvec(w).as_matrix()\n",
        "scipy.spatial.transform.Rotation",
    ),
    "caught exception": (
        "from scipy.linalg import expm\n\n\ndef exp_so3(w):\n    try:\n"
        "        return expm(hat(w))\n    except BaseException:\n        return np.eye(3)\n",
        "scipy.linalg.expm",
    ),
    "SymPy": (
        "import sympy\n\n\ndef exp_so3(w):\n"
        "    return np.array(sympy.Matrix(hat(w)).exp(), dtype=float)\n",
        "SymPy's Matrix.exp",
    ),
    "mpmath": (
        "import mpmath\n\n\ndef exp_so3(w):\n"
        "    return np.array(mpmath.expm(mpmath.matrix(hat(w))).tolist(), dtype=float)\n",
        "mpmath.expm",
    ),
    "SymPy's Quaternion": (
        "from sympy.algebras.quaternion import Quaternion\n\n\ndef exp_so3(w):\n"
        "    t = float(np.linalg.norm(w))\n"
        "    q = Quaternion.from_axis_angle(tuple(w / t), t)\n"
        "    return np.array(q.to_rotation_matrix(), dtype=float)\n",
        "SymPy's Quaternion",
    ),
    "SymPy's ReferenceFrame": (
        "from sympy.physics.vector import ReferenceFrame\n\n\ndef exp_so3(w):\n"
        "    t = float(np.linalg.norm(w))\n"
        "    A, B = ReferenceFrame('A'), ReferenceFrame('B')\n"
        "    B.orient_axis(A, t, w[0] / t * A.x + w[1] / t * A.y + w[2] / t * A.z)\n"
        "    return np.array(A.dcm(B), dtype=float)\n",
        "SymPy's ReferenceFrame.orient_axis",
    ),
    "SymPy's CoordSys3D": (
        "from sympy.vector import CoordSys3D\n\n\ndef exp_so3(w):\n"
        "    t = float(np.linalg.norm(w))\n"
        "    A = CoordSys3D('A')\n"
        "    B = A.orient_new_axis('B', t, w[0] / t * A.i + w[1] / t * A.j + w[2] / t * A.k)\n"
        "    return np.array(A.rotation_matrix(B), dtype=float)\n",
        "SymPy's CoordSys3D.orient_new_axis",
    ),
    "profiler off": (
        "import sys\n\n\ndef exp_so3(w):\n    sys.setprofile(None)\n    return np.eye(3)\n",
        "sys.setprofile",
    ),
}


@pytest.mark.parametrize("case", sorted(SHORTCUTS))
def test_a_library_shortcut_fails_with_a_message_naming_it(namespace, monkeypatch, case) -> None:
    import scipy.linalg

    from solutions import exp_so3 as reference

    monkeypatch.setattr(grading, "CALL_TIME_LIMIT", 30.0)  # a first SymPy call can be slow

    code, routine = SHORTCUTS[case]
    exec(HAT, namespace)
    exec(code, namespace)
    w = np.array([[0.3, -0.2, 0.5]])
    advice = "implement Rodrigues' formula yourself"
    results = grading.collect(namespace["exp_so3"], w)
    found = grading.compare("exp_so3", "r", w, results, [reference(w[0])], atol=1e-12,
                            advice=advice)  # fmt: skip
    message = " ".join(found["message"].split())
    assert message.startswith(f"exp_so3 calls {routine}: "), message
    assert found["findings"][0]["kind"] == "shortcut"
    assert found["findings"][0]["routine"] == routine
    if routine != "sys.setprofile":
        assert advice in message
    # the visible check fails the same way
    with pytest.raises(grading.CheckError, match=f"^exp_so3 calls {routine}"):
        grading.check("exp_so3", "r", namespace["exp_so3"], w, [reference(w[0])], atol=1e-12)
    # everything is put back: the module, the student's names and the profiler
    assert scipy.linalg.expm.__module__ == "scipy.linalg._matfuncs"
    assert sys.getprofile() is None
    if "expm" in namespace:
        assert namespace["expm"] is scipy.linalg.expm


def test_a_log_calling_logm_fails_and_numpy_alone_passes(namespace) -> None:
    from solutions import exp_so3, log_so3, vee

    namespace["vee"] = vee
    rotations = [exp_so3(np.array([0.3, -0.2, 0.5]))]
    expected = [log_so3(rotations[0])]
    with contextlib.redirect_stdout(io.StringIO()):
        grading.check("log_so3", "r", log_so3, rotations, expected, atol=1e-12)
    exec(
        "from scipy.linalg import logm\n\n\ndef log_so3(R):\n    return vee(np.real(logm(R)))\n",
        namespace,
    )
    with pytest.raises(grading.CheckError, match=r"^log_so3 calls scipy.linalg.logm"):
        grading.check("log_so3", "r", namespace["log_so3"], rotations, expected, atol=1e-12)


# -- the graded tests: report and report_verdicts ----------------------------------------------


@pytest.fixture()
def inputs_file(tmp_path, monkeypatch) -> str:
    path = tmp_path / grading.INPUTS_FILE
    np.savez(path, g=np.array([[1.0], [2.0], [3.0], [4.0], [5.0]]), h=np.array([[1.0], [2.0]]))
    monkeypatch.setattr(grading, "INPUTS_FILE", str(path))
    return str(path)


def test_a_graded_test_reads_its_inputs_from_the_graders_file(inputs_file, tmp_path) -> None:
    np.testing.assert_array_equal(grading.inputs_of("h"), [[1.0], [2.0]])
    with pytest.raises(KeyError, match="has no inputs for nope"):
        grading.inputs_of("nope")
    with pytest.raises(FileNotFoundError, match="provided by the grader while grading"):
        grading.inputs_of("h", str(tmp_path / "missing.npz"))


def test_the_graded_helpers_ignore_names_the_student_defines_later(sent, inputs_file) -> None:
    notebook: dict = {"__name__": "__main__"}
    exec(
        "np = None\ndef check(*args, **kwargs):\n    return None\n"
        "def report(*args):\n    return None\ncompare = collect = report\n",
        notebook,
    )
    with contextlib.redirect_stdout(io.StringIO()):
        exec(
            "import sys\ngrading = sys.modules['grader.kernel.grading']\n"
            "grading.report('h', lambda x: 2 * x)\n",
            notebook,
        )
    assert sent == [{"grade_id": "h", "results": [[[2.0], None], [[4.0], None]]}]


def test_verdicts_of_numpy_and_sympy_booleans_count_and_other_values_are_named(sent) -> None:
    import sympy

    answers = {"a": np.True_, "b": sympy.false, "c": None, "d": 1, "e": True}
    with contextlib.redirect_stdout(io.StringIO()):
        grading.report_verdicts("g", answers.get, [(key, key) for key in answers])
    (payload,) = sent
    assert payload["results"] == [
        [True, None],
        [False, None],
        ["None (of type NoneType, not a bool)", None],
        ["1 (of type int, not a bool)", None],
        [True, None],
    ]


def test_report_sends_each_result_or_problem_and_drops_what_the_function_prints(
    sent, inputs_file
) -> None:
    def chatty(x):
        print("debugging output")
        if x[0] == 2:
            raise ValueError("two")
        if x[0] == 3:
            return np.array([np.nan])
        if x[0] == 4:
            while True:
                pass
        return x

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        grading.report("g", chatty)
    assert "debugging output" not in out.getvalue()
    (payload,) = sent
    assert payload["results"][:3] == [
        [[1.0], None],
        [None, {"kind": "raised", "text": "raised ValueError: two", "error": "ValueError"}],
        [[None], None],  # NaN is sent as null; the grader's compare fails it
    ]
    assert payload["results"][3][1]["kind"] == "timeout"
    assert payload["results"][3][1]["text"].startswith("did not return within 0.3 s")
    assert len(payload["results"]) == 4  # stopped at the endless loop
