"""Bad input to the SE(3) / SE(2) reference functions raises ValueError naming what was expected."""

from __future__ import annotations

import math

import numpy as np
import pytest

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

JACOBIANS = [left_jacobian_so3, left_jacobian_so3_inv, right_jacobian_so3, right_jacobian_so3_inv]
# (function, trailing shape of its input, name of its argument)
VECTOR_FUNCTIONS = [(hat_se3, 6, "xi"), (exp_se3, 6, "xi"), (hat_se2, 3, "xi"), (exp_se2, 3, "xi")]
VECTOR_FUNCTIONS += [(f, 3, "w") for f in JACOBIANS]
MATRIX_FUNCTIONS = [(vee_se3, 4, "X"), (log_se3, 4, "T"), (adjoint_se3, 4, "T")]
MATRIX_FUNCTIONS += [(vee_se2, 3, "X"), (log_se2, 3, "T")]
TRANSFORM_FUNCTIONS = [(log_se3, 4), (adjoint_se3, 4), (log_se2, 3)]


@pytest.mark.parametrize(("f", "n", "name"), VECTOR_FUNCTIONS)
def test_vector_functions_reject_wrong_shape(f, n, name) -> None:
    for shape in [(), (n - 1,), (n + 1,), (n, 2), (2, n + 3)]:
        with pytest.raises(ValueError, match=rf"{name} must have shape \(\.\.\., {n}\), got shape"):
            f(np.zeros(shape))


@pytest.mark.parametrize(("f", "n", "name"), MATRIX_FUNCTIONS)
def test_matrix_functions_reject_wrong_shape(f, n, name) -> None:
    for shape in [(n,), (n, n - 1), (n - 1, n), (n * n,), (n + 1, n + 1), (n, n, 2)]:
        with pytest.raises(ValueError, match=rf"{name} must have shape \(\.\.\., {n}, {n}\)"):
            f(np.zeros(shape))


@pytest.mark.parametrize(("f", "n", "name"), VECTOR_FUNCTIONS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_vector_functions_reject_non_finite(f, n, name, bad) -> None:
    x = np.zeros((2, 4, n))
    x[1, 2, n - 1] = bad
    with pytest.raises(ValueError, match=rf"{name} must have finite entries.*batch index \(1, 2\)"):
        f(x)


@pytest.mark.parametrize(("f", "n", "name"), MATRIX_FUNCTIONS)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_matrix_functions_reject_non_finite(f, n, name, bad) -> None:
    M = np.tile(np.eye(n), (3, 1, 1))
    if name == "X":
        M[:, -1, -1] = 0.0
    M[2, 0, n - 1] = bad
    with pytest.raises(ValueError, match=rf"{name} must have finite entries.*batch index \(2,\)"):
        f(M)


@pytest.mark.parametrize(("f", "n", "name"), VECTOR_FUNCTIONS + MATRIX_FUNCTIONS)
def test_non_real_input_is_rejected(f, n, name) -> None:
    shape = (n,) if (f, n, name) in VECTOR_FUNCTIONS else (n, n)
    with pytest.raises(ValueError, match="real numbers"):
        f(np.full(shape, 1j))


@pytest.mark.parametrize(("f", "n"), TRANSFORM_FUNCTIONS)
@pytest.mark.parametrize(
    ("entry", "value"),
    [(-1, 2.0), (0, 0.5), (0, 1e-6), (1, -1e-6), (-1, 1.0 + 1e-6), (-1, 1.0 - 1e-9)],
)
def test_transforms_need_bottom_row_zero_one(f, n, entry, value) -> None:
    T = np.tile(np.eye(n), (2, 3, 1, 1))
    T[1, 2, -1, entry] = value  # off by 1e-9 or more: no rounding makes that
    ones = ", ".join(["0"] * (n - 1) + ["1"])
    pattern = rf"bottom row \({ones}\) within tol=1e-10 relative to max\(1, max \|T\|\); got"
    with pytest.raises(ValueError, match=pattern + r".*off by .* relative at batch index \(1, 2\)"):
        f(T)


@pytest.mark.parametrize(("f", "n"), TRANSFORM_FUNCTIONS)
def test_bottom_row_tolerance_is_relative_to_the_entries(f, n) -> None:
    """Within ``1e-10 max(1, max |T|)``: a row off by rounding of the size of the entries
    passes, the same absolute error in a matrix of small entries does not."""
    T = np.eye(n)
    T[: n - 1, -1] = 1e4  # max |T| = 1e4: the row may be off by up to 1e-6
    T[-1, 0], T[-1, -1] = 5e-7, 1.0 - 5e-7
    assert np.isfinite(f(T)).all()
    T[-1, 0] = 2e-6
    with pytest.raises(ValueError, match="off by 2e-10 relative"):
        f(T)
    small = np.eye(n)
    small[-1, 0] = 5e-7
    with pytest.raises(ValueError, match="off by 5e-07 relative"):
        f(small)


def test_a_transposed_transform_is_refused() -> None:
    T = exp_se3(np.array([1.0, -2.0, 3.0, 0.3, 0.2, -0.1]))
    with pytest.raises(ValueError, match=r"bottom row \(0, 0, 0, 1\).*got \(1\.\d+, "):
        log_se3(T.T)


@pytest.mark.parametrize(("f", "n"), [(vee_se3, 4), (vee_se2, 3)])
def test_vee_needs_a_twist_matrix(f, n) -> None:
    X = np.zeros((n, n))
    X[-1, -1] = 1.0  # a transform, not a twist
    with pytest.raises(ValueError, match=r"bottom row \(0, 0, 0(, 0)?\) within tol=1e-12"):
        f(X)
    X[-1, -1] = 1e-6  # off by more than rounding
    with pytest.raises(ValueError, match=r"bottom row .* off by 1e-06 relative"):
        f(X)
    assert np.array_equal(f(X, tol=1e-5), np.zeros(6 if n == 4 else 3))
    X[-1, -1] = 1e-17  # rounding (scipy.linalg.logm leaves such rows): accepted, not used
    assert np.array_equal(f(X), np.zeros(6 if n == 4 else 3))
    X = np.zeros((2, n, n))
    X[1, 0, 0] = 1.0  # symmetric (diagonal) block
    with pytest.raises(ValueError, match=r"skew-symmetric.*batch index \(1,\)"):
        f(X)
    X = np.zeros((n, n))
    X[0, 1], X[1, 0] = -2.0, 2.0 + 1e-6
    with pytest.raises(ValueError, match="skew-symmetric"):
        f(X)
    assert f(X, tol=1e-5)[5 if n == 4 else 2] == pytest.approx(2.0 + 5e-7, abs=0, rel=1e-15)


@pytest.mark.parametrize(("f", "n"), TRANSFORM_FUNCTIONS)
def test_rotation_block_must_be_a_rotation(f, n) -> None:
    d = n - 1
    scaled = np.tile(np.eye(n), (3, 1, 1))
    scaled[2, :d, :d] *= 1.01
    with pytest.raises(ValueError, match=r"rotation block.*orthogonal.*batch index \(2,\)"):
        f(scaled)
    reflection = np.eye(n)
    reflection[0, 0] = -1.0
    with pytest.raises(ValueError, match=r"rotation block.*det = \+1.*reflection"):
        f(reflection)
    noisy = np.eye(n)
    noisy[0, 1] = 1e-5  # above the default tol (1e-6), accepted with a larger one
    with pytest.raises(ValueError, match="rotation block"):
        f(noisy)
    assert np.isfinite(f(noisy, tol=1e-4)).all()


def test_log_se3_error_index_is_in_the_batch_shape_of_T() -> None:
    T = np.tile(np.eye(4), (2, 3, 1, 1))
    T[1, 1, :3, :3] = 2.0 * np.eye(3)
    with pytest.raises(ValueError, match=r"T\[\.\.\., :3, :3\] must be a rotation.*\(1, 1\)"):
        log_se3(T)


def test_nothing_returns_nan_on_extreme_finite_input() -> None:
    xi = np.array([[1e300, -1e300, 1e300, 1e200, 1e200, -1e200], [1.0, 2.0, 3.0, 5e-324, 0, 0]])
    T = exp_se3(xi)
    assert np.isfinite(T).all() and np.array_equal(T[1, :3, 3], xi[1, :3])
    big = exp_se3(np.array([1.0, 2.0, 3.0, 1e200, -1e200, 3e199]))
    assert np.isfinite(big).all()
    for f in JACOBIANS:
        assert np.isfinite(f(np.array([1e200, -1e200, 3e199]))).all(), f.__name__
        assert np.isfinite(f(np.zeros(3))).all() and np.array_equal(f(np.zeros(3)), np.eye(3)), (
            f.__name__
        )
    assert np.isfinite(exp_se2(np.array([1e300, -1e300, 1e10]))).all()
