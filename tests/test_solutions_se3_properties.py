"""Property tests (hypothesis) of the reference SE(3) / SE(2) maps and the Jacobians of SO(3).

Expected values come from independent sources: matrices built here with numpy, numpy's cross
product and inverse, ``scipy.linalg.expm``, SciPy's ``Rotation`` and ``RigidTransform`` (whose
twist order is ``(w, v)``), and identities that hold whatever the implementation. Batches must
give the same bits as one call per element.
"""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.linalg import expm
from scipy.spatial.transform import RigidTransform, Rotation

from solutions import (
    adjoint_se3,
    exp_se2,
    exp_se3,
    hat_se2,
    hat_se3,
    left_jacobian_so3,
    left_jacobian_so3_inv,
    log_se2,
    log_se3,
    right_jacobian_so3,
    right_jacobian_so3_inv,
    vee_se2,
    vee_se3,
)
from tests.oracles import np_hat, np_twist

# Per test, not as a profile, so that the settings of the other test modules stay theirs; in CI
# the examples are derandomized (a landing run must not depend on luck).
SETTINGS = settings(max_examples=100, deadline=None, derandomize=os.environ.get("CI") == "true")


def np_twist2(xi: np.ndarray) -> np.ndarray:
    vx, vy, th = xi
    return np.array([[0.0, -th, vx], [th, 0.0, vy], [0.0, 0.0, 0.0]])


@st.composite
def unit_axes(draw) -> np.ndarray:
    v = draw(arrays(np.float64, 3, elements=st.floats(-1, 1)))
    n = np.linalg.norm(v)
    return v / n if n > 1e-3 else np.array([0.0, 0.0, 1.0])


angles = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-300, max_value=1e-3),
    st.floats(min_value=1e-3, max_value=math.pi - 1e-3),
    st.floats(min_value=1e-13, max_value=1e-3).map(lambda d: math.pi - d),
    st.just(math.pi),
    st.floats(min_value=math.pi, max_value=2 * math.pi),
)
sizes = st.sampled_from([0.0, 1e-8, 1e-3, 1.0, 30.0, 1e3])


@st.composite
def twists(draw, max_angle: float = 2 * math.pi) -> np.ndarray:
    """``(v, w)``: random unit axis times an angle of a hard regime, and a translation along the
    axis, perpendicular to it or generic, of a size from 0 to 1e3."""
    axis = draw(unit_axes())
    tau = min(draw(angles), max_angle)
    g = draw(unit_axes())
    kind = draw(st.sampled_from(["along", "perpendicular", "generic"]))
    if kind == "along":
        g = axis
    elif kind == "perpendicular":
        g = g - (g @ axis) * axis
        g = g / np.linalg.norm(g) if np.linalg.norm(g) > 1e-3 else np.cross(axis, [1.0, 0, 0])
    return np.concatenate([draw(sizes) * g, tau * axis])


planar = st.tuples(
    st.floats(-1e3, 1e3),
    st.floats(-1e3, 1e3),
    st.one_of(
        st.floats(-math.pi, math.pi), st.sampled_from([0.0, 1e-300, math.pi, -math.pi, 1e-9])
    ),
).map(np.array)


def _scale(xi: np.ndarray) -> float:
    return max(1.0, float(np.linalg.norm(xi[:3])))


# --- hat and vee ------------------------------------------------------------------------------


@SETTINGS
@given(twists(), arrays(np.float64, 3, elements=st.floats(-10, 10)))
def test_hat_se3_layout_and_action(xi: np.ndarray, q: np.ndarray) -> None:
    X = hat_se3(xi)
    assert np.array_equal(X, np_twist(xi))  # a (w, v) order would fail here
    lhs = X @ np.append(q, 1.0)
    rhs = np.append(np.cross(xi[3:], q) + xi[:3], 0.0)
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-12 * _scale(xi))
    assert np.array_equal(vee_se3(X), xi)


@SETTINGS
@given(planar)
def test_hat_se2_layout_and_vee(xi: np.ndarray) -> None:
    X = hat_se2(xi)
    assert np.array_equal(X, np_twist2(xi))
    assert np.array_equal(vee_se2(X), xi)


# --- exp --------------------------------------------------------------------------------------


@SETTINGS
@given(twists())
def test_exp_se3_is_expm_of_the_twist_matrix(xi: np.ndarray) -> None:
    T = exp_se3(xi)
    E = expm(np_twist(xi))
    assert np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    # expm's own error (scaling and squaring) reaches 7e-14 at |w| = 4; the 50-digit bounds
    # of exp_se3 are in test_solutions_se3_accuracy.py
    assert np.linalg.norm(T[:3, :3] - E[:3, :3]) <= 2e-13
    assert np.linalg.norm(T[:3, 3] - E[:3, 3]) <= 2e-13 * _scale(xi)
    R = T[:3, :3]
    assert np.linalg.norm(R.T @ R - np.eye(3)) <= 4e-15
    assert abs(np.linalg.det(R) - 1.0) <= 4e-15


@SETTINGS
@given(twists())
def test_exp_se3_agrees_with_scipy_in_its_w_v_order(xi: np.ndarray) -> None:
    scipy_coords = np.concatenate([xi[3:], xi[:3]])
    T_scipy = RigidTransform.from_exp_coords(scipy_coords).as_matrix()
    assert np.allclose(exp_se3(xi), T_scipy, rtol=0, atol=1e-14 * _scale(xi))


@SETTINGS
@given(twists())
def test_exp_se3_one_parameter_subgroup(xi: np.ndarray) -> None:
    lhs = exp_se3(0.75 * xi)
    rhs = exp_se3(0.5 * xi) @ exp_se3(0.25 * xi)
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-14 * _scale(xi))


@SETTINGS
@given(twists())
def test_screw_axis_points_move_along_the_axis(xi: np.ndarray) -> None:
    """A pure screw ``v = h w`` moves the origin by ``h w`` (``V v = v`` along the axis)."""
    w = xi[3:]
    v = 0.7 * w
    T = exp_se3(np.concatenate([v, w]))
    assert np.allclose(T[:3, 3], v, rtol=0, atol=4e-15 * max(1.0, np.linalg.norm(v)))


@SETTINGS
@given(planar)
def test_exp_se2_is_expm_of_the_twist_matrix(xi: np.ndarray) -> None:
    T = exp_se2(xi)
    E = expm(np_twist2(xi))
    assert np.array_equal(T[2], [0.0, 0.0, 1.0])
    assert np.allclose(T, E, rtol=0, atol=2e-13 * max(1.0, np.linalg.norm(xi[:2])))  # expm's error


# --- log --------------------------------------------------------------------------------------


@SETTINGS
@given(twists(max_angle=3.0))
def test_log_se3_inverts_exp(xi: np.ndarray) -> None:
    got = log_se3(exp_se3(xi))
    assert np.linalg.norm(got[3:] - xi[3:]) <= 1e-14
    assert np.linalg.norm(got[:3] - xi[:3]) <= 1e-14 * _scale(xi)


@SETTINGS
@given(
    arrays(np.float64, 4, elements=st.floats(-1, 1)),
    arrays(np.float64, 3, elements=st.floats(-1e3, 1e3)),
)
def test_exp_se3_inverts_log_and_agrees_with_scipy(q: np.ndarray, p: np.ndarray) -> None:
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_quat(q).as_matrix(), p
    xi = log_se3(T)
    tau = np.linalg.norm(xi[3:])
    assert tau <= math.pi * (1 + 4e-16)
    scale = max(1.0, np.linalg.norm(p))
    assert np.allclose(exp_se3(xi), T, rtol=0, atol=8e-15 * scale)
    if tau < 3.0:  # away from pi SciPy's (w, v) coordinates are the same twist
        theirs = RigidTransform.from_matrix(T).as_exp_coords()
        assert np.allclose(xi, np.concatenate([theirs[3:], theirs[:3]]), atol=1e-12 * scale)


@SETTINGS
@given(planar)
def test_log_se2_inverts_exp_and_stays_in_range(xi: np.ndarray) -> None:
    T = exp_se2(xi)
    got = log_se2(T)
    assert -math.pi < got[2] <= math.pi
    assert np.allclose(exp_se2(got), T, rtol=0, atol=1e-13 * max(1.0, np.linalg.norm(xi[:2])))
    if abs(xi[2]) < math.pi - 1e-9:
        assert np.allclose(got, xi, rtol=0, atol=1e-12 * max(1.0, np.linalg.norm(xi[:2])))


@SETTINGS
@given(st.floats(-1e3, 1e3), st.floats(-10, 10), st.floats(-10, 10))
def test_log_se2_angle_of_any_rotation(theta: float, px: float, py: float) -> None:
    """Large angles and both signs: theta = atan2(sin, cos) wrapped into (-pi, pi]."""
    T = np.array([[math.cos(theta), -math.sin(theta), px], [math.sin(theta), math.cos(theta), py]])
    T = np.vstack([T, [0.0, 0.0, 1.0]])
    got = log_se2(T)[2]
    expected = math.atan2(math.sin(theta), math.cos(theta))
    assert -math.pi < got <= math.pi
    assert abs(got - expected) <= 1e-15 or abs(abs(got - expected) - 2 * math.pi) <= 1e-15


# --- Jacobians of SO(3) -----------------------------------------------------------------------

rotation_vectors = st.builds(lambda a, t: a * t, unit_axes(), angles)


@SETTINGS
@given(rotation_vectors)
def test_left_jacobian_is_the_series_sum_w_n_over_n_plus_1_factorial(w: np.ndarray) -> None:
    """``expm([[W, I], [0, 0]])`` has top-right block ``sum W**n/(n+1)! = J_l(w)``."""
    M = np.zeros((6, 6))
    M[:3, :3], M[:3, 3:] = np_hat(w), np.eye(3)
    assert np.linalg.norm(left_jacobian_so3(w) - expm(M)[:3, 3:]) <= 2e-13  # expm's error
    assert np.allclose(
        left_jacobian_so3(w) @ w, w, rtol=0, atol=4e-15 * max(1.0, np.linalg.norm(w))
    )


@SETTINGS
@given(rotation_vectors)
def test_jacobian_identities(w: np.ndarray) -> None:
    """``J_l = R J_r``, ``J_r(w) = J_l(-w)``, ``J_l J_l**-1 = I = J_r J_r**-1``."""
    R = Rotation.from_rotvec(w).as_matrix()
    Jl, Jr = left_jacobian_so3(w), right_jacobian_so3(w)
    assert np.linalg.norm(Jl - R @ Jr) <= 4e-15
    assert np.array_equal(Jr, left_jacobian_so3(-w))
    # rounding amplified by the condition number, which grows like 1/(2 pi - tau) near 2 pi
    tol = 4e-15 * np.linalg.cond(Jl)
    assert np.linalg.norm(Jl @ left_jacobian_so3_inv(w) - np.eye(3)) <= tol
    assert np.linalg.norm(Jr @ right_jacobian_so3_inv(w) - np.eye(3)) <= tol
    assert np.array_equal(right_jacobian_so3_inv(w), left_jacobian_so3_inv(-w))


@SETTINGS
@given(rotation_vectors.filter(lambda w: np.linalg.norm(w) < 3.0), unit_axes())
def test_right_jacobian_gives_the_body_angular_velocity(w: np.ndarray, wdot: np.ndarray) -> None:
    """``R^T dR/dt = [J_r(w) dw/dt]x`` (central difference of SciPy's rotation)."""
    h = 1e-6
    R = Rotation.from_rotvec(w).as_matrix()
    dR = (
        Rotation.from_rotvec(w + h * wdot).as_matrix()
        - Rotation.from_rotvec(w - h * wdot).as_matrix()
    ) / (2 * h)
    assert np.allclose(R.T @ dR, np_hat(right_jacobian_so3(w) @ wdot), rtol=0, atol=1e-8)


def test_first_order_composition_error_is_second_order() -> None:
    """``exp(a) exp(d)`` and ``exp(a + J_r(a)**-1 d)`` differ by ``O(|d|**2)``."""
    rng = np.random.default_rng(3)
    a = 2.0 * rng.normal(size=3) / math.sqrt(3)
    d0 = rng.normal(size=3)
    errors = []
    for size in (1e-2, 1e-3, 1e-4):
        d = size * d0
        lhs = (Rotation.from_rotvec(a) * Rotation.from_rotvec(d)).as_matrix()
        rhs = Rotation.from_rotvec(a + right_jacobian_so3_inv(a) @ d).as_matrix()
        errors.append(np.linalg.norm(lhs - rhs))
        wrong = Rotation.from_rotvec(a + d).as_matrix()  # without the Jacobian: first order
        assert np.linalg.norm(lhs - wrong) > 10 * errors[-1]
    assert 60 < errors[0] / errors[1] < 160 and 60 < errors[1] / errors[2] < 160


# --- adjoint ----------------------------------------------------------------------------------


@SETTINGS
@given(twists(), twists())
def test_adjoint_identity(g: np.ndarray, xi: np.ndarray) -> None:
    """``T hat(xi) T**-1 = hat(Ad_T xi)``, ``Ad_T = [[R, [p]x R], [0, R]]``."""
    T = exp_se3(g)
    Ad = adjoint_se3(T)
    lhs = T @ np_twist(xi) @ np.linalg.inv(T)
    rhs = np_twist(Ad @ xi)
    scale = max(1.0, np.linalg.norm(T[:3, 3])) * max(1.0, np.linalg.norm(xi))
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-13 * scale)
    assert np.array_equal(Ad[3:, :3], np.zeros((3, 3)))
    assert np.array_equal(Ad[:3, :3], T[:3, :3]) and np.array_equal(Ad[3:, 3:], T[:3, :3])


@SETTINGS
@given(twists(), twists())
def test_adjoint_of_a_product(a: np.ndarray, b: np.ndarray) -> None:
    Ta, Tb = exp_se3(a), exp_se3(b)
    lhs = adjoint_se3(Ta @ Tb)
    rhs = adjoint_se3(Ta) @ adjoint_se3(Tb)
    scale = max(1.0, np.linalg.norm(Ta[:3, 3])) * max(1.0, np.linalg.norm(Tb[:3, 3]))
    assert np.allclose(lhs, rhs, rtol=0, atol=1e-12 * scale)


# --- batches ----------------------------------------------------------------------------------


@st.composite
def twist_batches(draw) -> np.ndarray:
    n = draw(st.integers(min_value=1, max_value=10))
    return np.array([draw(twists()) for _ in range(n)])


@SETTINGS
@given(twist_batches())
def test_batch_equals_one_at_a_time_bit_for_bit(xis: np.ndarray) -> None:
    grid = xis.reshape(1, -1, 6)  # two batch axes
    T = exp_se3(grid)[0]
    Ts = np.array([exp_se3(x) for x in xis])
    assert np.array_equal(T, Ts)
    assert np.array_equal(log_se3(Ts[None])[0], np.array([log_se3(t) for t in Ts]))
    assert np.array_equal(adjoint_se3(Ts), np.array([adjoint_se3(t) for t in Ts]))
    assert np.array_equal(hat_se3(xis), np.array([hat_se3(x) for x in xis]))
    assert np.array_equal(vee_se3(hat_se3(xis)), xis)
    w = xis[:, 3:]
    for f in (left_jacobian_so3, right_jacobian_so3, left_jacobian_so3_inv, right_jacobian_so3_inv):
        assert np.array_equal(f(w[None])[0], np.array([f(x) for x in w])), f.__name__
    planar_xis = xis[:, [0, 1, 5]]
    T2 = exp_se2(planar_xis)
    assert np.array_equal(T2, np.array([exp_se2(x) for x in planar_xis]))
    assert np.array_equal(log_se2(T2), np.array([log_se2(t) for t in T2]))
    assert np.array_equal(hat_se2(planar_xis), np.array([hat_se2(x) for x in planar_xis]))


def test_empty_batches() -> None:
    assert exp_se3(np.zeros((0, 6))).shape == (0, 4, 4)
    assert log_se3(np.zeros((0, 4, 4))).shape == (0, 6)
    assert exp_se2(np.zeros((2, 0, 3))).shape == (2, 0, 3, 3)
    assert log_se2(np.zeros((0, 3, 3))).shape == (0, 3)
    assert adjoint_se3(np.zeros((0, 4, 4))).shape == (0, 6, 6)


# --- transforms made by expm, inverses and products: bottom row exact only to rounding -------


def _with_exact_bottom_row(M: np.ndarray) -> np.ndarray:
    exact = M.copy()
    exact[-1] = 0.0
    exact[-1, -1] = 1.0
    return exact


def _made_by_rounding(T1: np.ndarray, T2: np.ndarray) -> list[np.ndarray]:
    """Motions made in float64: T1, its inverse and products with T2 (the bottom row of each is
    ``(0, ..., 0, 1)`` up to rounding)."""
    inv = np.linalg.inv(T1)
    return [T1, inv, T1 @ T2, T2 @ T1, inv @ T2, T1 @ T2 @ inv]


@SETTINGS
@given(twists(), twists())
def test_log_se3_takes_expm_outputs_products_and_inverses(a: np.ndarray, b: np.ndarray) -> None:
    """Every angle regime (0, tiny, moderate, near pi, pi, past pi): log_se3 and adjoint_se3
    accept what expm, inv and products make, and ignore the bottom row (bit for bit)."""
    for M in _made_by_rounding(expm(np_twist(a)), expm(np_twist(b))):
        xi = log_se3(M)
        assert np.array_equal(xi, log_se3(_with_exact_bottom_row(M)))
        assert np.array_equal(adjoint_se3(M), adjoint_se3(_with_exact_bottom_row(M)))
        scale = max(1.0, float(np.abs(M).max()))
        assert np.linalg.norm(xi[3:]) <= math.pi * (1 + 4e-16)
        # expm's own error (rotation block orthogonal to about 1e-13 at |w| = 2 pi)
        assert np.allclose(expm(np_twist(xi)), M, rtol=0, atol=1e-12 * scale)


@SETTINGS
@given(planar, planar)
def test_log_se2_takes_expm_outputs_products_and_inverses(a: np.ndarray, b: np.ndarray) -> None:
    for M in _made_by_rounding(expm(np_twist2(a)), expm(np_twist2(b))):
        xi = log_se2(M)
        assert np.array_equal(xi, log_se2(_with_exact_bottom_row(M)))
        scale = max(1.0, float(np.abs(M).max()))
        assert -math.pi < xi[2] <= math.pi
        assert np.allclose(expm(np_twist2(xi)), M, rtol=0, atol=1e-12 * scale)


def test_random_expm_outputs_are_all_accepted() -> None:
    """``xi ~ 3 N(0, 1)``: about half of the expm outputs have a bottom row that is not exactly
    ``(0, ..., 0, 1)`` (off by a few eps); none is refused, nor its inverse or products."""
    rng = np.random.default_rng(20260101)
    for hat, size, count, log in ((np_twist, 6, 500, log_se3), (np_twist2, 3, 1000, log_se2)):
        Ts = [expm(hat(3.0 * rng.normal(size=size))) for _ in range(count)]
        n = Ts[0].shape[0]
        inexact = sum(not np.array_equal(T[-1], np.eye(n)[-1]) for T in Ts)
        assert inexact > count // 4, inexact  # the case is there
        made = Ts + [np.linalg.inv(T) for T in Ts] + [Ts[i] @ Ts[i - 1] for i in range(count)]
        made += [Ts[i] @ np.linalg.inv(Ts[i - 1]) for i in range(count)]
        refused = 0
        for M in made:
            try:
                log(M)
            except ValueError:
                refused += 1
        assert refused == 0, f"{refused} of {len(made)} refused"
        worst = max(np.abs(M[-1] - np.eye(n)[-1]).max() / max(1.0, np.abs(M).max()) for M in made)
        assert 0 < worst <= 1e-13  # rounding size, far inside BOTTOM_ROW_TOL = 1e-10
