"""Bad input to the reference functions raises ValueError naming what was expected."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

from solutions import (  # noqa: E402
    ORTHOGONALITY_TOL,
    exp_so3,
    exp_so3_axis_angle,
    hat,
    log_so3,
    log_so3_axis_angle,
    vee,
)

VECTOR_FUNCTIONS = [hat, exp_so3]
MATRIX_FUNCTIONS = [vee, log_so3, log_so3_axis_angle]


@pytest.mark.parametrize("f", VECTOR_FUNCTIONS)
@pytest.mark.parametrize("shape", [(), (2,), (4,), (3, 2), (3, 4)])
def test_vector_functions_reject_wrong_shape(f, shape) -> None:
    with pytest.raises(ValueError, match=r"w must have shape \(\.\.\., 3\), got shape"):
        f(np.ones(shape))


@pytest.mark.parametrize("f", MATRIX_FUNCTIONS)
@pytest.mark.parametrize("shape", [(3,), (3, 2), (2, 3), (9,), (4, 4), (3, 3, 2)])
def test_matrix_functions_reject_wrong_shape(f, shape) -> None:
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 3, 3\), got shape"):
        f(np.ones(shape))


@pytest.mark.parametrize("f", VECTOR_FUNCTIONS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_vector_functions_reject_non_finite(f, bad) -> None:
    w = np.zeros((2, 4, 3))
    w[1, 2, 0] = bad
    with pytest.raises(ValueError, match=r"finite entries.*batch index \(1, 2\)"):
        f(w)
    with pytest.raises(ValueError, match="finite entries"):
        f([0.0, bad, 0.0])


@pytest.mark.parametrize("f", MATRIX_FUNCTIONS)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_matrix_functions_reject_non_finite(f, bad) -> None:
    R = np.tile(np.eye(3), (3, 1, 1))
    R[2, 1, 0] = bad
    with pytest.raises(ValueError, match=r"finite entries.*batch index \(2,\)"):
        f(R)


@pytest.mark.parametrize("f", [hat, exp_so3, vee, log_so3])
@pytest.mark.parametrize("value", ["abc", 1j])
def test_non_real_input_is_rejected(f, value) -> None:
    shape = (3,) if f in (hat, exp_so3) else (3, 3)
    x = np.full(shape, value)
    with pytest.raises(ValueError, match="real numbers"):
        f(x)


def test_vee_rejects_non_skew() -> None:
    with pytest.raises(ValueError, match="skew-symmetric"):
        vee(np.eye(3))
    W = hat([1.0, 2.0, 3.0])
    W[0, 1] += 1e-6
    with pytest.raises(ValueError, match=r"skew-symmetric.*got max \|W \+ W\^T\|"):
        vee(W)
    assert np.allclose(vee(W, tol=1e-5), [1.0, 2.0, 3.0 - 5e-7])
    batch = np.stack([hat([1.0, 0.0, 0.0]), np.ones((3, 3))])
    with pytest.raises(ValueError, match=r"batch index \(1,\)"):
        vee(batch)


@pytest.mark.parametrize(
    "R",
    [
        2.0 * np.eye(3),
        np.zeros((3, 3)),
        np.ones((3, 3)),
        np.eye(3) + 1e-5,
        np.diag([1.0, 1.0, 1.0 + 2 * ORTHOGONALITY_TOL]),
        np.full((3, 3), 1e200),
    ],
)
def test_log_rejects_non_orthogonal(R: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"rotation matrix \(orthogonal: max \|R\^T R - I\|"):
        log_so3(R)


@pytest.mark.parametrize(
    "R", [-np.eye(3), np.diag([1.0, 1.0, -1.0]), np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 1]])]
)
def test_log_rejects_reflections(R: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"det = \+1.*got det = -1.*reflection"):
        log_so3(R)
    with pytest.raises(ValueError, match="reflection"):
        log_so3_axis_angle(R)


def test_log_tolerance_keyword() -> None:
    R = np.eye(3)
    R[0, 1] = 1e-7  # |R^T R - I| = 1e-7: accepted by default, rejected with tol=1e-8
    assert np.isfinite(log_so3(R)).all()
    with pytest.raises(ValueError, match="tol=1e-08"):
        log_so3(R, tol=1e-8)
    batch = np.stack([np.eye(3), np.eye(3), 2.0 * np.eye(3)]).reshape(3, 1, 3, 3)
    with pytest.raises(ValueError, match=r"batch index \(2, 0\)"):
        log_so3(batch)


def test_exp_axis_angle_rejects_non_unit_axis() -> None:
    with pytest.raises(ValueError, match=r"omega must be a unit vector.*got \| \|omega\| - 1 \|"):
        exp_so3_axis_angle([1.0, 1.0, 0.0], 0.5)
    with pytest.raises(ValueError, match="unit vector"):
        exp_so3_axis_angle([0.0, 0.0, 0.0], 0.5)
    with pytest.raises(ValueError, match=r"omega must have shape \(\.\.\., 3\)"):
        exp_so3_axis_angle([1.0, 0.0], 0.5)
    with pytest.raises(ValueError, match="tau must be finite"):
        exp_so3_axis_angle([1.0, 0.0, 0.0], math.nan)
    with pytest.raises(ValueError, match="tau must broadcast"):
        exp_so3_axis_angle(np.tile([1.0, 0.0, 0.0], (4, 1)), np.ones(3))
    with pytest.raises(ValueError, match="tau must be real"):
        exp_so3_axis_angle([1.0, 0.0, 0.0], "x")
    # a unit axis within the tolerance is fine, and broadcasting works
    R = exp_so3_axis_angle(np.tile([0.0, 0.0, 1.0 + 1e-12], (4, 1)), np.linspace(0, 1, 4))
    assert R.shape == (4, 3, 3)


def test_no_nan_and_no_warnings_on_edge_values() -> None:
    """0, tiny, pi and huge inputs: finite results, no division, overflow or invalid warnings."""
    with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
        ws = np.array([[0.0, 0.0, 0.0], [1e-300, 0.0, 0.0], [0.0, math.pi, 0.0], [1e200, 0, 0]])
        R = exp_so3(ws)
        assert np.isfinite(R).all()
        w = log_so3(R)
        assert np.isfinite(w).all()
        omega, tau = log_so3_axis_angle(R)
        assert np.isfinite(omega).all() and np.isfinite(tau).all()
