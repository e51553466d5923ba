"""Property tests (hypothesis) of the reference hat / vee / exp_so3 / log_so3.

Expected values come from independent facts (numpy's cross product, the Lemma
``[a]^2 = a a^T - |a|^2 I`` and ``[a]^3 = -|a|^2 [a]``, orthogonality, SciPy's Rotation), never
from the code under test. Batches must give the same bits as one call per element.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]

from solutions import (  # noqa: E402
    exp_so3,
    exp_so3_axis_angle,
    hat,
    log_so3,
    log_so3_axis_angle,
    vee,
)

# In CI the examples are derandomized (a landing run must not depend on luck); locally each
# run explores new examples.
settings.register_profile(
    "solutions", max_examples=150, deadline=None, derandomize=os.environ.get("CI") == "true"
)
settings.load_profile("solutions")

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
vectors = arrays(np.float64, 3, elements=finite)


@st.composite
def unit_axes(draw) -> np.ndarray:
    v = draw(arrays(np.float64, 3, elements=st.floats(-1, 1)))
    n = np.linalg.norm(v)
    if n < 1e-3:
        v, n = np.array([0.0, 0.0, 1.0]), 1.0
    return v / n


# Angles concentrated on the hard regimes: 0, tiny, moderate, near pi, pi.
angles = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-300, max_value=1e-3),
    st.floats(min_value=1e-3, max_value=math.pi - 1e-3),
    st.floats(min_value=1e-13, max_value=1e-3).map(lambda d: math.pi - d),
    st.just(math.pi),
)


@st.composite
def rotation_vectors(draw) -> np.ndarray:
    return draw(unit_axes()) * draw(angles)


@st.composite
def batches(draw) -> np.ndarray:
    n = draw(st.integers(min_value=1, max_value=12))
    ws = [draw(rotation_vectors()) for _ in range(n)]
    extra = draw(arrays(np.float64, (n, 3), elements=st.floats(-7, 7)))
    return np.concatenate([np.array(ws), extra])


# --- hat and vee ------------------------------------------------------------------------------


@given(vectors, vectors)
def test_hat_is_the_cross_product(a: np.ndarray, b: np.ndarray) -> None:
    lhs = hat(a) @ b
    rhs = np.cross(a, b)
    # a few roundings of products |a_i b_j|; the 1e-300 floor covers underflow of tiny products
    tol = 1.6e-15 * np.abs(a).max() * np.abs(b).max() + 1e-300
    assert np.allclose(lhs, rhs, rtol=0, atol=tol)


@given(vectors)
def test_hat_is_skew_and_vee_inverts_it(a: np.ndarray) -> None:
    W = hat(a)
    assert np.array_equal(W.T, -W)
    assert np.array_equal(vee(W), a)
    assert np.array_equal(hat(vee(W)), W)


@given(vectors)
def test_lemma_powers_of_hat(a: np.ndarray) -> None:
    """[a]^2 = a a^T - |a|^2 I and [a]^3 = -|a|^2 [a]."""
    W = hat(a)
    n2 = float(a @ a)
    # a few roundings relative to |a|^2 and |a|^3; the 1e-300 floor covers products that
    # underflow into subnormals (|a| below about 1e-100), where no relative bound holds
    assert np.allclose(W @ W, np.outer(a, a) - n2 * np.eye(3), rtol=0, atol=4e-15 * n2 + 1e-300)
    assert np.allclose(W @ W @ W, -n2 * W, rtol=0, atol=8e-15 * n2**1.5 + 1e-300)


@given(arrays(np.float64, 3, elements=finite), arrays(np.float64, 3, elements=finite))
def test_vee_accepts_skew_sums(a: np.ndarray, b: np.ndarray) -> None:
    assert np.allclose(vee(hat(a) + hat(b)), a + b, rtol=0, atol=1e-12)


# --- exp --------------------------------------------------------------------------------------


@given(arrays(np.float64, 3, elements=st.floats(-20, 20)))
def test_exp_is_a_rotation(w: np.ndarray) -> None:
    R = exp_so3(w)
    assert np.linalg.norm(R.T @ R - np.eye(3)) <= 4e-15  # Frobenius
    assert abs(np.linalg.det(R) - 1.0) <= 4e-15
    assert np.allclose(R @ w, w, rtol=0, atol=4e-15 * max(1.0, np.abs(w).max()))  # axis fixed


@given(arrays(np.float64, 3, elements=st.floats(-20, 20)))
def test_exp_agrees_with_scipy(w: np.ndarray) -> None:
    R_scipy = Rotation.from_rotvec(w).as_matrix()
    assert np.linalg.norm(exp_so3(w) - R_scipy) <= 4e-15 * max(1.0, np.linalg.norm(w) / 6)


@given(rotation_vectors())
def test_exp_of_parallel_vectors_adds_angles(w: np.ndarray) -> None:
    """exp((s + t) w) = exp(s w) exp(t w): one-parameter subgroup."""
    lhs = exp_so3(0.75 * w)
    rhs = exp_so3(0.5 * w) @ exp_so3(0.25 * w)
    assert np.linalg.norm(lhs - rhs) <= 8e-15


@given(unit_axes(), st.floats(-10, 10))
def test_exp_axis_angle_is_rodrigues(omega: np.ndarray, tau: float) -> None:
    """exp(tau W) = I + sin(tau) W + (1 - cos(tau)) W^2 (W built here with numpy)."""
    x, y, z = omega
    W = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    expected = np.eye(3) + math.sin(tau) * W + (1 - math.cos(tau)) * (W @ W)
    assert np.linalg.norm(exp_so3_axis_angle(omega, tau) - expected) <= 2e-14


# --- log --------------------------------------------------------------------------------------


@given(rotation_vectors())
def test_log_inverts_exp(w: np.ndarray) -> None:
    tau = float(np.linalg.norm(w))
    got = log_so3(exp_so3(w))
    err = np.linalg.norm(got - w)
    if tau > math.pi - 1e-12:  # both +-pi omega are logarithms there
        err = min(err, np.linalg.norm(got + w))
    if tau < 1e-6:
        assert err <= 4e-15 * tau
    else:
        assert err <= 1e-14


@given(arrays(np.float64, 4, elements=st.floats(-1, 1)))
def test_exp_inverts_log(q: np.ndarray) -> None:
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    R = Rotation.from_quat(q).as_matrix()
    w = log_so3(R)
    assert np.linalg.norm(w) <= math.pi * (1 + 4e-16)
    assert np.linalg.norm(exp_so3(w) - R) <= 4e-15


@given(arrays(np.float64, 4, elements=st.floats(-1, 1)))
def test_log_agrees_with_scipy(q: np.ndarray) -> None:
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    R = Rotation.from_quat(q).as_matrix()
    w = log_so3(R)
    w_scipy = Rotation.from_matrix(R).as_rotvec()
    err = np.linalg.norm(w - w_scipy)
    if np.linalg.norm(w_scipy) > math.pi - 1e-7:
        err = min(err, np.linalg.norm(w + w_scipy))
    assert err <= 1e-14


@given(rotation_vectors())
def test_log_axis_angle_is_consistent(w: np.ndarray) -> None:
    R = exp_so3(w)
    omega, tau = log_so3_axis_angle(R)
    assert 0.0 <= tau <= math.pi
    assert abs(np.linalg.norm(omega) - 1.0) <= 4e-16
    assert np.linalg.norm(exp_so3_axis_angle(omega, tau) - R) <= 4e-15


# --- batches ----------------------------------------------------------------------------------


@given(batches())
def test_exp_batch_equals_one_at_a_time(ws: np.ndarray) -> None:
    R = exp_so3(ws)
    assert R.shape == ws.shape[:-1] + (3, 3)
    for i, w in enumerate(ws):
        assert np.array_equal(R[i], exp_so3(w))
    assert np.array_equal(exp_so3(ws.reshape(1, -1, 3)), R.reshape(1, -1, 3, 3))


@given(batches())
def test_log_batch_equals_one_at_a_time(ws: np.ndarray) -> None:
    Rs = Rotation.from_rotvec(ws).as_matrix()
    w = log_so3(Rs)
    assert w.shape == ws.shape
    for i, R in enumerate(Rs):
        assert np.array_equal(w[i], log_so3(R))
    assert np.array_equal(log_so3(Rs.reshape(1, -1, 3, 3)), w.reshape(1, -1, 3))


def test_large_batches_equal_one_at_a_time() -> None:
    """Across the internal block boundary, with every regime mixed in the same batch."""
    rng = np.random.default_rng(11)
    n = 20_000
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    tau = rng.choice([0.0, 1e-300, 1e-9, 1e-4, 0.3, 2.0, math.pi - 1e-9, math.pi, 5.0], size=n)
    ws = axes * tau[:, None]
    R = exp_so3(ws)
    w = log_so3(R)
    for i in rng.choice(n, size=300, replace=False):
        assert np.array_equal(R[i], exp_so3(ws[i]))
        assert np.array_equal(w[i], log_so3(R[i]))
    # all-one-regime blocks take the fast paths; they must agree with the mixed ones
    for sel in (tau == math.pi, tau == 0.3, tau == 1e-9):
        assert np.array_equal(exp_so3(ws[sel]), R[sel])
        assert np.array_equal(log_so3(R[sel]), w[sel])
    assert log_so3(np.zeros((0, 3, 3))).shape == (0, 3)
    assert exp_so3(np.zeros((2, 0, 3))).shape == (2, 0, 3, 3)


def test_inputs_are_not_modified() -> None:
    w = np.array([[0.1, 0.2, 0.3]])
    w_copy = w.copy()
    R = exp_so3(w)
    R_copy = R.copy()
    log_so3(R)
    exp_so3(w[0])
    assert np.array_equal(w, w_copy) and np.array_equal(R, R_copy)
