"""Independent oracles the reference tests share: the hat maps written out, and the polar factor
of a matrix at high precision. Not a test module; nothing here calls solutions/."""

from __future__ import annotations

import mpmath
import numpy as np

POLAR_DPS = 50  # digits the polar factor is converged to (computed with 10 more)


def np_hat(w: np.ndarray) -> np.ndarray:
    """``[w]x``, written out."""
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def np_twist(xi: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of the twist ``xi = (v, w)``: ``[[ [w]x, v ], [0, 0]]``."""
    X = np.zeros((4, 4))
    X[:3, :3], X[:3, 3] = np_hat(xi[3:]), xi[:3]
    return X


def mp_polar(R: np.ndarray) -> mpmath.matrix:
    """Orthogonal polar factor of a float64 (or mpmath) 3x3 matrix (its nearest rotation), by
    the iteration ``X <- (X + X^-T) / 2`` at ``POLAR_DPS + 10`` digits."""
    with mpmath.workdps(POLAR_DPS + 10):
        X = mpmath.matrix([[mpmath.mpf(R[i, j]) for j in range(3)] for i in range(3)])
        for _ in range(60):
            Y = (X + (X**-1).T) / 2
            done = mpmath.mnorm(Y - X, "f") < mpmath.mpf(10) ** (-(POLAR_DPS + 5))
            X = Y
            if done:
                return X
        raise AssertionError("polar iteration did not converge")
