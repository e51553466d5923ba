"""Property tests of the SE(3) Jacobians, plus/minus, interpolation and covariance propagation.

Expected values come from identities that hold whatever the implementation, from matrices built
here with numpy (the adjoint, inverses), from ``exp_se3``/``log_se3`` (tested against mpmath in
``test_solutions_se3_accuracy.py``; ``scipy.linalg.expm`` costs milliseconds a call where BLAS
runs threads on a busy machine), from the error slope of the first-order expansions, and from
sampled perturbations. Batches must give the same bits as one call per element.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from solutions import (
    compose_covariance_se3,
    exp_se3,
    exp_so3,
    interpolate_se3,
    inverse_covariance_se3,
    left_jacobian_se3,
    left_jacobian_se3_inv,
    left_jacobian_so3,
    left_jacobian_so3_inv,
    log_se3,
    minus_se3,
    minus_so3,
    plus_se3,
    plus_so3,
    right_jacobian_se3,
    right_jacobian_se3_inv,
    right_jacobian_so3_inv,
)
from tests.oracles import np_hat, np_twist

SETTINGS = settings(max_examples=25, deadline=None, derandomize=os.environ.get("CI") == "true")


def np_adjoint(T: np.ndarray) -> np.ndarray:
    """``[[R, [p]x R], [0, R]]``, written out here."""
    R, p = T[:3, :3], T[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = Ad[3:, 3:] = R
    Ad[:3, 3:] = np_hat(p) @ R
    return Ad


def np_inverse(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _unit_or_z(v: tuple[float, float, float]) -> np.ndarray:
    a = np.array(v)
    n = np.linalg.norm(a)
    return a / n if n > 1e-3 else np.array([0.0, 0.0, 1.0])


def unit_axes() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*[st.floats(-1, 1)] * 3).map(_unit_or_z)


def angles(max_angle: float) -> st.SearchStrategy[float]:
    return st.one_of(
        st.just(0.0),
        st.floats(min_value=1e-300, max_value=1e-3),
        st.floats(min_value=1e-3, max_value=0.6),
        st.floats(min_value=0.6, max_value=max_angle),
        st.just(max_angle),
    )


@st.composite
def twists(draw, max_angle: float = 2 * math.pi - 0.1) -> np.ndarray:
    """``(v, w)``: a unit axis times an angle of a hard regime (the two series thresholds
    included), a translation along the axis, across it or generic, of size 0 to 1e3."""
    axis = draw(unit_axes())
    tau = draw(angles(max_angle))
    g = draw(unit_axes())
    kind = draw(st.sampled_from(["along", "perpendicular", "generic"]))
    if kind == "along":
        g = axis
    elif kind == "perpendicular":
        g = np.cross(axis, g)
        g = g / np.linalg.norm(g) if np.linalg.norm(g) > 1e-3 else np.cross(axis, [1.0, 0, 0])
    size = draw(st.sampled_from([0.0, 1e-8, 1e-3, 1.0, 30.0, 1e3]))
    return np.concatenate([size * g, tau * axis])


transforms = st.builds(lambda xi: exp_se3(xi), twists(max_angle=math.pi))


def _scale(xi: np.ndarray) -> float:
    return max(1.0, float(np.linalg.norm(xi[:3])))


# --- Jacobians ----------------------------------------------------------------------------------


@SETTINGS
@given(twists())
def test_jacobian_blocks_and_identities(xi: np.ndarray) -> None:
    """Block structure, ``J_r(xi) = J_l(-xi)``, ``J_l = Ad_{exp xi} J_r``, ``J J^-1 = I``."""
    Jl, Jr = left_jacobian_se3(xi), right_jacobian_se3(xi)
    Jl_inv, Jr_inv = left_jacobian_se3_inv(xi), right_jacobian_se3_inv(xi)
    w = xi[3:]
    assert np.array_equal(Jl[:3, :3], left_jacobian_so3(w))
    assert np.array_equal(Jl[3:, 3:], left_jacobian_so3(w))
    assert np.array_equal(Jl_inv[3:, 3:], left_jacobian_so3_inv(w))
    assert np.array_equal(Jr_inv[:3, :3], right_jacobian_so3_inv(w))
    for J in (Jl, Jr, Jl_inv, Jr_inv):
        assert np.array_equal(J[3:, :3], np.zeros((3, 3)))
    assert np.array_equal(Jr, left_jacobian_se3(-xi))
    assert np.array_equal(Jr_inv, left_jacobian_se3_inv(-xi))
    scale = _scale(xi)
    Ad = np_adjoint(exp_se3(xi))
    assert np.linalg.norm(Jl - Ad @ Jr) <= 1e-14 * scale**2  # |Ad| |J_r| ~ |p| |v|
    # rounding amplified by the condition number (1/(2 pi - tau) near 2 pi, times |v|)
    tol = 4e-15 * np.linalg.cond(Jl)
    assert np.linalg.norm(Jl @ Jl_inv - np.eye(6)) <= tol
    assert np.linalg.norm(Jl_inv @ Jl - np.eye(6)) <= tol
    assert np.linalg.norm(Jr @ Jr_inv - np.eye(6)) <= tol
    # J_l xi = xi: the derivative along the one-parameter subgroup
    assert np.linalg.norm(Jl @ xi - xi) <= 1e-14 * max(1.0, np.linalg.norm(xi)) * scale


@SETTINGS
@given(twists(max_angle=3.0), unit_axes(), unit_axes())
def test_jacobians_are_the_derivative_of_exp(
    xi: np.ndarray, dv: np.ndarray, dw: np.ndarray
) -> None:
    """``d/dt exp(xi + t d) exp(-xi) = hat(J_l d)``, ``exp(-xi) d/dt exp(xi + t d) = hat(J_r d)``
    (central differences of ``exp_se3``)."""
    d, h = np.concatenate([dv, dw]), 1e-6
    D = (exp_se3(xi + h * d) - exp_se3(xi - h * d)) / (2 * h)
    E_inv = exp_se3(-xi)
    atol = 1e-7 * _scale(xi) ** 2
    assert np.allclose(D @ E_inv, np_twist(left_jacobian_se3(xi) @ d), rtol=0, atol=atol)
    assert np.allclose(E_inv @ D, np_twist(right_jacobian_se3(xi) @ d), rtol=0, atol=atol)


def _slope(sizes: np.ndarray, errors: list[float]) -> float:
    """Least-squares slope of ``log(error)`` against ``log(size)``."""
    return float(np.polyfit(np.log(sizes), np.log(errors), 1)[0])


@pytest.mark.parametrize(
    "xi",
    [
        np.array([0.3, -1.0, 2.0, 0.5, 0.2, -0.1]),
        np.array([10.0, 4.0, -3.0, -1.2, 1.5, 0.9]),
        np.array([0.0, 0.0, 1.0, 0.0, 0.0, 2.9]),  # along the axis, near pi
        np.array([1e-3, 2e-3, 0.0, 1e-9, 0.0, 2e-9]),  # tiny angle
    ],
)
def test_first_order_expansions_have_error_slope_two(xi: np.ndarray) -> None:
    """``log(exp(xi) exp(d)) = xi + J_r(xi)^-1 d + O(|d|**2)``, ``log(exp(d) exp(xi)) =
    xi + J_l(xi)^-1 d + O(|d|**2)``, ``exp(xi + d) = exp(xi) exp(J_r d) = exp(J_l d) exp(xi)`` to
    first order: the errors over ``|d|`` from 1e-5 to 1e-2 fall with slope 2; the plain sum
    ``xi + d`` with slope 1."""
    d0 = np.array([0.6, -0.2, 0.3, -0.5, 0.4, 0.3])
    sizes = np.logspace(-5, -2, 7)
    T = exp_se3(xi)
    Jr_inv, Jl_inv = right_jacobian_se3_inv(xi), left_jacobian_se3_inv(xi)
    Jr, Jl = right_jacobian_se3(xi), left_jacobian_se3(xi)
    errors: dict[str, list[float]] = {k: [] for k in ("right", "left", "exp r", "exp l", "plain")}
    for size in sizes:
        d = size * d0
        E = exp_se3(d)
        right = log_se3(T @ E)
        errors["right"].append(np.linalg.norm(right - (xi + Jr_inv @ d)))
        errors["left"].append(np.linalg.norm(log_se3(E @ T) - (xi + Jl_inv @ d)))
        errors["plain"].append(np.linalg.norm(right - (xi + d)))
        E_sum = exp_se3(xi + d)
        errors["exp r"].append(np.linalg.norm(E_sum - T @ exp_se3(Jr @ d)))
        errors["exp l"].append(np.linalg.norm(E_sum - exp_se3(Jl @ d) @ T))
    for name in ("right", "left", "exp r", "exp l"):
        assert 1.9 < _slope(sizes, errors[name]) < 2.1, (name, errors[name])
    if np.linalg.norm(xi[3:]) > 0.1:  # (J_r^-1 - I) d is about ad_xi d / 2
        assert 0.9 < _slope(sizes, errors["plain"]) < 1.1, errors["plain"]


# --- plus, minus --------------------------------------------------------------------------------


@SETTINGS
@given(transforms, twists(max_angle=3.1))
def test_plus_and_minus_se3_round_trip(T: np.ndarray, xi: np.ndarray) -> None:
    T1 = plus_se3(T, xi)
    scale = _scale(xi) * max(1.0, float(np.linalg.norm(T[:3, 3])))
    assert np.allclose(T1, T @ exp_se3(xi), rtol=0, atol=1e-12 * scale)
    back = minus_se3(T1, T)
    assert np.linalg.norm(back[3:] - xi[3:]) <= 1e-13
    assert np.linalg.norm(back[:3] - xi[:3]) <= 1e-13 * scale
    assert np.allclose(plus_se3(T, minus_se3(T1, T)), T1, rtol=0, atol=1e-13 * scale)
    assert np.allclose(minus_se3(T, T), 0.0, rtol=0, atol=1e-14 * scale)


@SETTINGS
@given(transforms, twists(max_angle=3.1))
def test_plus_and_minus_so3_round_trip(T: np.ndarray, xi: np.ndarray) -> None:
    R, w = T[:3, :3], xi[3:]
    R1 = plus_so3(R, w)
    assert np.allclose(R1, R @ exp_so3(w), rtol=0, atol=1e-13)
    assert np.linalg.norm(minus_so3(R1, R) - w) <= 1e-13
    assert np.allclose(plus_so3(R, minus_so3(R1, R)), R1, rtol=0, atol=1e-14)


def test_plus_is_on_the_right_and_minus_is_in_the_body_frame() -> None:
    """A translation by ``(1, 0, 0)`` after a quarter turn about ``z`` moves along the body ``x``
    axis, the world ``y`` axis; ``minus`` gives it back in the body frame."""
    T = exp_se3([0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2])
    T1 = plus_se3(T, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert np.allclose(T1[:3, 3], [0.0, 1.0, 0.0], atol=1e-15)
    assert np.allclose(minus_se3(T1, T), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-15)
    assert np.allclose(minus_se3(T, T1), [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-15)
    R = exp_so3([0.0, 0.0, math.pi / 2])
    R1 = plus_so3(R, [0.1, 0.0, 0.0])
    assert np.allclose(R1, R @ exp_so3([0.1, 0.0, 0.0]), atol=0)
    assert not np.allclose(R1, exp_so3([0.1, 0.0, 0.0]) @ R, atol=1e-3)
    assert np.allclose(minus_so3(R1, R), [0.1, 0.0, 0.0], atol=1e-15)


# --- interpolation ------------------------------------------------------------------------------


@SETTINGS
@given(transforms, twists(max_angle=3.1))
def test_interpolate_ends_midpoint_and_screw(T0: np.ndarray, xi: np.ndarray) -> None:
    T1 = T0 @ exp_se3(xi)
    scale = _scale(xi) * max(1.0, float(np.linalg.norm(T0[:3, 3])))
    tol = 1e-13 * scale
    assert np.allclose(interpolate_se3(T0, T1, 0.0), T0, rtol=0, atol=tol)
    assert np.allclose(interpolate_se3(T0, T1, 1.0), T1, rtol=0, atol=tol)
    M = interpolate_se3(T0, T1, 0.5)
    # the midpoint: equal halves, M^-1 T1 = T0^-1 M, and the same from the other end
    assert np.allclose(np_inverse(M) @ T1, np_inverse(T0) @ M, rtol=0, atol=tol)
    assert np.allclose(interpolate_se3(T1, T0, 0.5), M, rtol=0, atol=tol)
    # a screw: every point of it is T0 exp(s xi), s in a batch
    s = np.array([-0.5, 0.1, 0.3, 0.7, 1.5])
    path = interpolate_se3(T0, T1, s)
    assert path.shape == (5, 4, 4)
    for k, sk in enumerate(s):
        assert np.allclose(path[k], T0 @ exp_se3(sk * xi), rtol=0, atol=tol * 2)


def test_interpolate_pure_translation_is_the_straight_line_and_s_broadcasts() -> None:
    T0, T1 = np.eye(4), np.eye(4)
    T0[:3, 3], T1[:3, 3] = [1.0, 2.0, 3.0], [-3.0, 6.0, 3.0]
    s = np.linspace(0.0, 1.0, 5)
    path = interpolate_se3(T0, T1, s)
    assert np.allclose(path[:, :3, 3], [(1 - t) * T0[:3, 3] + t * T1[:3, 3] for t in s])
    assert np.allclose(path[:, :3, :3], np.eye(3), atol=0)
    grid = interpolate_se3(np.stack([T0, T1]), T1, s[:, None])  # (5, 1) against (2,)
    assert grid.shape == (5, 2, 4, 4)
    assert np.array_equal(grid[:, 0], path)


# --- covariance ---------------------------------------------------------------------------------


def _random_covariance(rng: np.random.Generator, scale: np.ndarray) -> np.ndarray:
    L = rng.normal(size=(6, 6)) * scale[:, None]
    return L @ L.T / 6


def _sigma_points(S: np.ndarray, mix: np.ndarray | None = None) -> np.ndarray:
    """The ``2 n`` points ``+-sqrt(n) L U e_i`` (``S = L L^T``, ``U`` orthogonal, ``I`` by
    default): their mean is 0 and their covariance (weights ``1/(2 n)``) is exactly ``S``."""
    n = S.shape[0]
    L = np.linalg.cholesky(S) @ (np.eye(n) if mix is None else mix)
    return math.sqrt(n) * np.concatenate([L.T, -L.T])


def _composed_error(T1, T2, e1, e2) -> np.ndarray:
    """``log((T1 T2)^-1 T1 exp(e1) T2 exp(e2))`` for rows ``e1``, ``e2``."""
    return log_se3(np_inverse(T1 @ T2) @ (T1 @ exp_se3(e1) @ T2 @ exp_se3(e2)))


def test_composed_covariance_is_exact_for_one_perturbation_or_translations() -> None:
    """``T1 exp(e1) T2 = T1 T2 exp(Ad_{T2^-1} e1)`` for every ``e1``: with ``e2 = 0`` the
    formula is exact however large the noise (a rotation of about 1 rad here), and so it is
    for translation noise on both (translations commute)."""
    rng = np.random.default_rng(7)
    T1 = exp_se3([1.0, -2.0, 0.5, 0.3, -0.8, 1.2])
    T2 = exp_se3([-4.0, 1.0, 3.0, -1.1, 0.4, 0.9])
    S1 = _random_covariance(rng, np.full(6, 0.5))
    T, S = compose_covariance_se3(T1, S1, T2, np.zeros((6, 6)))
    assert np.array_equal(T, T1 @ T2) and np.array_equal(S, S.T)
    pts = _sigma_points(S1)
    e = _composed_error(T1, T2, pts, np.zeros_like(pts))
    assert np.allclose(S, e.T @ e / 12, rtol=0, atol=1e-12 * np.abs(S).max())
    # translation noise on both, mixed so that every point moves both
    S1t, S2t = np.zeros((6, 6)), np.zeros((6, 6))
    S1t[:3, :3] = _random_covariance(rng, np.ones(6))[:3, :3]
    S2t[:3, :3] = _random_covariance(rng, np.ones(6))[:3, :3]
    _, S = compose_covariance_se3(T1, S1t, T2, S2t)
    joint = np.zeros((6, 6))
    joint[:3, :3], joint[3:, 3:] = S1t[:3, :3], S2t[:3, :3]
    pts = _sigma_points(joint, np.linalg.qr(rng.normal(size=(6, 6)))[0])
    zeros = np.zeros((12, 3))
    e = _composed_error(T1, T2, np.hstack([pts[:, :3], zeros]), np.hstack([pts[:, 3:], zeros]))
    assert np.allclose(S, e.T @ e / 12, rtol=0, atol=1e-12 * np.abs(S).max())


def test_composed_covariance_error_is_second_order() -> None:
    """Noise on both, each sigma point moving both (a random rotation of the square root): the
    relative error of the first-order covariance falls like ``sigma**2`` (odd terms cancel by
    the symmetry of the points); with ``Ad_{T2}`` in place of ``Ad_{T2^-1}`` it does not."""
    rng = np.random.default_rng(17)
    T1 = exp_se3([1.0, -2.0, 0.5, 0.3, -0.8, 1.2])
    T2 = exp_se3([-4.0, 1.0, 3.0, -1.1, 0.4, 0.9])
    S1, S2 = _random_covariance(rng, np.ones(6)), _random_covariance(rng, np.ones(6))
    mix = np.linalg.qr(rng.normal(size=(12, 12)))[0]
    A, B = np_adjoint(np_inverse(T2)), np_adjoint(T2)
    errors, wrong = [], []
    for sigma in (1e-2, 1e-3, 1e-4):
        s1, s2 = sigma**2 * S1, sigma**2 * S2
        _, S = compose_covariance_se3(T1, s1, T2, s2)
        assert np.allclose(S, A @ s1 @ A.T + s2, rtol=1e-13, atol=0)
        joint = np.zeros((12, 12))
        joint[:6, :6], joint[6:, 6:] = s1, s2
        pts = _sigma_points(joint, mix)
        e = _composed_error(T1, T2, pts[:, :6], pts[:, 6:])
        sampled = e.T @ e / 24
        errors.append(np.abs(S - sampled).max() / np.abs(sampled).max())
        wrong.append(np.abs(B @ s1 @ B.T + s2 - sampled).max() / np.abs(sampled).max())
    assert 60 < errors[0] / errors[1] < 160 and 60 < errors[1] / errors[2] < 160, errors
    assert min(wrong) > 0.1, wrong


def test_composed_covariance_against_monte_carlo() -> None:
    """20000 samples of noise of 0.05 rad and 0.1 m: the sampled covariance of the composed
    error, whitened by the predicted one, is within 0.1 of the identity; Ad_{T2} in place of
    Ad_{T2^-1}, or no transport of S1 at all, is far from it."""
    rng = np.random.default_rng(8)
    T1 = exp_se3([1.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    T2 = exp_se3([2.0, 0.5, 0.0, 0.2, -0.1, 1.0])
    S1 = np.diag([0.1, 0.1, 0.1, 0.05, 0.05, 0.05]) ** 2
    S2 = np.diag([0.05, 0.1, 0.02, 0.01, 0.03, 0.05]) ** 2
    n = 20000
    e1 = rng.normal(size=(n, 6)) @ np.linalg.cholesky(S1).T
    e2 = rng.normal(size=(n, 6)) @ np.linalg.cholesky(S2).T
    T, S = compose_covariance_se3(T1, S1, T2, S2)
    e = log_se3(np_inverse(T)[None] @ T1 @ exp_se3(e1) @ T2 @ exp_se3(e2))
    sampled = np.cov(e.T)
    W = np.linalg.inv(np.linalg.cholesky(S))
    assert np.linalg.norm(W @ sampled @ W.T - np.eye(6), 2) < 0.1
    B = np_adjoint(T2)
    for bad in (B @ S1 @ B.T + S2, S1 + S2):
        Wb = np.linalg.inv(np.linalg.cholesky(bad))
        assert np.linalg.norm(Wb @ sampled @ Wb.T - np.eye(6), 2) > 1.0


@SETTINGS
@given(transforms, st.integers(0, 2**32 - 1))
def test_inverse_covariance_is_exact(T: np.ndarray, seed: int) -> None:
    """``(T exp(e))^-1 = T^-1 exp(-Ad_T e)`` for every ``e``: the sampled covariance of
    ``log(T (T exp(e))^-1)`` equals ``Ad_T S Ad_T^T`` for the sample's own covariance."""
    rng = np.random.default_rng(seed)
    S = _random_covariance(rng, np.array([0.1, 0.1, 0.1, 0.02, 0.02, 0.02]))
    T_inv, S_inv = inverse_covariance_se3(T, S)
    assert np.allclose(T_inv, np.linalg.inv(T), rtol=0, atol=1e-12 * _scale(T[:3, 3]))
    assert np.array_equal(T_inv[3], [0.0, 0.0, 0.0, 1.0])
    assert np.array_equal(S_inv, S_inv.T)
    pts = _sigma_points(S)
    samples = np.linalg.inv(T @ exp_se3(pts))  # (T exp(e))^-1, by numpy
    e_inv = log_se3(T @ samples)  # minus_se3(samples, T_inv), from exp/log
    Ad = np_adjoint(T)
    assert np.allclose(e_inv, -pts @ Ad.T, rtol=0, atol=1e-12 * _scale(T[:3, 3]))
    sampled = e_inv.T @ e_inv / 12
    assert np.allclose(S_inv, sampled, rtol=0, atol=1e-11 * np.abs(S_inv).max())


def test_covariance_broadcasts_over_batches() -> None:
    rng = np.random.default_rng(9)
    Ts = exp_se3(rng.normal(size=(4, 6)))
    S = _random_covariance(rng, np.ones(6))
    T, S_out = compose_covariance_se3(Ts, S, Ts[::-1], S)  # S shared: (6, 6)
    assert T.shape == (4, 4, 4) and S_out.shape == (4, 6, 6)
    for k in range(4):
        Tk, Sk = compose_covariance_se3(Ts[k], S, Ts[3 - k], S)
        assert np.array_equal(T[k], Tk) and np.array_equal(S_out[k], Sk)
    T_inv, S_inv = inverse_covariance_se3(Ts[:, None], S[None, None])
    assert T_inv.shape == (4, 1, 4, 4) and S_inv.shape == (4, 1, 6, 6)
    assert np.array_equal(S_inv[2, 0], inverse_covariance_se3(Ts[2], S)[1])


# --- batches ------------------------------------------------------------------------------------


def test_batch_equals_one_at_a_time_bit_for_bit() -> None:
    """A batch of every regime (the series thresholds, pi, past pi; translations along, across,
    generic, from 0 to 1e3), with two batch axes, gives the bits of one call per element."""
    rng = np.random.default_rng(10)
    taus = [0.0, 1e-300, 1e-8, 0.999e-3, 1.001e-3, 0.3, 0.4999, 0.5001, 2.0, math.pi, 4.5, 6.1]
    axes = rng.normal(size=(len(taus), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    v = rng.normal(size=(len(taus), 3)) * np.resize([0.0, 1e-8, 1.0, 1e3], (len(taus), 1))
    v[::3] = axes[::3] * 2.0  # along the axis
    xis = np.hstack([v, axes * np.array(taus)[:, None]])
    for f in (left_jacobian_se3, right_jacobian_se3, left_jacobian_se3_inv, right_jacobian_se3_inv):
        one = np.array([f(x) for x in xis])
        assert np.array_equal(f(xis.reshape(3, 4, 6)), one.reshape(3, 4, 6, 6)), f.__name__
    Ts = exp_se3(xis)
    other = Ts[::-1]
    pairs = list(zip(Ts, other, strict=True))
    assert np.array_equal(
        plus_se3(Ts, xis[::-1]),
        np.array([plus_se3(T, x) for T, x in zip(Ts, xis[::-1], strict=True)]),
    )
    assert np.array_equal(minus_se3(Ts, other), np.array([minus_se3(a, b) for a, b in pairs]))
    R = Ts[:, :3, :3]
    assert np.array_equal(
        minus_so3(R, R[::-1]), np.array([minus_so3(a[:3, :3], b[:3, :3]) for a, b in pairs])
    )
    got = interpolate_se3(Ts, other, 0.3)
    assert np.array_equal(got, np.array([interpolate_se3(a, b, 0.3) for a, b in pairs]))


def test_empty_batches_and_the_jacobians_at_zero() -> None:
    for f in (left_jacobian_se3, right_jacobian_se3, left_jacobian_se3_inv, right_jacobian_se3_inv):
        assert f(np.zeros((0, 6))).shape == (0, 6, 6)
        assert f(np.zeros((2, 0, 6))).shape == (2, 0, 6, 6)
        assert np.array_equal(f(np.zeros(6)), np.eye(6))
    assert minus_se3(np.zeros((0, 4, 4)), np.eye(4)).shape == (0, 6)
    assert plus_so3(np.eye(3), np.zeros((0, 3))).shape == (0, 3, 3)
    # a pure translation: J_l = [[I, V/2], [0, I]], J_l^-1 = [[I, -V/2], [0, I]]
    v = np.array([1.0, -2.0, 4.0])
    expected = np.eye(6)
    expected[:3, 3:] = np_hat(v) / 2
    xi = np.concatenate([v, np.zeros(3)])
    assert np.array_equal(left_jacobian_se3(xi), expected)
    expected[:3, 3:] *= -1
    assert np.array_equal(left_jacobian_se3_inv(xi), expected)
    assert np.array_equal(right_jacobian_se3(xi), expected)


def test_jacobians_of_translations_near_the_float64_limit_are_finite() -> None:
    """``Q`` is linear in ``v``: with ``max |v_i|`` near 1.7e308 the Jacobians are finite and
    their ``Q`` block is 8 times that of ``v/8`` (computed there without overflow)."""
    xi = np.array([1.7e308, -1e308, 5e307, 0.3, 0.2, -0.1])
    small = xi.copy()
    small[:3] /= 8
    for f in (left_jacobian_se3, right_jacobian_se3, left_jacobian_se3_inv, right_jacobian_se3_inv):
        J, J8 = f(xi), f(small)
        assert np.isfinite(J).all(), f.__name__
        assert np.array_equal(J[:3, 3:], 8 * J8[:3, 3:]), f.__name__
        assert np.array_equal(J[:3, :3], J8[:3, :3]), f.__name__
