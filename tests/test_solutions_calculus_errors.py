"""Bad input to the SE(3) calculus functions raises ValueError naming what was expected."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solutions import (
    compose_covariance_se3,
    exp_se3,
    interpolate_se3,
    inverse_covariance_se3,
    left_jacobian_se3,
    left_jacobian_se3_inv,
    minus_se3,
    minus_so3,
    plus_se3,
    plus_so3,
    right_jacobian_se3,
    right_jacobian_se3_inv,
)

JACOBIANS = [left_jacobian_se3, right_jacobian_se3, left_jacobian_se3_inv, right_jacobian_se3_inv]
T = exp_se3([1.0, -2.0, 0.5, 0.3, -0.8, 1.2])
S = np.diag([0.1, 0.2, 0.3, 0.01, 0.02, 0.03])

# (name, call with the good arguments replaced by one bad one): every argument of every function
CALLS = {
    "plus_so3 R": lambda x: plus_so3(x, np.zeros(3)),
    "plus_so3 w": lambda x: plus_so3(np.eye(3), x),
    "minus_so3 R1": lambda x: minus_so3(x, np.eye(3)),
    "minus_so3 R0": lambda x: minus_so3(np.eye(3), x),
    "plus_se3 T": lambda x: plus_se3(x, np.zeros(6)),
    "plus_se3 xi": lambda x: plus_se3(T, x),
    "minus_se3 T1": lambda x: minus_se3(x, T),
    "minus_se3 T0": lambda x: minus_se3(T, x),
    "interpolate_se3 T0": lambda x: interpolate_se3(x, T, 0.5),
    "interpolate_se3 T1": lambda x: interpolate_se3(T, x, 0.5),
    "compose T1": lambda x: compose_covariance_se3(x, S, T, S),
    "compose S1": lambda x: compose_covariance_se3(T, x, T, S),
    "compose T2": lambda x: compose_covariance_se3(T, S, x, S),
    "compose S2": lambda x: compose_covariance_se3(T, S, T, x),
    "inverse T": lambda x: inverse_covariance_se3(x, S),
    "inverse S": lambda x: inverse_covariance_se3(T, x),
}
# the argument's name in the message and its trailing shape
ARGUMENTS = {
    "plus_so3 R": ("R", (3, 3)),
    "plus_so3 w": ("w", (3,)),
    "minus_so3 R1": ("R1", (3, 3)),
    "minus_so3 R0": ("R0", (3, 3)),
    "plus_se3 T": ("T", (4, 4)),
    "plus_se3 xi": ("xi", (6,)),
    "minus_se3 T1": ("T1", (4, 4)),
    "minus_se3 T0": ("T0", (4, 4)),
    "interpolate_se3 T0": ("T0", (4, 4)),
    "interpolate_se3 T1": ("T1", (4, 4)),
    "compose T1": ("T1", (4, 4)),
    "compose S1": ("S1", (6, 6)),
    "compose T2": ("T2", (4, 4)),
    "compose S2": ("S2", (6, 6)),
    "inverse T": ("T", (4, 4)),
    "inverse S": ("S", (6, 6)),
}


def _good(shape: tuple[int, ...]) -> np.ndarray:
    return {(3, 3): np.eye(3), (3,): np.zeros(3), (4, 4): T, (6,): np.zeros(6), (6, 6): S}[shape]


@pytest.mark.parametrize("f", JACOBIANS)
def test_jacobians_reject_wrong_shape_and_non_finite(f) -> None:
    for shape in [(), (5,), (7,), (6, 2), (2, 9)]:
        with pytest.raises(ValueError, match=r"xi must have shape \(\.\.\., 6\), got shape"):
            f(np.zeros(shape))
    for bad in (math.nan, math.inf, -math.inf):
        x = np.zeros((2, 3, 6))
        x[1, 2, 4] = bad
        with pytest.raises(ValueError, match=r"xi must have finite entries.*batch index \(1, 2\)"):
            f(x)
    with pytest.raises(ValueError, match="xi must be an array of real numbers"):
        f(np.zeros(6, dtype=complex))


@pytest.mark.parametrize("call", list(CALLS))
def test_every_argument_rejects_wrong_shape_and_non_finite(call: str) -> None:
    name, shape = ARGUMENTS[call]
    f = CALLS[call]
    want = ", ".join(map(str, shape))
    for wrong in [shape[:-1] + (shape[-1] + 1,), shape[::-1] + (2,), (shape[0] * 2,)]:
        if wrong[-len(shape) :] == shape:
            continue
        with pytest.raises(ValueError, match=rf"{name} must have shape \(\.\.\., {want}\)"):
            f(np.zeros(wrong))
    bad = np.array(np.broadcast_to(_good(shape), (2,) + shape))
    bad[(1,) + (0,) * len(shape)] = math.nan
    with pytest.raises(ValueError, match=rf"{name} must have finite entries.*batch index \(1,\)"):
        f(bad)


@pytest.mark.parametrize("call", [c for c in CALLS if ARGUMENTS[c][1] in ((3, 3), (4, 4))])
def test_rotations_and_transforms_are_checked(call: str) -> None:
    name, shape = ARGUMENTS[call]
    f = CALLS[call]
    good = _good(shape)
    scaled = good.copy()
    scaled[:3, :3] *= 1.01  # not orthogonal
    reflected = good.copy()
    reflected[:3, :3] = -reflected[:3, :3]  # det -1
    block = f"the rotation block {name}" if shape == (4, 4) else name
    with pytest.raises(ValueError, match=rf"{block}.* must be a rotation matrix \(orthogonal"):
        f(np.stack([good, scaled]))
    with pytest.raises(ValueError, match=rf"{block}.* must be a rotation matrix \(det = \+1\)"):
        f(reflected)
    if shape == (4, 4):
        row = good.copy()
        row[3, 0] = 1e-6
        with pytest.raises(ValueError, match=rf"{name} must have bottom row \(0, 0, 0, 1\)"):
            f(row)
        with pytest.raises(ValueError, match=rf"{name} must have bottom row"):
            f(good.T.copy())


@pytest.mark.parametrize("call", ["compose S1", "compose S2", "inverse S"])
def test_covariances_must_be_symmetric_and_positive_semidefinite(call: str) -> None:
    name, _ = ARGUMENTS[call]
    f = CALLS[call]
    asym = S.copy()
    asym[0, 5] = 1e-3
    with pytest.raises(ValueError, match=rf"{name} must be a covariance: symmetric"):
        f(asym)
    negative = S.copy()
    negative[2, 2] = -1e-3
    with pytest.raises(
        ValueError, match=rf"{name} must be a covariance: positive semidefinite.*-0.001"
    ):
        f(negative)
    indefinite = S.copy()
    indefinite[0, 1] = indefinite[1, 0] = 1.0  # |S01| > sqrt(S00 S11)
    with pytest.raises(ValueError, match=r"positive semidefinite.*batch index \(1,\)"):
        f(np.stack([S, indefinite]))
    # accepted: zero (no noise), singular, symmetric up to rounding, a (6, 6) shared by a batch
    f(np.zeros((6, 6)))
    singular = np.zeros((6, 6))
    singular[:3, :3] = np.ones((3, 3))
    f(singular)
    A = np.random.default_rng(2).normal(size=(6, 6))
    f(A @ S @ A.T)


def test_s_must_be_finite_real_and_broadcast() -> None:
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="s must be finite"):
            interpolate_se3(T, T, bad)
    with pytest.raises(ValueError, match="s must be real numbers"):
        interpolate_se3(T, T, 0.5j)
    with pytest.raises(ValueError, match=r"batch shapes must broadcast.*s \(3,\)"):
        interpolate_se3(np.stack([T, T]), T, np.zeros(3))


@pytest.mark.parametrize(
    ("f", "args"),
    [
        (plus_so3, (np.stack([np.eye(3)] * 2), np.zeros((3, 3)))),
        (minus_so3, (np.stack([np.eye(3)] * 2), np.stack([np.eye(3)] * 3))),
        (plus_se3, (np.stack([T] * 2), np.zeros((3, 6)))),
        (minus_se3, (np.stack([T] * 2), np.stack([T] * 3))),
        (compose_covariance_se3, (np.stack([T] * 2), S, T, np.stack([S] * 3))),
        (inverse_covariance_se3, (np.stack([T] * 2), np.stack([S] * 3))),
    ],
)
def test_batch_shapes_must_broadcast(f, args) -> None:
    with pytest.raises(ValueError, match=r"the batch shapes must broadcast together; got .*\(2,\)"):
        f(*args)


def test_tolerances_are_keywords() -> None:
    noisy = T.copy()
    noisy[:3, :3] *= 1 + 1e-5  # off by 2e-5: refused by default, accepted with tol=1e-4
    with pytest.raises(ValueError, match="must be a rotation matrix"):
        plus_se3(noisy, np.zeros(6))
    plus_se3(noisy, np.zeros(6), tol=1e-4)
    minus_se3(noisy, T, tol=1e-4)
    slightly = S.copy()
    slightly[0, 5] = 1e-9
    with pytest.raises(ValueError, match="symmetric"):
        inverse_covariance_se3(T, slightly)
    inverse_covariance_se3(T, slightly, cov_tol=1e-6)
