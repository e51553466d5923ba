"""Accuracy of the reference exp_se3 / log_se3 / exp_se2 / log_se2 against 50-digit mpmath.

The reference is written here with mpmath only (it shares no code with ``solutions``):

- ``exp``: the float64 twist is taken as exact. ``R = I + A W + B W**2`` and
  ``p = V v = v + B (w x v) + C (w x (w x v))`` with the power series
  ``A = sum (-1)**k t**(2k)/(2k+1)!``, ``B = sum (-1)**k t**(2k)/(2k+2)!``,
  ``C = sum (-1)**k t**(2k)/(2k+3)!`` (``V = sum W**n/(n+1)!``), summed at 70 digits until the
  terms are below 1e-75: no cancellation and no 0/0 at any angle (closed forms for ``t > 8``).
  Checked against ``mpmath.expm`` of the 4x4 twist matrix on a sample of cases.
- ``log``: the rotation part is the principal logarithm of the orthogonal polar factor ``Q``
  of the float64 rotation block (Newton ``X <- (X + X^-T)/2``), ``w = a t / sin t``
  (``a = vee((Q - Q^T)/2)``, ``t = atan2(|a|, (tr Q - 1)/2)``), at ``t = pi`` the axis from
  ``(Q + I)/2``; the translation part solves ``V(w) v = p`` with ``V`` from the series.
  Checked: ``expm`` of the twist gives back ``[[Q, p], [0, 1]]`` to 1e-35.
- SE(2): ``R(theta)`` from mpmath's cos and sin, ``V = A I + theta B J`` (``J`` the quarter turn),
  and for the log ``theta = atan2(R10 - R01, R00 + R11)`` (the angle of the polar factor).

Bounds (the issue's): exp rotation block within 2e-15 (Frobenius) for ``|w| <= 2 pi``,
translation within ``2e-15 max(1, |v|)``, bottom row exact; log rotation part within
``4e-15 max(1, t)``, translation within ``4e-15 max(1, |v|)``, relative error of the rotation
part within 1e-15 below ``t = 1e-6``; at ``t = pi`` either of the two twists; a rotation block
off by noise ``e`` (1e-12 ... 1e-8) within ``10 e`` (``10 e max(1, |v|)`` for the translation).
"""

from __future__ import annotations

import math
from pathlib import Path

import mpmath
import numpy as np
import pytest
from scipy.linalg import expm

ROOT = Path(__file__).resolve().parents[1]

from solutions import exp_se2, exp_se3, log_se2, log_se3  # noqa: E402
from tests.oracles import mp_polar  # noqa: E402

DPS = 50
SERIES_DPS = 70

# ----------------------------------------------------------------------------------------------
# mpmath reference
# ----------------------------------------------------------------------------------------------


def _mp(x: float) -> mpmath.mpf:
    return mpmath.mpf(float(x))


def _series(t2: mpmath.mpf, first: int) -> mpmath.mpf:
    """``sum_k (-1)**k t**(2k) / (2k + first)!`` (``first`` = 1, 2, 3 for A, B, C), 70 digits.

    Summed as a power series for ``t**2 <= 64``; above (only the large SE(2) angles), where the
    terms would grow to ``e**t``, from ``sin t / t``, ``(1 - cos t)/t**2``, ``(t - sin t)/t**3``,
    which lose no digit there.
    """
    with mpmath.workdps(SERIES_DPS):
        if t2 > 64:
            t = mpmath.sqrt(t2)
            return [mpmath.sin(t) / t, (1 - mpmath.cos(t)) / t2, (t - mpmath.sin(t)) / t**3][
                first - 1
            ]
        total, term, k = mpmath.mpf(0), 1 / mpmath.factorial(first), 0
        while abs(term) > mpmath.mpf(10) ** -75 or k < 3:
            total += term
            k += 1
            term = -term * t2 / ((2 * k + first - 1) * (2 * k + first))
        return total


def _mp_hat(w: list) -> mpmath.matrix:
    return mpmath.matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _cross(a: list, b: list) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def mp_V(w: list) -> mpmath.matrix:
    """``V(w) = I + B W + C W**2`` from the power series, 70 digits."""
    with mpmath.workdps(SERIES_DPS):
        t2 = sum(x**2 for x in w)
        W = _mp_hat(w)
        return mpmath.eye(3) + _series(t2, 2) * W + _series(t2, 3) * (W * W)


def mp_exp_se3(xi: np.ndarray) -> tuple[mpmath.matrix, list]:
    """``(R, p)`` of ``exp(hat(xi))`` for the exact float64 twist ``xi = (v, w)``."""
    with mpmath.workdps(SERIES_DPS):
        v = [_mp(c) for c in xi[:3]]
        w = [_mp(c) for c in xi[3:]]
        t2 = sum(x**2 for x in w)
        W = _mp_hat(w)
        R = mpmath.eye(3) + _series(t2, 1) * W + _series(t2, 2) * (W * W)
        b, c = _series(t2, 2), _series(t2, 3)
        wv = _cross(w, v)
        wwv = _cross(w, wv)
        p = [v[i] + b * wv[i] + c * wwv[i] for i in range(3)]
        return R, p


def mp_twist_matrix(v: list, w: list) -> mpmath.matrix:
    M = mpmath.zeros(4, 4)
    W = _mp_hat(w)
    for i in range(3):
        for j in range(3):
            M[i, j] = W[i, j]
        M[i, 3] = v[i]
    return M


def mp_log_so3(Q: mpmath.matrix) -> tuple[list, bool]:
    """Principal logarithm of an mpmath rotation, and whether its angle is pi (to 40 digits)."""
    with mpmath.workdps(DPS):
        a = [(Q[2, 1] - Q[1, 2]) / 2, (Q[0, 2] - Q[2, 0]) / 2, (Q[1, 0] - Q[0, 1]) / 2]
        s = mpmath.sqrt(sum(x**2 for x in a))
        c = (Q[0, 0] + Q[1, 1] + Q[2, 2] - 1) / 2
        if s > mpmath.mpf(10) ** -40:
            t = mpmath.atan2(s, c)
            return [x * t / s for x in a], False
        if c > 0:
            return a, False
        S = (Q + mpmath.eye(3)) / 2  # omega omega^T at t = pi
        k = max(range(3), key=lambda i: S[i, i])
        col = [S[i, k] for i in range(3)]
        n = mpmath.sqrt(sum(x**2 for x in col))
        return [mpmath.pi * x / n for x in col], True


def mp_log_se3(T: np.ndarray) -> tuple[list, list, list]:
    """``(v, w, p)`` of the true logarithm of the float64 transform ``T`` (see the docstring)."""
    Q = mp_polar(T[:3, :3])
    w, _ = mp_log_so3(Q)
    with mpmath.workdps(SERIES_DPS):
        p = mpmath.matrix([_mp(T[i, 3]) for i in range(3)])
        v = mpmath.lu_solve(mp_V(w), p)
        return [v[i] for i in range(3)], w, [p[i] for i in range(3)]


def dist(x: np.ndarray, ref: list) -> float:
    """Euclidean distance between a float64 vector and an mpmath vector, at 50 digits."""
    with mpmath.workdps(DPS):
        return float(mpmath.sqrt(sum((_mp(a) - b) ** 2 for a, b in zip(x, ref, strict=True))))


def mp_norm(x: list) -> float:
    with mpmath.workdps(DPS):
        return float(mpmath.sqrt(sum(c**2 for c in x)))


def frobenius(A: np.ndarray, B: mpmath.matrix) -> float:
    n = A.shape[0]
    with mpmath.workdps(DPS):
        return float(
            mpmath.sqrt(sum((_mp(A[i, j]) - B[i, j]) ** 2 for i in range(n) for j in range(n)))
        )


def rounded_transform(R: mpmath.matrix, p: list) -> np.ndarray:
    """The float64 rounding of ``[[R, p], [0, 1]]``."""
    T = np.eye(4)
    for i in range(3):
        for j in range(3):
            T[i, j] = float(R[i, j])
        T[i, 3] = float(p[i])
    return T


# ----------------------------------------------------------------------------------------------
# The cases: axes x angles x translations (kind x size)
# ----------------------------------------------------------------------------------------------

_rng = np.random.default_rng(20261215)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


AXES = {
    "x": np.array([1.0, 0.0, 0.0]),
    "-z": np.array([0.0, 0.0, -1.0]),
    "near y 1e-12": _unit([3e-13, 1.0, 1e-12]),
    "diagonal": _unit([1.0, 1.0, 1.0]),
    "generic 0": _unit(_rng.normal(size=3)),
    "generic 1": _unit(_rng.normal(size=3)),
}
TINY = [0.0, 1e-300, 1e-200, 1e-16, 1e-12, 1e-8, 1e-7, 1e-6]
MODERATE = [1e-5, 1e-3, 0.1, 1.0, math.pi / 2, 2.0, 3.0]
NEAR_PI = [math.pi - d for d in (1e-4, 1e-8, 1e-12)]
BEYOND_PI = [math.pi + 1e-8, 4.0, 5.5, 2 * math.pi - 1e-6, 2 * math.pi]
ANGLES = [*TINY, *MODERATE, *NEAR_PI, math.pi, *BEYOND_PI]
SIZES = [1e-8, 1.0, 1e3]
_GENERIC = _rng.normal(size=(len(AXES), 3))


def translation(kind: str, axis_name: str, size: float) -> np.ndarray:
    """A translation of the kind (along the axis, perpendicular to it, generic) and norm."""
    axis = AXES[axis_name]
    if kind == "along":
        return size * axis
    g = _GENERIC[list(AXES).index(axis_name)]
    if kind == "perpendicular":
        g = g - (g @ axis) * axis
    return size * _unit(g)


KINDS = ["along", "perpendicular", "generic"]
CASES = [("zero", axis, tau, 0.0) for axis in AXES for tau in ANGLES] + [
    (kind, axis, tau, size) for kind in KINDS for axis in AXES for tau in ANGLES for size in SIZES
]


def twist(kind: str, axis: str, tau: float, size: float) -> np.ndarray:
    v = np.zeros(3) if kind == "zero" else translation(kind, axis, size)
    return np.concatenate([v, AXES[axis] * tau])


PURE_TRANSLATIONS = [
    np.array([v0, v1, v2, 0.0, 0.0, 0.0])
    for v0, v1, v2 in ([1e-8, 0, 0], [0.3, -2.0, 1.5], [-1e3, 2e2, 7e2], [0, 0, 1e-300])
]


def _regime(tau: float) -> str:
    if tau < 1e-6:
        return "tiny"
    if tau < math.pi - 1e-5:
        return "moderate"
    if tau < math.pi:
        return "near pi"
    if tau == math.pi:
        return "pi"
    return "beyond pi"


# ----------------------------------------------------------------------------------------------
# exp_se3
# ----------------------------------------------------------------------------------------------


def test_reference_exp_agrees_with_mpmath_expm() -> None:
    """The series reference equals ``mpmath.expm`` of the 4x4 twist matrix (a sample)."""
    picks = [c for c in CASES if c[3] in (0.0, 1e3) and c[2] in (0.0, 1e-8, 1.0, 3.0, math.pi, 5.5)]
    for kind, axis, tau, size in picks[::5]:
        xi = twist(kind, axis, tau, size)
        R, p = mp_exp_se3(xi)
        with mpmath.workdps(DPS + 10):
            E = mpmath.expm(mp_twist_matrix([_mp(c) for c in xi[:3]], [_mp(c) for c in xi[3:]]))
            err = max(abs(E[i, j] - R[i, j]) for i in range(3) for j in range(3))
            err = max(err, max(abs(E[i, 3] - p[i]) for i in range(3)))
            assert err < mpmath.mpf(10) ** -40 * max(1, size), (kind, axis, tau, size)


@pytest.fixture(scope="module")
def exact_exp() -> dict[tuple, tuple[mpmath.matrix, list]]:
    """``mp_exp_se3`` of every case's twist, made once for the tests of exp and log below."""
    return {case: mp_exp_se3(twist(*case)) for case in CASES}


@pytest.mark.slow  # a 50-digit sweep of every regime: in make test, not make check
def test_exp_se3_matches_mpmath(exact_exp, record_property) -> None:
    xis = np.array([twist(*c) for c in CASES] + PURE_TRANSLATIONS)
    labels = CASES + [
        ("pure translation", "-", 0.0, float(np.linalg.norm(x))) for x in PURE_TRANSLATIONS
    ]
    T = exp_se3(xis)
    worst: dict[str, list[float]] = {}
    for i, (kind, axis, tau, size) in enumerate(labels):
        R_ref, p_ref = exact_exp[labels[i]] if i < len(CASES) else mp_exp_se3(xis[i])
        assert np.array_equal(T[i, 3], [0.0, 0.0, 0.0, 1.0]), "bottom row not exact"
        err_R = frobenius(T[i, :3, :3], R_ref)
        err_p = dist(T[i, :3, 3], p_ref) / max(1.0, float(np.linalg.norm(xis[i, :3])))
        key = _regime(tau)
        w = worst.setdefault(key, [0.0, 0.0])
        w[0], w[1] = max(w[0], err_R), max(w[1], err_p)
        where = f"{kind} translation of size {size:g}, axis {axis}, angle {tau!r}"
        assert err_R <= 2e-15, f"rotation block error {err_R:.3g}: {where}"
        assert err_p <= 2e-15, f"translation error {err_p:.3g} max(1, |v|): {where}"
    record_property("exp_se3_worst_rotation_translation", worst)
    print("exp_se3 worst (rotation, translation / max(1, |v|)):", worst)


# ----------------------------------------------------------------------------------------------
# log_se3
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def log_cases(exact_exp) -> tuple[np.ndarray, list, list]:
    """The float64 roundings of the exact ``exp`` of every case (the inputs of the log), their
    labels and their true logarithms (``mp_log_se3``), made once for the tests below."""
    Ts, labels = [], []
    for case in CASES:
        R, p = exact_exp[case]
        Ts.append(rounded_transform(R, p))
        labels.append(case)
    return np.array(Ts), labels, [mp_log_se3(T) for T in Ts]


@pytest.mark.slow  # a 50-digit sweep of every regime: in make test, not make check
def test_log_se3_matches_mpmath(log_cases, record_property) -> None:
    Ts, labels, refs = log_cases
    xi = log_se3(Ts)
    worst: dict[str, list[float]] = {}
    for i, (kind, axis, tau, size) in enumerate(labels):
        v_ref, w_ref, p = refs[i]
        t_ref = mp_norm(w_ref)
        v, w = xi[i, :3], xi[i, 3:]
        assert np.linalg.norm(w) <= math.pi * (1 + 1e-15)
        err_w, err_v = dist(w, w_ref), dist(v, v_ref)
        if abs(t_ref - math.pi) < 1e-15:  # either of the two twists of the same motion
            with mpmath.workdps(DPS):
                other_v = [a + b for a, b in zip(v_ref, _cross(w_ref, p), strict=True)]
                other_w = [-x for x in w_ref]
            err_w, err_v = min((err_w, err_v), (dist(w, other_w), dist(v, other_v)))
        err_w /= max(1.0, t_ref)
        err_v /= max(1.0, mp_norm(v_ref))
        key = _regime(tau)
        worst_k = worst.setdefault(key, [0.0, 0.0, 0.0])
        worst_k[0], worst_k[1] = max(worst_k[0], err_w), max(worst_k[1], err_v)
        where = f"{kind} translation of size {size:g}, axis {axis}, angle {tau!r}"
        assert err_w <= 4e-15, f"rotation part error {err_w:.3g} max(1, t): {where}"
        assert err_v <= 4e-15, f"translation error {err_v:.3g} max(1, |v|): {where}"
        if 0 < t_ref < 1e-6:
            rel = dist(w, w_ref) / t_ref
            worst_k[2] = max(worst_k[2], rel)
            assert rel <= 1e-15, f"relative error {rel:.3g} of the rotation part: {where}"
    record_property("log_se3_worst_rotation_translation_relative", worst)
    print("log_se3 worst (rotation, translation, relative rotation below 1e-6):", worst)


@pytest.mark.slow  # a 50-digit sweep of every regime: in make test, not make check
def test_reference_log_is_a_logarithm(log_cases) -> None:
    """``expm`` of the reference twist gives back ``[[Q, p], [0, 1]]`` (a sample)."""
    Ts, labels, refs = log_cases
    for i in range(0, len(labels), 37):
        v_ref, w_ref, p = refs[i]
        Q = mp_polar(Ts[i, :3, :3])
        with mpmath.workdps(DPS + 10):
            E = mpmath.expm(mp_twist_matrix(v_ref, w_ref))
            err = max(abs(E[r, c] - Q[r, c]) for r in range(3) for c in range(3))
            err = max(err, max(abs(E[r, 3] - p[r]) for r in range(3)))
        assert err < mpmath.mpf(10) ** -35 * max(1, mp_norm(p)), labels[i]


def test_log_se3_of_pure_translations_is_exact() -> None:
    T = np.tile(np.eye(4), (len(PURE_TRANSLATIONS), 1, 1))
    T[:, :3, 3] = [x[:3] for x in PURE_TRANSLATIONS]
    assert np.array_equal(log_se3(T), np.array(PURE_TRANSLATIONS))


def test_the_two_twists_at_pi() -> None:
    """At an angle of exactly pi, ``(v, w)`` and ``(v + w x p, -w)`` are both logarithms of
    ``T`` (50 digits, exact pi). The second is ``(-v + 2 (v . o) o, -w)`` (``o`` the unit axis:
    the same pitch): it is ``(-v, -w)`` only when ``p`` has no component along the axis.
    log_se3 returns the one with the ``w`` of log_so3 (first nonzero component positive)."""
    cases = [
        (np.diag([1.0, -1.0, -1.0]), [math.pi, 0.0, 0.0]),
        (np.diag([-1.0, 1.0, -1.0]), [0.0, math.pi, 0.0]),
        (np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, math.pi]),
    ]
    for R, w_expected in cases:
        o = np.array(w_expected) / math.pi
        for p in ([0.3, -1.2, 2.0], [1e3, 5.0, -7e2], [1e-8, 2e-8, 0.0], list(2.5 * (1 - o))):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, p
            xi = log_se3(T)
            assert np.array_equal(xi[3:], w_expected)
            v_ref, w_ref, p_mp = mp_log_se3(T)
            assert dist(xi[:3], v_ref) <= 4e-15 * max(1.0, mp_norm(v_ref))
            with mpmath.workdps(DPS + 10):
                w = [mpmath.pi * int(c != 0) for c in w_expected]  # exact pi
                v = mpmath.lu_solve(mp_V(w), mpmath.matrix(p_mp))
                v = [v[i] for i in range(3)]
                wxp = _cross(w, p_mp)
                target = mpmath.matrix(4, 4)
                for i in range(3):
                    for j in range(3):
                        target[i, j] = R[i, j]
                    target[i, 3] = p_mp[i]
                target[3, 3] = 1

                def err(vv: list, ww: list, target=target) -> mpmath.mpf:
                    return mpmath.mnorm(mpmath.expm(mp_twist_matrix(vv, ww)) - target, "f")

                tiny = mpmath.mpf(10) ** -40
                second = [a + b for a, b in zip(v, wxp, strict=True)]
                assert err(v, w) < tiny
                assert err(second, [-x for x in w]) < tiny
                along = sum(a * b for a, b in zip(v, o, strict=True))
                same_pitch = [-a + 2 * along * b for a, b in zip(v, o, strict=True)]
                assert max(abs(a - b) for a, b in zip(second, same_pitch, strict=True)) < tiny
                if abs(along) > 0:  # (-v, -w) is not a logarithm
                    assert err([-a for a in v], [-x for x in w]) > abs(along)
                else:  # no translation along the axis: then it is
                    assert err([-a for a in v], [-x for x in w]) < tiny


@pytest.mark.slow  # a 50-digit sweep of every regime: in make test, not make check
@pytest.mark.parametrize("noise", [1e-12, 1e-10, 1e-8])
def test_log_se3_of_noisy_transform_within_ten_times_the_noise(log_cases, noise: float) -> None:
    rng = np.random.default_rng(13)
    Ts, labels, refs = log_cases
    picks = [c for c in CASES if c[2] in (0.0, 1e-8, 1e-3, 1.0, 3.0, math.pi - 1e-4, 4.0)]
    worst = 0.0
    for kind, axis, tau, size in picks:
        index = labels.index((kind, axis, tau, size))
        T = Ts[index].copy()
        N = rng.normal(size=(3, 3))
        T[:3, :3] += noise * N / np.abs(N).max()
        e = float(np.abs(T[:3, :3] - Ts[index, :3, :3]).max())
        xi = log_se3(T)
        # the principal twist of the noise-free motion: at tau > pi the angle is 2 pi - tau
        v_ref, w_ref, _ = refs[index]
        err_w = dist(xi[3:], w_ref)
        err_v = dist(xi[:3], v_ref) / max(1.0, mp_norm(v_ref))
        worst = max(worst, err_w / e, err_v / e)
        where = f"{kind} {size:g}, axis {axis}, angle {tau!r}"
        assert err_w <= 10 * e, f"rotation part error {err_w:.3g} for noise {e:.3g}: {where}"
        assert err_v <= 10 * e, f"translation error {err_v:.3g} max(1, |v|), noise {e:.3g}: {where}"
    print(f"noise {noise:g}: worst error / noise = {worst:.2f}")


# ----------------------------------------------------------------------------------------------
# SE(2)
# ----------------------------------------------------------------------------------------------

THETAS = [0.0, 1e-300, 1e-12, 1e-6, 1e-3, 0.5, 2.0, math.pi - 1e-9, math.pi, 4.0, 2 * math.pi]
THETAS = THETAS + [-t for t in THETAS if t > 0] + [1e3, -1e3 + 0.25]
SE2_TRANSLATIONS = [(0.0, 0.0), (1e-8, -2e-8), (0.6, -0.8), (-3.0, 7.0), (1e3, 250.0)]
SE2_CASES = [(th, v) for th in THETAS for v in SE2_TRANSLATIONS]


def mp_exp_se2(xi: np.ndarray) -> tuple[mpmath.mpf, mpmath.mpf, list]:
    """``(cos theta, sin theta, p)`` of ``exp(hat_se2(xi))``, ``p = (A I + theta B J) v``."""
    with mpmath.workdps(SERIES_DPS):
        vx, vy, th = (_mp(c) for c in xi)
        t2 = th**2
        a, b = _series(t2, 1), _series(t2, 2) * th  # sin(t)/t, (1 - cos t)/t
        return mpmath.cos(th), mpmath.sin(th), [a * vx - b * vy, b * vx + a * vy]


def mp_log_se2(T: np.ndarray) -> list:
    """``(v_x, v_y, theta)`` of the polar factor of the float64 ``T``: ``V(theta) v = p``."""
    with mpmath.workdps(SERIES_DPS):
        th = mpmath.atan2(_mp(T[1, 0]) - _mp(T[0, 1]), _mp(T[0, 0]) + _mp(T[1, 1]))
        t2 = th**2
        a, b = _series(t2, 1), _series(t2, 2) * th
        px, py = _mp(T[0, 2]), _mp(T[1, 2])
        det = a * a + b * b  # V = [[a, -b], [b, a]]
        return [(a * px + b * py) / det, (a * py - b * px) / det, th]


def test_exp_se2_matches_mpmath() -> None:
    xis = np.array([[vx, vy, th] for th, (vx, vy) in SE2_CASES])
    T = exp_se2(xis)
    for i, xi in enumerate(xis):
        c, s, p = mp_exp_se2(xi)
        assert np.array_equal(T[i, 2], [0.0, 0.0, 1.0])
        R = mpmath.matrix([[c, -s], [s, c]])
        err_R = frobenius(T[i, :2, :2], R)
        err_p = dist(T[i, :2, 2], p) / max(1.0, float(np.linalg.norm(xi[:2])))
        assert err_R <= 2e-15, f"rotation error {err_R:.3g} at {xi}"
        assert err_p <= 2e-15, f"translation error {err_p:.3g} max(1, |v|) at {xi}"


def test_log_se2_matches_mpmath() -> None:
    Ts = []
    for th, (vx, vy) in SE2_CASES:
        c, s, p = mp_exp_se2(np.array([vx, vy, th]))
        Ts.append(
            [[float(c), float(-s), float(p[0])], [float(s), float(c), float(p[1])], [0, 0, 1]]
        )
    Ts = np.array(Ts)
    xi = log_se2(Ts)
    for i, T in enumerate(Ts):
        ref = mp_log_se2(T)
        theta = xi[i, 2]
        assert -math.pi < theta <= math.pi
        err_t = dist(xi[i, 2:], ref[2:])
        err_v = dist(xi[i, :2], ref[:2]) / max(1.0, mp_norm(ref[:2]))
        if abs(abs(float(ref[2])) - math.pi) < 1e-15:  # rotation by pi: either sign of theta
            with mpmath.workdps(DPS):
                other = mp_log_se2(T)
                other[2] = -other[2]
                # V(-theta) v' = p: v' = v + theta J p at pi (the planar w x p)
                px, py = _mp(T[0, 2]), _mp(T[1, 2])
                other[0], other[1] = ref[0] - ref[2] * py, ref[1] + ref[2] * px
            err_t = min(err_t, dist(xi[i, 2:], other[2:]))
            err_v = min(err_v, dist(xi[i, :2], other[:2]) / max(1.0, mp_norm(other[:2])))
        assert err_t <= 4e-15, f"angle error {err_t:.3g} at {SE2_CASES[i]}"
        assert err_v <= 4e-15, f"translation error {err_v:.3g} at {SE2_CASES[i]}"


def test_log_se2_at_pi_with_negative_zero_is_plus_pi() -> None:
    for s01, s10 in ((0.0, -0.0), (-0.0, 0.0), (0.0, 0.0), (-0.0, -0.0)):
        T = np.array([[-1.0, s01, 2.0], [s10, -1.0, -3.0], [0.0, 0.0, 1.0]])
        xi = log_se2(T)
        assert xi[2] == math.pi and math.copysign(1.0, xi[2]) > 0
        # V(pi) = (2/pi) J, so v = (pi/2) J^T p = (pi/2) (p_y, -p_x)
        assert np.allclose(xi[:2], [-1.5 * math.pi, -math.pi], rtol=2e-16, atol=0)


# ----------------------------------------------------------------------------------------------
# Translations near the float64 limit
# ----------------------------------------------------------------------------------------------

HUGE = 1.7e308  # |v|: representable, and so is V v (|V v| <= |v|)


def test_exp_se3_near_the_float64_limit_matches_mpmath() -> None:
    """No intermediate overflow (``beta (a x v) + gamma (a x (a x v))`` reaches ``1.3 |v|``
    past pi): every exact ``V v`` is representable, and the float64 one is finite and right."""
    cases = [
        (kind, axis, tau)
        for kind in KINDS
        for axis in AXES
        for tau in (0.0, 1e-8, 1.0, 3.0, math.pi, 4.0, 4.5, 5.5, 2 * math.pi - 1e-6)
    ]
    xis = np.array([twist(kind, axis, tau, HUGE) for kind, axis, tau in cases])
    T = exp_se3(xis)
    assert np.isfinite(T).all()
    for i, case in enumerate(cases):
        R_ref, p_ref = mp_exp_se3(xis[i])
        assert frobenius(T[i, :3, :3], R_ref) <= 2e-15, case
        assert dist(T[i, :3, 3], p_ref) <= 2e-15 * HUGE, case


def test_log_se3_near_the_float64_limit_matches_mpmath() -> None:
    cases = [
        (kind, axis, tau) for kind in KINDS for axis in AXES for tau in (0.0, 1e-8, 1.0, 2.0, 3.0)
    ]
    Ts = np.array([rounded_transform(*mp_exp_se3(twist(k, a, t, HUGE))) for k, a, t in cases])
    xi = log_se3(Ts)
    assert np.isfinite(xi).all()
    for i, case in enumerate(cases):
        v_ref, w_ref, _ = mp_log_se3(Ts[i])
        assert dist(xi[i, 3:], w_ref) <= 4e-15 * max(1.0, mp_norm(w_ref)), case
        assert dist(xi[i, :3], v_ref) <= 4e-15 * mp_norm(v_ref), case


def test_se2_near_the_float64_limit_matches_mpmath() -> None:
    """``|v| = 1.7e308``, and entries of 1.7e308 (``|v|`` past the float64 limit, ``V v``
    representable: ``R(theta/2) v`` of ``exp_se2`` and ``(theta/2) p_y`` of ``log_se2``
    overflowed at ``theta = +-3``)."""
    rng = np.random.default_rng(21)
    xis = [(HUGE, HUGE, 3.0), (HUGE, -HUGE, -3.0), (-1.5e308, 1.5e308, 4.7)]
    for theta in (0.0, 1e-8, 1.0, -2.0, 3.0, -4.0, 4.5, 100.0):
        for phi in rng.uniform(0.0, 2.0 * math.pi, size=4):
            xis.append((HUGE * math.cos(phi), HUGE * math.sin(phi), theta))
    for xi in np.array(xis):
        T = exp_se2(xi)
        _, _, p = mp_exp_se2(xi)
        assert np.isfinite(T).all(), xi
        # 2e-15 |v|, with |v| <= sqrt(2) max |v_i| (|v| itself may not be representable)
        assert dist(T[:2, 2], p) <= 3e-15 * np.abs(xi[:2]).max(), xi
        if abs(xi[2]) < math.pi:
            got = log_se2(T)
            ref = mp_log_se2(T)
            assert np.isfinite(got).all(), xi
            assert dist(got[:2], ref[:2]) <= 6e-15 * float(max(abs(ref[0]), abs(ref[1]))), xi


# ----------------------------------------------------------------------------------------------
# Half turns: what log_se3 returns at pi
# ----------------------------------------------------------------------------------------------


def _random_axes(rng: np.random.Generator, count: int) -> np.ndarray:
    axes = rng.normal(size=(count, 3))
    axes[: count // 4, rng.integers(3)] = 0.0  # some with a zero component
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def test_log_se3_at_pi_sign_rule_holds_for_symmetric_half_turns() -> None:
    """Rotation block ``2 o o^T - I`` (exactly symmetric): the ``w`` returned has its first
    nonzero component positive, for every axis, and its twist gives back ``T`` (50 digits)."""
    rng = np.random.default_rng(22)
    axes = _random_axes(rng, 400)
    T = np.tile(np.eye(4), (len(axes), 1, 1))
    T[:, :3, :3] = 2.0 * axes[:, :, None] * axes[:, None, :] - np.eye(3)
    T[:, :3, 3] = rng.normal(size=(len(axes), 3)) * rng.choice([1e-8, 1.0, 1e3], size=(400, 1))
    xi = log_se3(T)
    w = xi[:, 3:]
    first = w[np.arange(len(w)), np.argmax(w != 0, axis=1)]
    assert (first > 0).all(), int((first <= 0).sum())
    for i in range(0, len(T), 8):
        R, p = mp_exp_se3(xi[i])
        scale = max(1.0, float(np.linalg.norm(T[i, :3, 3])))
        assert frobenius(T[i, :3, :3], R) <= 4e-15
        assert dist(T[i, :3, 3], p) <= 4e-15 * scale


def float_twist_matrix(xi: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of a twist ``(v, w)`` in float64, written out here."""
    v, (x, y, z) = xi[:3], xi[3:]
    return np.array([[0.0, -z, y, v[0]], [z, 0.0, -x, v[1]], [-y, x, 0.0, v[2]], [0.0] * 4])


def test_log_se3_of_half_turns_symmetric_only_up_to_rounding_gives_back_the_transform() -> None:
    """``exp_se3`` and ``expm`` of twists of angle pi: either twist may be returned (the
    rotation block is a rotation by ``pi - O(eps)``); what holds is ``exp(log T) = T``."""
    rng = np.random.default_rng(23)
    axes = _random_axes(rng, 200)
    v = rng.normal(size=(len(axes), 3)) * rng.choice([1e-8, 1.0, 1e3], size=(200, 1))
    xis = np.hstack([v, math.pi * axes])
    made = [exp_se3(xis), np.array([expm(float_twist_matrix(x)) for x in xis])]
    for Ts in made:
        xi = log_se3(Ts)
        assert (np.linalg.norm(xi[:, 3:], axis=1) <= math.pi * (1 + 4e-16)).all()
        for i in range(0, len(Ts), 5):
            R, p = mp_exp_se3(xi[i])
            scale = max(1.0, float(np.linalg.norm(Ts[i, :3, 3])))
            assert frobenius(Ts[i, :3, :3], R) <= 1e-14  # expm's own error: 1e-15 ... 1e-14
            assert dist(Ts[i, :3, 3], p) <= 1e-14 * scale


# -- the graded inputs of se3-exp-log ------------------------------------------------------------


def _skew(w: np.ndarray) -> np.ndarray:
    """[w]x from cross products with the basis vectors (column j = w x e_j)."""
    return np.column_stack([np.cross(w, e) for e in np.eye(3)])


def _twist_matrix(xi: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of a twist (v, w), written out here (not the reference's hat_se3)."""
    out = np.zeros((4, 4))
    out[:3, :3], out[:3, 3] = _skew(xi[3:]), xi[:3]
    return out


def _planar_matrix(xi: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -xi[2], xi[0]], [xi[2], 0.0, xi[1]], [0.0, 0.0, 0.0]])


def _se3_assignment():
    from grader.catalogue import Assignment

    return Assignment.load(ROOT / "notebooks" / "se3-exp-log")


def test_expected_values_of_the_graded_inputs_agree_with_scipy_expm() -> None:
    """The grader's expected values (the reference on the catalogue's inputs of se3-exp-log),
    and the second twist it accepts at tau = pi, against matrices written out here and SciPy's
    expm."""
    assignment = _se3_assignment()
    for test in assignment.tests:
        reference = assignment.reference(test.function)
        for i, x in enumerate(assignment.inputs[test.grade_id]):
            e = reference(x)
            where = f"{test.grade_id}[{i}]"
            if test.function == "hat_se3":
                np.testing.assert_array_equal(e, _twist_matrix(x), err_msg=where)
            elif test.function == "hat_se2":
                np.testing.assert_array_equal(e, _planar_matrix(x), err_msg=where)
            elif test.function == "vee_se3":
                np.testing.assert_allclose(_twist_matrix(e), x, rtol=0, atol=1e-13, err_msg=where)
            elif test.function == "vee_se2":
                np.testing.assert_array_equal(_planar_matrix(e), x, err_msg=where)
            elif test.function in ("exp_se3", "exp_se2"):
                hat = _twist_matrix if test.function == "exp_se3" else _planar_matrix
                scale = max(1.0, float(np.abs(x).max()))
                np.testing.assert_allclose(
                    e, expm(hat(x)), rtol=0, atol=1e-12 * scale, err_msg=where
                )
            else:
                hat = _twist_matrix if test.function == "log_se3" else _planar_matrix
                scale = max(1.0, float(np.abs(x).max()))
                np.testing.assert_allclose(
                    expm(hat(e)), x, rtol=0, atol=1e-12 * scale, err_msg=where
                )
                angle = np.linalg.norm(e[3:]) if test.function == "log_se3" else e[2]
                assert -np.pi < angle <= np.pi + 1e-15, where  # norm rounds up at pi
        if test.alternative is not None:
            inputs = assignment.inputs[test.grade_id]
            expected = np.array([reference(x) for x in inputs])
            for x, e, other in zip(
                inputs, expected, assignment.alternatives(test, inputs, expected), strict=True
            ):
                np.testing.assert_allclose(expm(_twist_matrix(other)), x, atol=1e-12 * 1e3)
                assert np.max(np.abs(other + e)) > 1e-3  # the second twist is not -xi


def test_comparing_up_to_sign_at_pi_would_be_wrong_both_ways() -> None:
    """At tau = pi the catalogue accepts the transform's second twist, not -xi: comparing up
    to sign would accept a twist of another transform and refuse the right one."""
    import dataclasses

    from grader.verdicts import Status

    assignment = _se3_assignment()
    test = assignment.test("log_se3_at_pi")
    up_to_sign = dataclasses.replace(test, alternative=None, either_sign=True)
    inputs = assignment.inputs[test.grade_id]
    reference = assignment.reference(test.function)
    expected = np.array([reference(x) for x in inputs])
    others = assignment.alternatives(test, inputs, expected)

    def judged(as_test, values) -> str:
        rows = [[np.asarray(v).tolist(), None] for v in values]
        return assignment.judge(as_test, [{"grade_id": test.grade_id, "results": rows}]).status

    # (-v, -w) is not a twist of the transform: up to sign accepts it, the catalogue does not
    assert (judged(up_to_sign, -expected), judged(test, -expected)) == (
        Status.PASSED,
        Status.FAILED,
    )
    # the second twist (v + w x p, -w) is: up to sign refuses it, the catalogue accepts it
    assert (judged(up_to_sign, others), judged(test, others)) == (Status.FAILED, Status.PASSED)
