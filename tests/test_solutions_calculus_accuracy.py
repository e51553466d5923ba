"""Accuracy of the SE(3) Jacobians, plus/minus and interpolation against 50-digit mpmath.

The reference is written here with mpmath only (it shares no code with ``solutions``):

- ``exp``: ``R = I + A W + B W**2``, ``p = v + B (w x v) + C (w x (w x v))`` of the float64
  twist taken as exact, with ``A, B, C`` summed as power series (closed forms for ``t**2 > 4``,
  which lose no digit there), at 90 digits.
- the Jacobians by their definition, central differences of that ``exp`` at 90 digits with step
  ``1e-30`` (truncation about ``1e-60`` relative): column ``j`` of ``J_l`` is
  ``vee((exp(xi + h e_j) - exp(xi - h e_j))/(2h) exp(-xi))``, of ``J_r`` the same with
  ``exp(-xi)`` on the left; the inverses by ``mpmath.inverse`` of those. Checked against the
  series ``sum ad**n/(n + 1)!`` of the 6x6 matrix at a few points, and the closed form of ``Q``
  (the formula of the module's docstring, evaluated in mpmath) against the same series.
- ``log``: the principal logarithm of the orthogonal polar factor of the float64 rotation block
  (Newton ``X <- (X + X^-T)/2``), ``v`` from ``V(w) v = p``.

Bounds: the Jacobians and their inverses within 1e-14 (Frobenius, relative to the reference's
norm) for ``tau`` from 0 to ``2 pi - 0.1`` and ``|v|`` from 1e-8 to 1e3, except the inverses
near ``2 pi``, whose bound is ``max(1e-14, 2 eps 2 tau/(2 pi - tau))`` (wider from
``tau = 5.9``; 5.5e-14 at ``2 pi - 0.1``): ``J_l(w)**-1`` grows like ``1/(2 pi - tau)`` and the
upper-right block of ``J_l(xi)**-1`` holds it squared, so a relative change of ``tau`` is
amplified ``2 tau/(2 pi - tau)`` times (124 at ``2 pi - 0.1``), and the module rounds ``tau``.
``plus``: within ``4e-15`` (Frobenius of the rotation block; ``4e-15 max(1, |p|, |v|)`` for the
translation), ``minus`` within the bounds of ``log_se3`` (``4e-15 max(1, t)``,
``4e-15 max(1, |v|)``), ``interpolate_se3`` within ``8e-15`` (rotation) and
``8e-15 max(1, |p0|, |p1|)`` (translation).
"""

from __future__ import annotations

import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest

from solutions import (
    calculus,
    interpolate_se3,
    left_jacobian_se3,
    left_jacobian_se3_inv,
    minus_se3,
    minus_so3,
    plus_se3,
    plus_so3,
    right_jacobian_se3,
    right_jacobian_se3_inv,
)
from tests.oracles import mp_polar

FD_DPS = 80
DPS = 50
STEP = mpmath.mpf(10) ** -28
EPS = 2.0**-52

# ----------------------------------------------------------------------------------------------
# mpmath reference
# ----------------------------------------------------------------------------------------------


def _mp(x: float) -> mpmath.mpf:
    return mpmath.mpf(float(x))


def _abc(t2: mpmath.mpf) -> tuple[mpmath.mpf, mpmath.mpf, mpmath.mpf]:
    """``sin t/t``, ``(1 - cos t)/t**2``, ``(t - sin t)/t**3`` at the working precision: power
    series below ``t**2 = 1e-2``, closed forms above (which lose at most 3 of 80 digits)."""
    if t2 > mpmath.mpf("0.01"):
        t = mpmath.sqrt(t2)
        return mpmath.sin(t) / t, (1 - mpmath.cos(t)) / t2, (t - mpmath.sin(t)) / (t * t2)
    tiny = mpmath.mpf(10) ** -(mpmath.mp.dps + 5)
    out = []
    for first in (1, 2, 3):
        total, term, k = mpmath.mpf(0), 1 / mpmath.factorial(first), 0
        while abs(term) > tiny or k < 2:
            total += term
            k += 1
            term = -term * t2 / ((2 * k + first - 1) * (2 * k + first))
        out.append(total)
    return out[0], out[1], out[2]


def _hat(w: list) -> mpmath.matrix:
    return mpmath.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _cross(a: list, b: list) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def mp_exp(xi: list) -> mpmath.matrix:
    """``exp(hat(xi))`` (4x4) of an mpmath twist ``(v, w)``."""
    v, w = xi[:3], xi[3:]
    a, b, c = _abc(sum(x * x for x in w))
    W = _hat(w)
    R = mpmath.eye(3) + a * W + b * (W * W)
    wv = _cross(w, v)
    wwv = _cross(w, wv)
    T = mpmath.eye(4)
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, j]
        T[i, 3] = v[i] + b * wv[i] + c * wwv[i]
    return T


def _vee(M: mpmath.matrix) -> list:
    return [M[0, 3], M[1, 3], M[2, 3], M[2, 1], M[0, 2], M[1, 0]]


def mp_jacobian(xi: np.ndarray, right: bool) -> mpmath.matrix:
    """``J_l(xi)`` (or ``J_r``) by central differences of ``mp_exp``, 80 digits."""
    with mpmath.workdps(FD_DPS):
        x = [_mp(c) for c in xi]
        inverse = mp_exp([-c for c in x])
        J = mpmath.zeros(6, 6)
        for j in range(6):
            up, down = list(x), list(x)
            up[j] += STEP
            down[j] -= STEP
            D = (mp_exp(up) - mp_exp(down)) / (2 * STEP)
            col = _vee(inverse * D if right else D * inverse)
            for i in range(6):
                J[i, j] = col[i]
        return J


def mp_series_jacobian(xi: np.ndarray) -> mpmath.matrix:
    """``sum_n ad**n/(n + 1)!`` with ``ad = [[W, V], [0, W]]``, 60 digits, by blocks: the
    diagonal blocks ``sum_n W**n/(n + 1)!`` and the upper-right one
    ``sum_n P_n/(n + 2)!``, ``P_n = sum_{i + j = n} W**i V W**j = W P_(n-1) + V W**n`` (the
    upper-right block of ``ad**(n + 1)``)."""
    with mpmath.workdps(60):
        x = [_mp(c) for c in xi]
        W, V = _hat(x[3:]), _hat(x[:3])
        J, Q = mpmath.eye(3), V / 2
        W_n, P_n, n = mpmath.eye(3), V / 2, 0
        tiny = mpmath.mpf(10) ** -65 * max(1, mpmath.mnorm(V, "f"))
        while n < 3 or mpmath.mnorm(W_n, "f") > tiny or mpmath.mnorm(P_n, "f") > tiny:
            n += 1
            W_n = W_n * W / (n + 1)  # W**n / (n + 1)!
            P_n = (W * P_n + V * W_n) / (n + 2)  # P_n / (n + 2)!
            J += W_n
            Q += P_n
        out = mpmath.zeros(6, 6)
        for i in range(3):
            for j in range(3):
                out[i, j] = out[i + 3, j + 3] = J[i, j]
                out[i, j + 3] = Q[i, j]
        return out


def mp_q_closed_form(xi: np.ndarray) -> mpmath.matrix:
    """The closed form of the module's docstring, ``Q = B V + C (v w^T + w v^T - 2 (w.v) I) +
    (w.v) (E W + F W**2)``, evaluated at 60 digits (``tau > 0``)."""
    with mpmath.workdps(60):
        v, w = [_mp(c) for c in xi[:3]], [_mp(c) for c in xi[3:]]
        t = mpmath.sqrt(sum(c * c for c in w))
        s, c = mpmath.sin(t), mpmath.cos(t)
        B = (1 - c) / t**2
        C = (t - s) / t**3
        E = (t * s - 2 * (1 - c)) / t**4
        F = -(2 * t - 3 * s + t * c) / t**5
        W, V = _hat(w), _hat(v)
        vw = mpmath.matrix(3, 3)
        for i in range(3):
            for j in range(3):
                vw[i, j] = v[i] * w[j] + w[i] * v[j]
        dot = sum(a * b for a, b in zip(v, w, strict=True))
        return B * V + C * (vw - 2 * dot * mpmath.eye(3)) + dot * (E * W + F * (W * W))


def relative(A: np.ndarray, ref: mpmath.matrix) -> float:
    """``|A - ref|_F / |ref|_F`` at 50 digits."""
    n = A.shape[0]
    with mpmath.workdps(DPS):
        diff = sum((_mp(A[i, j]) - ref[i, j]) ** 2 for i in range(n) for j in range(n))
        norm = sum(ref[i, j] ** 2 for i in range(n) for j in range(n))
        return float(mpmath.sqrt(diff / norm))


# ----------------------------------------------------------------------------------------------
# The cases
# ----------------------------------------------------------------------------------------------

_rng = np.random.default_rng(20261221)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


AXES = [
    np.array([1.0, 0.0, 0.0]),
    np.array([0.0, 0.0, -1.0]),
    _unit([3e-13, 1.0, 1e-12]),
    _unit([1.0, 1.0, 1.0]),
    _unit(_rng.normal(size=3)),
    _unit(_rng.normal(size=3)),
]
# the series thresholds: tau**2 = 1e-6 (J_l(w), B) and tau**2 = 1/4 (C, E, F of Q)
ANGLES = [0.0, 1e-300, 1e-12, 0.999e-3, 1.001e-3, 0.1, 0.4999, 0.5001, 1.0, 2.0, 3.0]
ANGLES += [math.pi - 1e-4, math.pi - 1e-10, math.pi, 4.0, 5.5, 2 * math.pi - 0.1]
KINDS = [
    (kind, size) for size in (1e-8, 1.0, 1e3) for kind in ("along", "perpendicular", "generic")
]


def twist(axis: np.ndarray, tau: float, kind: str, size: float) -> np.ndarray:
    if kind == "zero":
        v = np.zeros(3)
    elif kind == "along":
        v = size * axis
    else:
        g = _unit(np.cross(axis, [0.3, -0.5, 0.8]) + (0.0 if kind == "perpendicular" else axis))
        v = size * g
    return np.concatenate([v, tau * axis])


# per angle: two of the nine (kind, size), each of the nine at four angles or more; no
# translation at every third angle
CASES = []
for n, tau in enumerate(ANGLES):
    axis = AXES[n % len(AXES)]
    if n % 3 == 0:
        CASES.append((tau, "zero", 0.0, twist(axis, tau, "zero", 0.0)))
    for m in range(2):
        kind, size = KINDS[(2 * n + m) % len(KINDS)]
        CASES.append((tau, kind, size, twist(axis, tau, kind, size)))


@pytest.fixture(scope="module")
def references() -> list[tuple[mpmath.matrix, mpmath.matrix]]:
    """``(J_l, J_r)`` of every case, by central differences."""
    return [(mp_jacobian(c[3], right=False), mp_jacobian(c[3], right=True)) for c in CASES]


# ----------------------------------------------------------------------------------------------
# The reference and the formula
# ----------------------------------------------------------------------------------------------


def test_finite_difference_reference_is_the_series_of_ad() -> None:
    for tau, kind, size in [(0.0, "generic", 1e3), (0.7, "along", 1.0), (5.5, "generic", 1e3)]:
        xi = twist(AXES[4], tau, kind, size)
        S = mp_series_jacobian(xi)
        for right, sign in ((False, 1), (True, -1)):
            J = mp_jacobian(xi, right)
            S_ = S if sign > 0 else mp_series_jacobian(-xi)
            with mpmath.workdps(DPS):
                err = mpmath.mnorm(J - S_, "f") / mpmath.mnorm(S_, "f")
            assert err < mpmath.mpf(10) ** -45, (tau, kind, right, err)


def test_closed_form_of_q_is_the_series() -> None:
    """The displayed closed form of ``Q`` equals the upper-right block of the series, from
    ``tau = 1e-3`` to ``2 pi - 0.1``, translations along, across and generic (50 digits)."""
    for n, tau in enumerate([1e-3, 1.0, math.pi, 2 * math.pi - 0.1]):
        kinds = ("along", "perpendicular", "generic") if n in (1, 2) else ("generic",)
        for kind in kinds:
            xi = twist(AXES[n % len(AXES)], tau, kind, 2.5)
            S = mp_series_jacobian(xi)
            Q = mp_q_closed_form(xi)
            with mpmath.workdps(DPS):
                err = max(abs(Q[i, j] - S[i, j + 3]) for i in range(3) for j in range(3))
            assert err < mpmath.mpf(10) ** -45, (tau, kind, err)


def test_series_of_the_q_coefficients_and_their_truncation() -> None:
    """The module's series constants are the float64 roundings of the exact coefficients, and
    the seven terms of each are within 2e-18 (relative) of the closed forms at ``tau**2 = 1/4``
    (the threshold), at 50 digits."""
    fact = math.factorial
    exact = {
        "C": [Fraction((-1) ** k, fact(2 * k + 3)) for k in range(7)],
        "E": [Fraction((-1) ** m * (2 - 2 * m), fact(2 * m)) for m in range(2, 9)],
        "F": [Fraction(-((-1) ** k) * (2 * k - 2), fact(2 * k + 1)) for k in range(2, 9)],
    }
    module = {"C": calculus._SERIES_C, "E": calculus._SERIES_E, "F": calculus._SERIES_F}
    for name, coefficients in exact.items():
        assert list(module[name]) == [float(c) for c in coefficients], name
    assert calculus.Q_SERIES_MAX_ANGLE_SQ == 0.25
    with mpmath.workdps(DPS):
        for t2 in (mpmath.mpf("0.25"), mpmath.mpf("0.01")):
            t = mpmath.sqrt(t2)
            s, c = mpmath.sin(t), mpmath.cos(t)
            closed = {
                "C": (t - s) / t**3,
                "E": (t * s - 2 * (1 - c)) / t**4,
                "F": -(2 * t - 3 * s + t * c) / t**5,
            }
            for name, coefficients in exact.items():
                series = sum(
                    mpmath.mpf(q.numerator) / q.denominator * t2**k
                    for k, q in enumerate(coefficients)
                )
                assert abs(series / closed[name] - 1) < 2e-18, (name, t2)


# ----------------------------------------------------------------------------------------------
# The Jacobians
# ----------------------------------------------------------------------------------------------


def _inverse_bound(tau: float) -> float:
    """1e-14, or two eps times the condition number ``2 tau/(2 pi - tau)`` where larger."""
    return max(1e-14, 2 * EPS * 2 * tau / (2 * math.pi - tau))


def test_jacobians_match_the_definition(references, record_property) -> None:
    xis = np.array([c[3] for c in CASES])
    got = {
        "J_l": left_jacobian_se3(xis),
        "J_r": right_jacobian_se3(xis),
        "J_l^-1": left_jacobian_se3_inv(xis),
        "J_r^-1": right_jacobian_se3_inv(xis),
    }
    worst: dict[str, float] = {}
    for i, (tau, kind, size, _) in enumerate(CASES):
        Jl, Jr = references[i]
        with mpmath.workdps(FD_DPS):
            refs = {
                "J_l": Jl,
                "J_r": Jr,
                "J_l^-1": mpmath.inverse(Jl),
                "J_r^-1": mpmath.inverse(Jr),
            }
        for name, ref in refs.items():
            err = relative(got[name][i], ref)
            bound = _inverse_bound(tau) if name.endswith("-1") else 1e-14
            key = f"{name} {'tau > 5' if tau > 5 else 'tau <= 5'}"
            worst[key] = max(worst.get(key, 0.0), err)
            assert err <= bound, f"{name} relative error {err:.3g} at tau {tau!r}, {kind} {size:g}"
    record_property("jacobian_worst_relative", worst)
    print("worst relative errors:", worst)


def test_inverse_bound_near_two_pi_is_conditioning() -> None:
    """The wider bound of the inverses near ``2 pi`` is the conditioning, not a fault: at
    ``tau = 2 pi - 0.1`` the exact inverse at the next float64 ``tau`` (one ulp, a relative
    change of 1.4e-16) differs by more than 1e-14, ``2 tau/(2 pi - tau)`` (124) times that
    change, to 10 %. The module rounds ``tau`` (``sqrt`` of ``|w|**2``) once or twice."""
    xi = twist(AXES[0], 2 * math.pi - 0.1, "generic", 1.0)
    xi_next = xi.copy()
    xi_next[3] = np.nextafter(xi[3], 10.0)
    with mpmath.workdps(FD_DPS):
        ref = mpmath.inverse(mp_jacobian(xi, right=False))
        ref_next = mpmath.inverse(mp_jacobian(xi_next, right=False))
        move = float(mpmath.mnorm(ref - ref_next, "f") / mpmath.mnorm(ref, "f"))
    tau = xi[3]
    change = (xi_next[3] - tau) / tau
    assert move > 1e-14
    assert abs(move / (change * 2 * tau / (2 * math.pi - tau)) - 1) < 0.1, move


# ----------------------------------------------------------------------------------------------
# plus, minus, interpolation
# ----------------------------------------------------------------------------------------------


def mp_log(T: mpmath.matrix) -> list:
    """``(v, w)`` of the principal logarithm of the polar factor of ``T`` (angle below pi)."""
    Q = mp_polar(T[:3, :3])
    with mpmath.workdps(DPS + 10):
        a = [(Q[2, 1] - Q[1, 2]) / 2, (Q[0, 2] - Q[2, 0]) / 2, (Q[1, 0] - Q[0, 1]) / 2]
        s = mpmath.sqrt(sum(x**2 for x in a))
        c = (Q[0, 0] + Q[1, 1] + Q[2, 2] - 1) / 2
        w = [x * mpmath.atan2(s, c) / s for x in a] if s > 0 else [mpmath.mpf(0)] * 3
        _, b, cc = _abc(sum(x * x for x in w))
        W = _hat(w)
        V = mpmath.eye(3) + b * W + cc * (W * W)
        v = mpmath.lu_solve(V, mpmath.matrix([T[i, 3] for i in range(3)]))
        return [v[0], v[1], v[2], *w]


def _to_mp(T: np.ndarray) -> mpmath.matrix:
    return mpmath.matrix([[_mp(x) for x in row] for row in T])


def _rounded(M: mpmath.matrix) -> np.ndarray:
    return np.array([[float(M[i, j]) for j in range(M.cols)] for i in range(M.rows)])


def _error_rotation_translation(T: np.ndarray, ref: mpmath.matrix) -> tuple[float, float]:
    with mpmath.workdps(DPS):
        rot = mpmath.sqrt(sum((_mp(T[i, j]) - ref[i, j]) ** 2 for i in range(3) for j in range(3)))
        tr = mpmath.sqrt(sum((_mp(T[i, 3]) - ref[i, 3]) ** 2 for i in range(3)))
        return float(rot), float(tr)


# (angle, kind, size) of the relative motions: every regime of the log except exactly pi
MOTIONS = [
    (0.0, "generic", 1.0),
    (1e-300, "along", 1e-8),
    (1e-8, "perpendicular", 1e3),
    (0.3, "generic", 1e-8),
    (1.0, "along", 1e3),
    (3.0, "perpendicular", 1.0),
    (math.pi - 1e-6, "generic", 1e3),
]
_BASE = [
    np.eye(4),
    _rounded(mp_exp([_mp(c) for c in [1.5, -20.0, 300.0, 0.4, -2.0, 1.1]])),
]


def _inverse_transform(T: mpmath.matrix) -> mpmath.matrix:
    """``[[R^T, -R^T p], [0, 1]]`` of an mpmath transform."""
    inv = mpmath.eye(4)
    for r in range(3):
        for c in range(3):
            inv[r, c] = T[c, r]
        inv[r, 3] = -sum(T[k, r] * T[k, 3] for k in range(3))
    return inv


@pytest.fixture(scope="module")
def pairs() -> list[tuple[np.ndarray, np.ndarray, np.ndarray, mpmath.matrix, list]]:
    """``(T0, xi, T1, exact, log)``: ``T1`` the float64 rounding of the ``exact`` ``T0 exp(xi)``,
    ``log`` the reference logarithm of ``T0^-1 T1`` (``T0^-1`` as ``[[R0^T, -R0^T p0], [0, 1]]``
    of the float64 ``T0``)."""
    out = []
    for n, (tau, kind, size) in enumerate(MOTIONS):
        xi = twist(AXES[n % len(AXES)], tau, kind, size)
        for T0 in _BASE:
            with mpmath.workdps(DPS + 10):
                exact = _to_mp(T0) * mp_exp([_mp(c) for c in xi])
                T1 = _rounded(exact)
                log = mp_log(_inverse_transform(_to_mp(T0)) * _to_mp(T1))
            out.append((T0, xi, T1, exact, log))
    return out


def test_plus_se3_and_plus_so3_match_mpmath(pairs) -> None:
    T = plus_se3(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
    R = plus_so3(np.array([p[0][:3, :3] for p in pairs]), np.array([p[1][3:] for p in pairs]))
    for i, (T0, xi, _, exact, _) in enumerate(pairs):
        scale = max(1.0, float(np.linalg.norm(T0[:3, 3])), float(np.linalg.norm(xi[:3])))
        rot, tr = _error_rotation_translation(T[i], exact)
        assert rot <= 4e-15 and tr <= 4e-15 * scale, (i, rot, tr / scale)
        assert np.array_equal(T[i, 3], [0.0, 0.0, 0.0, 1.0])
        with mpmath.workdps(DPS):
            # the rotation block of T0 exp((0, w)) is R0 exp(w)
            exact_R = _to_mp(T0) * mp_exp([mpmath.mpf(0)] * 3 + [_mp(c) for c in xi[3:]])
        rot_so3, _ = _error_rotation_translation(np.pad(R[i], ((0, 1), (0, 1))), exact_R)
        assert rot_so3 <= 4e-15, (i, rot_so3)


def _distance(x: np.ndarray, ref: list) -> float:
    with mpmath.workdps(DPS):
        return float(mpmath.sqrt(sum((_mp(a) - b) ** 2 for a, b in zip(x, ref, strict=True))))


def test_minus_se3_and_minus_so3_match_mpmath(pairs) -> None:
    T0s, T1s = np.array([p[0] for p in pairs]), np.array([p[2] for p in pairs])
    got = minus_se3(T1s, T0s)
    got_so3 = minus_so3(T1s[:, :3, :3], T0s[:, :3, :3])
    for i, (*_, ref) in enumerate(pairs):
        t = max(1.0, _distance(np.zeros(3), ref[3:]))
        size_v = max(1.0, _distance(np.zeros(3), ref[:3]))
        assert _distance(got[i, 3:], ref[3:]) <= 4e-15 * t, i
        assert _distance(got_so3[i], ref[3:]) <= 4e-15 * t, i
        assert _distance(got[i, :3], ref[:3]) <= 4e-15 * size_v, i


def test_interpolate_se3_matches_mpmath(pairs) -> None:
    T0s, T1s = np.array([p[0] for p in pairs]), np.array([p[2] for p in pairs])
    for s in (0.25, 0.5, -0.5, 2.0):
        got = interpolate_se3(T0s, T1s, s)
        for i, (T0, _, T1, _, log) in enumerate(pairs):
            with mpmath.workdps(DPS + 10):
                ref = _to_mp(T0) * mp_exp([mpmath.mpf(s) * x for x in log])
            scale = max(1.0, float(np.linalg.norm(T0[:3, 3])), float(np.linalg.norm(T1[:3, 3])))
            rot, tr = _error_rotation_translation(got[i], ref)
            assert rot <= 8e-15 * max(1.0, abs(s)), (i, s, rot)
            assert tr <= 8e-15 * max(1.0, abs(s)) * scale, (i, s, tr / scale)
