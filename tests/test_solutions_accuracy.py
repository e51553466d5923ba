"""Accuracy of the reference exp_so3 / log_so3 on the edge cases, against mpmath and SciPy.

The reference is written here, at 50 significant digits, with mpmath only (it shares no code with
``solutions``):

- ``exp``: Rodrigues' formula ``I + (sin t / t) W + ((1 - cos t)/t**2) W**2`` of the float64
  rotation vector, taken as exact (every float64 is an exact rational).
- ``log``: a float64 matrix is (almost) never exactly orthogonal, so "the true rotation vector of
  R" is defined as the principal logarithm of the rotation nearest to R in the Frobenius norm,
  the orthogonal polar factor ``Q = R (R^T R)^(-1/2)``, computed at 50 digits by the Newton
  iteration ``X <- (X + X^-T)/2``. Its logarithm uses the textbook formula
  ``w = a t / sin t`` (``a = vee((Q - Q^T)/2)``, ``t = atan2(|a|, (tr Q - 1)/2)``), which is exact
  enough at 50 digits down to ``pi - 1e-12`` (it loses 12 of the 50 digits there); at ``t = pi``
  (``|a| < 1e-40``) the axis comes from ``(Q + I)/2 = omega omega^T`` and the sign is free.
  The reference checks itself: ``exp(w_ref)`` equals ``Q`` to 1e-35.

Tolerances are the targets of the reference implementation: exp within 2e-15 (Frobenius) and
``|R^T R - I| <= 4e-15``; log within ``2e-15 max(1, t)`` (up to sign only at t = pi), relative
error <= 1e-15 below t = 1e-6, and ``|exp(log R) - R| <= 4e-15``. A rotation with noise,
``R = Q0 (I + eps S)`` (``S`` symmetric, ``eps`` up to 1e-6), gets the logarithm of its nearest
rotation within ``2e-15 max(1, t) + 30 e**3`` (``e = max |R^T R - I|``): not only to first order.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy
from hypothesis import given, settings, target
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]

from solutions import exp_so3, log_so3, log_so3_axis_angle  # noqa: E402

DPS = 50

# ----------------------------------------------------------------------------------------------
# mpmath reference (50 digits)
# ----------------------------------------------------------------------------------------------


def _mpf(x: float) -> mpmath.mpf:
    return mpmath.mpf(float(x))


def _mp_hat(v: list) -> mpmath.matrix:
    return mpmath.matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def mp_rodrigues(v: list) -> mpmath.matrix:
    """``I + (sin t / t) W + ((1 - cos t)/t**2) W**2``, ``W = hat(v)``, ``t = |v|``, 50 digits."""
    with mpmath.workdps(DPS):
        t2 = v[0] ** 2 + v[1] ** 2 + v[2] ** 2
        if t2 == 0:
            return mpmath.eye(3)
        W = _mp_hat(v)
        t = mpmath.sqrt(t2)
        return mpmath.eye(3) + (mpmath.sin(t) / t) * W + ((1 - mpmath.cos(t)) / t2) * (W * W)


def mp_exp(w: np.ndarray) -> mpmath.matrix:
    """Rodrigues' formula at 50 digits for the exact float64 rotation vector ``w``."""
    return mp_rodrigues([_mpf(c) for c in w])


def mp_nearest_rotation(R: np.ndarray) -> mpmath.matrix:
    """Orthogonal polar factor of the float64 matrix ``R`` (the nearest rotation), 50 digits."""
    with mpmath.workdps(DPS + 10):
        X = mpmath.matrix([[_mpf(R[i, j]) for j in range(3)] for i in range(3)])
        for _ in range(60):
            Y = (X + (X**-1).T) / 2
            if mpmath.mnorm(Y - X, "f") < mpmath.mpf(10) ** (-(DPS + 5)):
                X = Y
                break
            X = Y
        else:
            raise AssertionError("polar iteration did not converge")
        return X


def mp_log(Q: mpmath.matrix) -> tuple[list, bool]:
    """Principal logarithm of the mpmath rotation ``Q``; second value: angle is pi (sign free)."""
    with mpmath.workdps(DPS):
        a = [(Q[2, 1] - Q[1, 2]) / 2, (Q[0, 2] - Q[2, 0]) / 2, (Q[1, 0] - Q[0, 1]) / 2]
        s = mpmath.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        c = (Q[0, 0] + Q[1, 1] + Q[2, 2] - 1) / 2
        t = mpmath.atan2(s, c)
        if s > mpmath.mpf(10) ** -40:
            return [ai * t / s for ai in a], False
        if c > 0:
            return a, False  # identity (to 40 digits): w = a
        S = (Q + mpmath.eye(3)) / 2  # = omega omega^T at t = pi
        k = max(range(3), key=lambda i: S[i, i])
        col = [S[i, k] for i in range(3)]
        n = mpmath.sqrt(sum(x**2 for x in col))
        return [mpmath.pi * x / n for x in col], True


def mp_log_reference(R: np.ndarray) -> tuple[np.ndarray, bool]:
    """(True rotation vector of float64 ``R`` as 50-digit list, sign free?) with a self-check."""
    Q = mp_nearest_rotation(R)
    w, at_pi = mp_log(Q)
    with mpmath.workdps(DPS):
        assert mpmath.mnorm(mp_rodrigues(w) - Q, "f") < mpmath.mpf(10) ** -35
    return np.array(w, dtype=object), at_pi


def mp_dist(A: np.ndarray, B) -> float:
    """Frobenius distance between a float64 array and an mpmath matrix/vector, exactly."""
    with mpmath.workdps(DPS):
        if A.ndim == 2:
            d = sum((_mpf(A[i, j]) - B[i, j]) ** 2 for i in range(3) for j in range(3))
        else:
            d = sum((_mpf(A[i]) - B[i]) ** 2 for i in range(3))
        return float(mpmath.sqrt(d))


def mp_round(M: mpmath.matrix) -> np.ndarray:
    """Round an mpmath 3x3 matrix to float64 entry by entry."""
    return np.array([[float(M[i, j]) for j in range(3)] for i in range(3)])


# ----------------------------------------------------------------------------------------------
# The edge-case set
# ----------------------------------------------------------------------------------------------

_rng = np.random.default_rng(20261214)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


AXES = {
    "x": np.array([1.0, 0.0, 0.0]),
    "y": np.array([0.0, 1.0, 0.0]),
    "z": np.array([0.0, 0.0, 1.0]),
    "-x": np.array([-1.0, 0.0, 0.0]),
    "-z": np.array([0.0, 0.0, -1.0]),
    "near x 1e-8": _unit([1.0, 1e-8, -2e-8]),
    "near y 1e-12": _unit([3e-13, 1.0, 1e-12]),
    "near -z 1e-5": _unit([1e-5, -2e-5, -1.0]),
    "diagonal": _unit([1.0, 1.0, 1.0]),
    "xy plane": _unit([-0.6, 0.8, 0.0]),
    **{f"generic {i}": _unit(_rng.normal(size=3)) for i in range(4)},
}

SMALL_ANGLES = [1e-300, 1e-200, 1e-16, 1e-14, 1e-12, 1e-10, 1e-8, 1e-7, 1e-6]
MODERATE_ANGLES = [1e-5, 1e-4, 1e-3, 0.1, 0.5, 1.0, math.pi / 2, 2.0, 3.0]
NEAR_PI_ANGLES = [math.pi - d for d in (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)]
PAST_PI_ANGLES = [math.pi + 1e-8, 4.0, 5.0, 2 * math.pi - 1e-6, 2 * math.pi]
LOG_ANGLES = [0.0, *SMALL_ANGLES, *MODERATE_ANGLES, *NEAR_PI_ANGLES, math.pi]
EXP_ANGLES = [*LOG_ANGLES, *PAST_PI_ANGLES]

EXP_CASES = [(name, tau) for name in AXES for tau in EXP_ANGLES]
LOG_CASES = [(name, tau) for name in AXES for tau in LOG_ANGLES]


def _regime(tau: float) -> str:
    """Label of the angle range, for the report of the largest error per range."""
    if tau < 1e-6:
        return "tiny (tau < 1e-6)"
    if tau < 1e-3:
        return "small (1e-6 <= tau < 1e-3)"
    if tau < math.pi - 1e-5:
        return "moderate"
    if tau < math.pi:
        return "near pi (pi - 1e-4 ... pi - 1e-12)"
    if tau == math.pi:
        return "float pi"
    return "past pi (up to 2 pi)"


# ----------------------------------------------------------------------------------------------
# exp
# ----------------------------------------------------------------------------------------------


def test_exp_matches_mpmath_and_scipy_on_edge_cases(record_property) -> None:
    ws = np.array([AXES[name] * tau for name, tau in EXP_CASES])
    R = exp_so3(ws)
    R_scipy = Rotation.from_rotvec(ws).as_matrix()
    worst: dict[str, float] = {}
    for i, (name, tau) in enumerate(EXP_CASES):
        ref = mp_exp(ws[i])
        err = mp_dist(R[i], ref)
        key = _regime(tau)
        worst[key] = max(worst.get(key, 0.0), err)
        assert err <= 2e-15, f"exp error {err:.3g} on axis {name}, angle {tau!r}"
        ortho = np.linalg.norm(R[i].T @ R[i] - np.eye(3))  # Frobenius
        assert ortho <= 4e-15, f"R^T R - I = {ortho:.3g} on axis {name}, angle {tau!r}"
        assert abs(np.linalg.det(R[i]) - 1.0) <= 4e-15
        # second oracle: SciPy agrees to its own accuracy (both are within 2e-15 of mpmath)
        assert np.linalg.norm(R[i] - R_scipy[i]) <= 4e-15
    record_property("exp_max_error_by_regime", {k: float(v) for k, v in worst.items()})
    print("exp max Frobenius error by regime:", {k: f"{v:.2e}" for k, v in worst.items()})


def test_exp_beyond_two_pi_and_huge_norms_is_a_rotation() -> None:
    ws = np.array([[0.0, 0.0, 7.0], [3.0, -4.0, 12.0], [1e8, 2e8, -3e8], [1e200, -1e200, 5e199]])
    R = exp_so3(ws)
    assert np.isfinite(R).all()
    for Ri in R:
        assert np.linalg.norm(Ri.T @ Ri - np.eye(3)) <= 4e-15
        assert abs(np.linalg.det(Ri) - 1.0) <= 4e-15
    # 7 about z is 7 - 2 pi about z
    assert np.linalg.norm(R[0] - exp_so3([0.0, 0.0, 7.0 - 2 * math.pi])) <= 4e-15
    # modest norms against mpmath
    for w, Ri in zip(ws[:2], R[:2], strict=True):
        assert mp_dist(Ri, mp_exp(w)) <= 4e-15


# ----------------------------------------------------------------------------------------------
# log
# ----------------------------------------------------------------------------------------------


def _log_matrices() -> list[tuple[str, float, np.ndarray]]:
    """Float64 rotations: Rodrigues at 50 digits rounded entrywise, plus 2 e e^T - I in float."""
    cases = []
    for name, tau in LOG_CASES:
        cases.append((name, tau, mp_round(mp_exp(AXES[name] * tau))))
    for name, e in AXES.items():
        cases.append((f"2ee^T - I, {name}", math.pi, 2.0 * np.outer(e, e) - np.eye(3)))
    return cases


LOG_MATRICES = _log_matrices()


def _check_log(w: np.ndarray, R: np.ndarray, label: str, worst: dict[str, float]) -> None:
    ref, at_pi = mp_log_reference(R)
    tau = float(mpmath.sqrt(sum(x**2 for x in ref)))
    err = mp_dist(w, ref)
    if at_pi:
        err = min(err, mp_dist(-w, ref))
    if tau < 1e-6:
        bound = 1e-15 * tau
        key = "tiny (tau < 1e-6), relative error"
        rel = err / tau if tau > 0 else err
        worst[key] = max(worst.get(key, 0.0), rel)
    else:
        bound = 2e-15 * max(1.0, tau)
        key = "exactly pi (sign free)" if at_pi else _regime(tau)
        worst[key] = max(worst.get(key, 0.0), err)
    assert err <= bound, f"log error {err:.3g} > {bound:.3g} for {label} (tau = {tau!r})"
    back = np.linalg.norm(exp_so3(w) - R)
    worst["|exp(log R) - R|"] = max(worst.get("|exp(log R) - R|", 0.0), back)
    assert back <= 4e-15, f"|exp(log R) - R| = {back:.3g} for {label}"


def test_log_matches_mpmath_on_edge_cases(record_property) -> None:
    Rs = np.array([R for _, _, R in LOG_MATRICES])
    ws = log_so3(Rs)
    worst: dict[str, float] = {}
    for i, (name, tau, R) in enumerate(LOG_MATRICES):
        _check_log(ws[i], R, f"axis {name}, angle {tau!r}", worst)
        assert np.linalg.norm(ws[i]) <= math.pi * (1 + 4e-16)  # angle in [0, pi], to rounding
    record_property("log_max_error_by_regime", {k: float(v) for k, v in worst.items()})
    print("log max error by regime:", {k: f"{v:.2e}" for k, v in worst.items()})


def test_log_agrees_with_scipy_away_from_pi() -> None:
    Rs = np.array([R for name, tau, R in LOG_MATRICES if tau < math.pi - 1e-3])
    ws = log_so3(Rs)
    ws_scipy = Rotation.from_matrix(Rs).as_rotvec()
    diff = np.linalg.norm(ws - ws_scipy, axis=-1)
    scale = np.maximum(1.0, np.linalg.norm(ws_scipy, axis=-1))
    assert (diff <= 4e-15 * scale).all(), diff.max()


def test_log_exactly_pi_sign_convention() -> None:
    """At tau = pi both +-pi omega are logarithms; the first nonzero component is positive."""
    cases = {
        (1.0, -1.0, -1.0): (math.pi, 0.0, 0.0),
        (-1.0, 1.0, -1.0): (0.0, math.pi, 0.0),
        (-1.0, -1.0, 1.0): (0.0, 0.0, math.pi),
    }
    for diag, expected in cases.items():
        assert np.array_equal(log_so3(np.diag(diag)), np.array(expected))
    e = np.array([-0.6, 0.8, 0.0])
    w = log_so3(2.0 * np.outer(e, e) - np.eye(3))
    assert np.allclose(w, math.pi * np.array([0.6, -0.8, 0.0]), rtol=0, atol=4e-15)
    e = _unit([0.0, -1.0, 2.0])
    w = log_so3(2.0 * np.outer(e, e) - np.eye(3))
    assert w[0] == 0.0 and w[1] > 0.0 and w[2] < 0.0
    omega, tau = log_so3_axis_angle(np.diag((-1.0, -1.0, 1.0)))
    assert np.array_equal(omega, [0.0, 0.0, 1.0]) and tau == math.pi


def _pi_axes(count: int) -> np.ndarray:
    """Random unit axes, a third of them with one or two zero components (of either sign)."""
    rng = np.random.default_rng(20260102)
    axes = rng.normal(size=(count, 3))
    axes[count // 3 : count // 2, 0] = 0.0
    axes[count // 2 : 2 * count // 3, 1] = 0.0
    axes[2 * count // 3 : 5 * count // 6, rng.integers(3)] = -0.0
    axes[5 * count // 6 :, :2] = 0.0
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def _first_nonzero(x: np.ndarray) -> np.ndarray:
    return x[np.arange(len(x)), np.argmax(x != 0, axis=1)]


def test_log_at_pi_sign_rule_holds_for_every_symmetric_half_turn() -> None:
    """``2 omega omega^T - I`` is exactly symmetric in float64 (the products commute): its
    polar factor is symmetric too, the angle is pi, and the first nonzero component of the
    returned ``w`` is positive for every axis (it was not for about a third of random axes)."""
    axes = _pi_axes(3000)
    R = 2.0 * axes[:, :, None] * axes[:, None, :] - np.eye(3)
    assert np.array_equal(R, np.swapaxes(R, 1, 2))
    w = log_so3(R)
    assert (_first_nonzero(w) > 0).all(), int((_first_nonzero(w) <= 0).sum())
    sign = np.sign(_first_nonzero(axes))[:, None]
    assert np.abs(w - sign * math.pi * axes).max() <= 4e-15
    assert np.array_equal(np.array([log_so3(r) for r in R[::97]]), w[::97])


def test_log_of_a_half_turn_symmetric_only_up_to_rounding_is_either_logarithm() -> None:
    """``exp_so3(pi omega)`` and SciPy's half turns are not exactly symmetric: rotations by
    ``pi - O(eps)`` whose skew part is rounding. The docstring promises no sign there, only
    ``+-pi omega`` to rounding, the angle at most pi, and ``exp(log R) = R``."""
    axes = _pi_axes(600)
    for R in (exp_so3(math.pi * axes), Rotation.from_rotvec(math.pi * axes).as_matrix()):
        w = log_so3(R)
        assert (np.linalg.norm(w, axis=1) <= math.pi * (1 + 4e-16)).all()
        err = np.minimum(
            np.abs(w - math.pi * axes).max(axis=1), np.abs(w + math.pi * axes).max(axis=1)
        )
        assert err.max() <= 4e-15
        assert np.abs(exp_so3(w) - R).max() <= 4e-15


def test_log_axis_angle_matches_reference() -> None:
    for name, _, R in LOG_MATRICES[::3]:
        omega, t = log_so3_axis_angle(R)
        ref, at_pi = mp_log_reference(R)
        tau_ref = float(mpmath.sqrt(sum(x**2 for x in ref)))
        assert 0.0 <= t <= math.pi
        bound = 2e-15 * max(1.0, tau_ref) if tau_ref >= 1e-6 else 1e-15 * tau_ref
        assert abs(t - tau_ref) <= bound, f"angle error {abs(t - tau_ref):.3g} for {name}"
        assert abs(np.linalg.norm(omega) - 1.0) <= 4e-16
        if tau_ref > 0:
            omega_ref = [x / tau_ref for x in ref]
            err = mp_dist(omega, omega_ref)
            if at_pi:
                err = min(err, mp_dist(-omega, omega_ref))
            assert err <= 2e-15, f"axis error {err:.3g} for {name}"
        assert np.linalg.norm(omega * t - log_so3(R)) <= 1e-15 * t, name
    omega, t = log_so3_axis_angle(np.eye(3))
    assert np.array_equal(omega, [0.0, 0.0, 1.0]) and t == 0.0
    # tiny angles keep full relative precision in both omega and tau (no underflow in the norm)
    omega, t = log_so3_axis_angle(mp_round(mp_exp(AXES["generic 0"] * 1e-300)))
    assert abs(t - 1e-300) <= 2e-16 * 1e-300
    assert np.linalg.norm(omega - AXES["generic 0"]) <= 4e-16


# ----------------------------------------------------------------------------------------------
# noisy rotations
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [1e-12, 1e-10, 1e-8])
def test_log_of_noisy_rotation_is_log_of_nearest_rotation(noise: float) -> None:
    rng = np.random.default_rng(7)
    keep = (0.0, 1e-8, 1e-4, 1.0, math.pi / 2, 2.0, 3.0, math.pi - 1e-8)
    picks = [(n, t) for n, t in LOG_CASES if t in keep]
    picks += [(n, math.pi) for n in ("x", "generic 1")]
    worst = 0.0
    for name, tau in picks:
        R = mp_round(mp_exp(AXES[name] * tau))
        E = rng.uniform(-noise, noise, size=(3, 3))
        Rn = R + E
        w = log_so3(Rn)
        assert np.isfinite(w).all()
        ref, at_pi = mp_log_reference(Rn)
        err = mp_dist(w, ref)
        if at_pi or tau > 3.1:
            err = min(err, mp_dist(-w, ref))
        worst = max(worst, err / np.abs(E).max())
        assert err <= 10 * np.abs(E).max(), f"noisy log error {err:.3g}, {name}, {tau!r}"
    print(f"noise {noise:g}: worst error / noise = {worst:.2f}")


@st.composite
def noisy_rotations(draw) -> tuple[np.ndarray, float, float]:
    """``(R, tau, eps)``: ``R = Q0 (I + eps S)`` in float64, ``Q0`` the rounded rotation by
    ``tau in (0, pi]`` about a random axis, ``S`` random symmetric with ``|S|_2 = 1``."""
    v = np.array(draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
    axis = v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-3 else AXES["generic 3"]
    tau = draw(
        st.one_of(
            st.floats(min_value=1e-300, max_value=1e-3),
            st.floats(min_value=1e-3, max_value=math.pi - 1e-3),
            st.floats(min_value=1e-14, max_value=1e-3).map(lambda d: math.pi - d),
            st.just(math.pi),
        )
    )
    eps = 10.0 ** draw(st.floats(min_value=-12, max_value=-6))
    s00, s11, s22, s01, s02, s12 = draw(st.lists(st.floats(-1, 1), min_size=6, max_size=6))
    S = np.array([[s00, s01, s02], [s01, s11, s12], [s02, s12, s22]])
    norm = np.linalg.norm(S, 2)
    S = S / norm if norm > 1e-3 else np.diag([1.0, -0.5, 0.25])
    Q0 = mp_round(mp_exp(axis * tau))
    return Q0 @ (np.eye(3) + eps * S), tau, eps


@pytest.mark.slow  # a 50-digit sweep of every regime: in make test, not make check
@settings(max_examples=300, deadline=None, derandomize=os.environ.get("CI") == "true")
@given(noisy_rotations())
def test_log_of_noisy_rotation_is_log_of_polar_factor(case) -> None:
    """Not only to first order: ``|log_so3(R) - log Q| <= 2e-15 max(1, t) + 30 e**3``, where
    ``Q`` is the polar factor of ``R`` and ``e = max |R^T R - I|`` (at most about 2 eps).

    ``log_so3`` uses ``R (I - E/2 + 3 E**2/8)``, ``E = R^T R - I``, which is ``Q`` up to
    ``5/16 |E|_2**3`` (``|E|_2 <= 3 e``); the log amplifies it by at most about 3.5. Without the
    correction the error is of the order of ``eps`` (0.05 ``eps`` to 3.5 ``eps`` measured),
    far above the bound for every ``eps``.
    """
    R, tau, eps = case
    e = float(np.abs(R.T @ R - np.eye(3)).max())
    w = log_so3(R, tol=1e-5)  # e reaches 2e-6 at eps = 1e-6, above the default tol
    ref, at_pi = mp_log_reference(R)
    with mpmath.workdps(DPS):
        tau_ref = mpmath.sqrt(sum(x**2 for x in ref))
        err = mp_dist(w, ref)
        if at_pi:
            err = min(err, mp_dist(-w, ref))
        elif tau_ref > math.pi - 1e-5:
            # the same rotation as ref, the other side of pi: w_ref (1 - 2 pi / t_ref)
            err = min(err, mp_dist(w, ref * (1 - 2 * mpmath.pi / tau_ref)))
    bound = 2e-15 * max(1.0, float(tau_ref)) + 30 * e**3
    target(err / bound, label="error / bound")
    assert err <= bound, f"error {err:.3g} > {bound:.3g} at tau = {tau!r}, eps = {eps:.3g}"


def test_polar_correction_is_third_order() -> None:
    """``(1 + x)^(-1/2) = 1 - x/2 + 3 x**2/8 - 5 x**3/16 + O(x**4)`` (SymPy), and where the
    cubic term dominates rounding (``e`` = 1e-4 ... 1e-2) the log error is within ``30 e**3``."""
    x = sympy.symbols("x")
    series = sympy.series((1 + x) ** sympy.Rational(-1, 2), x, 0, 4).removeO()
    expected = 1 - x / 2 + sympy.Rational(3, 8) * x**2 - sympy.Rational(5, 16) * x**3
    assert sympy.expand(series - expected) == 0
    rng = np.random.default_rng(11)
    for size in (1e-4, 1e-3, 1e-2):
        for tau in (0.3, 2.0, 3.1):
            axis = _unit(rng.normal(size=3))
            A = rng.normal(size=(3, 3))
            S = (A + A.T) / np.linalg.norm(A + A.T, 2)
            R = mp_round(mp_exp(axis * tau)) @ (np.eye(3) + size * S)
            e = float(np.abs(R.T @ R - np.eye(3)).max())
            ref, _ = mp_log_reference(R)
            err = mp_dist(log_so3(R, tol=0.1), ref)
            assert err <= 30 * e**3, f"error {err:.3g} > 30 e**3 = {30 * e**3:.3g} at {size:g}"
            assert err >= 1e-3 * e**3 or size < 1e-3  # the cubic term is there, above rounding


def test_log_trace_outside_range_is_finite() -> None:
    above = np.eye(3) + np.diag([1e-9, 2e-9, 1e-9])  # trace > 3
    w = log_so3(above)
    assert np.isfinite(w).all() and np.linalg.norm(w) <= 1e-8
    below = np.diag([1.0 + 1e-9, -1.0 - 1e-9, -1.0 - 1e-9])  # trace < -1
    w = log_so3(below)
    assert np.isfinite(w).all()
    assert np.allclose(np.abs(w), [math.pi, 0.0, 0.0], rtol=0, atol=1e-8)
    mixed = mp_round(mp_exp(AXES["generic 2"] * (math.pi - 1e-12))) - 1e-9 * np.eye(3)
    w = log_so3(mixed)  # trace below -1 near pi with a skew part
    assert np.isfinite(w).all()
    assert abs(np.linalg.norm(w) - math.pi) <= 1e-8


# -- the graded inputs of so3-exp-log ------------------------------------------------------------


def _hat_literal(w: np.ndarray) -> np.ndarray:
    """[w]x built from cross products with the basis vectors (column j = w x e_j)."""
    return np.column_stack([np.cross(w, e) for e in np.eye(3)])


def test_expected_values_of_the_graded_inputs_agree_with_independent_oracles() -> None:
    """The grader's expected values (the reference on the catalogue's inputs of so3-exp-log)
    against cross products, SciPy's expm and SciPy's Rotation; and the grader judges SciPy's
    values (an independent implementation) as passing."""
    from scipy.linalg import expm

    from grader.catalogue import VERDICTS, Assignment
    from grader.verdicts import Status

    assignment = Assignment.load(ROOT / "notebooks" / "so3-exp-log")
    for test in assignment.tests:
        if test.kind == VERDICTS:
            continue
        grade_id, inputs = test.grade_id, assignment.inputs[test.grade_id]
        either = test.either_sign_mask(len(inputs))
        reference = assignment.reference(test.function)
        for i, x in enumerate(inputs):
            e = reference(x)
            if test.function == "hat":
                np.testing.assert_array_equal(e, _hat_literal(x), err_msg=grade_id)
            elif test.function == "vee":
                skew = np.array([x[2, 1] - x[1, 2], x[0, 2] - x[2, 0], x[1, 0] - x[0, 1]]) / 2
                np.testing.assert_allclose(e, skew, rtol=0, atol=1e-13, err_msg=grade_id)
            elif test.function == "exp_so3":
                scale = max(1.0, float(np.linalg.norm(x)))
                np.testing.assert_allclose(
                    e, expm(_hat_literal(x)), rtol=0, atol=1e-13 * scale, err_msg=grade_id
                )
            else:
                oracle = Rotation.from_matrix(x).as_rotvec()
                error = np.max(np.abs(e - oracle))
                if either is not None and either[i]:
                    error = min(error, np.max(np.abs(e + oracle)))
                    assert abs(np.linalg.norm(e) - np.pi) < 1e-7, grade_id
                assert error < 1e-9, f"{grade_id}[{i}]: off by {error:.3g} from SciPy"
                assert np.linalg.norm(e) <= np.pi + 1e-12
        if test.function == "exp_so3":
            values = [expm(_hat_literal(x)).tolist() for x in inputs]
        elif test.function == "log_so3":
            values = [Rotation.from_matrix(x).as_rotvec().tolist() for x in inputs]
        else:
            continue
        payload = {"grade_id": grade_id, "results": [[value, None] for value in values]}
        assert assignment.judge(test, [payload]).status == Status.PASSED, grade_id
