"""Planar rigid-body motions SE(2): twists ``(v_x, v_y, theta)``, exponential and logarithm.

A twist is ``xi = (v_x, v_y, theta)``, linear part first as in SE(3); a transform is the 3x3
matrix ``T = [[R(theta), p], [0, 1]]``, ``R(theta) = [[cos, -sin], [sin, cos]]``. These are the
SE(3) formulas restricted to the plane: ``w = (0, 0, theta)``, ``[w]x`` acts on the plane as
``theta J`` with ``J = [[0, -1], [1, 0]]``, ``J**2 = -I``, so

    ``V = (sin(theta)/theta) I + ((1 - cos(theta))/theta) J = k R(theta/2)``,
    ``k = 2 sin(theta/2)/theta``, and ``V**-1 = R(-theta/2)/k``.

Leading axes are batch axes; each element is computed from its own input by element-wise
operations, the branch chosen per element, so a batch equals one call per element bit for bit.
Bad input raises ``ValueError``; no function returns NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from solutions.se3 import BOTTOM_ROW_TOL, _check_homogeneous, _check_rotation, _vectors
from solutions.so3 import ORTHOGONALITY_TOL, SKEW_TOL, FloatArray, _as_real_array, _at

__all__ = [
    "SE2_SERIES_MAX_ANGLE_SQ",
    "exp_se2",
    "hat_se2",
    "log_se2",
    "vee_se2",
]

SE2_SERIES_MAX_ANGLE_SQ: float = 1e-6
"""Below this ``theta**2`` the factors of ``V`` and ``V**-1`` come from their series.

``k = 2 sin(theta/2)/theta = 1 - theta**2/24 + theta**4/1920`` (first term left out
``theta**6/322560 < 3.1e-24`` at the threshold) and ``(theta/2) cot(theta/2) =
1 - theta**2/12 - theta**4/720`` (left out ``theta**6/30240 < 3.3e-23``): far below float64
eps. They need ``theta**2`` only, so they are right at ``theta = 0`` (where the closed forms
divide 0 by 0) and where ``theta**2`` underflows. Above the threshold ``sin(h)/h`` and
``h/tan(h)`` (``h = theta/2``) have no cancellation.
"""

_RESCALE_ABOVE: float = 2.0**1022
"""The translations of ``exp_se2`` and ``log_se2`` are computed from ``p / 4`` (then times 4,
both exact for normal numbers) where ``max(|p_x|, |p_y|)`` is above this, so that no
intermediate overflows while the result is representable: with ``m = max |p_i|``, the
intermediates are below ``sqrt(2) m`` (``exp``: ``k <= 1``, a rotation of ``p``) and
``2.7 m`` (``log``: ``0 <= h cot h <= 1``, ``|h| <= pi/2``), below ``2**1024`` for
``m <= 2**1022`` and after the scaling for any finite ``m``.
"""


def _scales(x: FloatArray, y: FloatArray) -> FloatArray:
    """Per element 1/4 where ``max(|x|, |y|) > _RESCALE_ABOVE``, else 1."""
    return np.where(np.maximum(np.abs(x), np.abs(y)) > _RESCALE_ABOVE, 0.25, 1.0)


def hat_se2(xi: ArrayLike) -> FloatArray:
    """3x3 matrix of a planar twist: ``hat_se2((v_x, v_y, theta)) = [[0, -theta, v_x],
    [theta, 0, v_y], [0, 0, 0]]``. Shape ``(..., 3) -> (..., 3, 3)``."""
    flat, batch = _vectors(xi, "xi", 3)
    X = np.zeros((flat.shape[0], 3, 3))
    X[:, 0, 1] = -flat[:, 2]
    X[:, 1, 0] = flat[:, 2]
    X[:, 0, 2] = flat[:, 0]
    X[:, 1, 2] = flat[:, 1]
    return X.reshape(batch + (3, 3))


def vee_se2(X: ArrayLike, *, tol: float = SKEW_TOL) -> FloatArray:
    """Inverse of ``hat_se2``: ``(X[0, 2], X[1, 2], (X[1, 0] - X[0, 1])/2)``.

    ``X`` must be a twist matrix: bottom row ``(0, 0, 0)`` within ``tol`` relative to
    ``max(1, max |X|)`` (it is not used), and its 2x2 block skew:
    ``max |B + B^T| <= tol * max(1, max |B|)``, else ValueError. Shape ``(..., 3, 3) -> (..., 3)``.
    """
    X = _as_real_array(X, "X", (3, 3))
    _check_homogeneous(X, "X", 0.0, tol)
    B = X[..., :2, :2].reshape(-1, 2, 2)
    asym = np.abs(B + np.swapaxes(B, -1, -2)).max(axis=(-2, -1), initial=0.0)
    asym /= np.maximum(1.0, np.abs(B).max(axis=(-2, -1), initial=0.0))
    bad = asym > tol
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            "the block X[..., :2, :2] of a twist matrix must be skew-symmetric (within "
            f"tol={tol:g} relative to max(1, |B|)); got {asym[first]:.3g}"
            + _at(first, X.shape[:-2])
        )
    out = np.empty(X.shape[:-1])
    out[..., 0] = X[..., 0, 2]
    out[..., 1] = X[..., 1, 2]
    np.subtract(X[..., 1, 0], X[..., 0, 1], out=out[..., 2])
    out[..., 2] *= 0.5
    return out


def exp_se2(xi: ArrayLike) -> FloatArray:
    """Planar transform of a twist: ``[[R(theta), V v], [0, 1]]``, ``V v = k R(theta/2) v``.

    ``k = 2 sin(theta/2)/theta`` (series below ``SE2_SERIES_MAX_ANGLE_SQ``, 1 at
    ``theta = 0``); this is ``V = (sin(theta)/theta) I + ((1 - cos(theta))/theta) J``. Bottom
    row exactly ``(0, 0, 1)``. Any finite ``xi``; the translation is finite wherever ``V v`` is
    representable (see ``_RESCALE_ABOVE``). Shape ``(..., 3) -> (..., 3, 3)``.
    """
    flat, batch = _vectors(xi, "xi", 3)
    vx, vy, theta = flat[:, 0], flat[:, 1], flat[:, 2]
    t2 = theta * theta
    h = 0.5 * theta
    sh, ch = np.sin(h), np.cos(h)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(
            t2 < SE2_SERIES_MAX_ANGLE_SQ, 1.0 - t2 * (1.0 / 24.0 - t2 * (1.0 / 1920.0)), sh / h
        )
    c, s = np.cos(theta), np.sin(theta)
    T = np.zeros((flat.shape[0], 3, 3))
    T[:, 0, 0] = c
    T[:, 0, 1] = -s
    T[:, 1, 0] = s
    T[:, 1, 1] = c
    scale = _scales(vx, vy)
    vx, vy = scale * vx, scale * vy
    T[:, 0, 2] = k * (ch * vx - sh * vy) / scale
    T[:, 1, 2] = k * (sh * vx + ch * vy) / scale
    T[:, 2, 2] = 1.0
    return T.reshape(batch + (3, 3))


def log_se2(T: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """Planar twist ``(v_x, v_y, theta)`` of a transform, ``theta`` in ``(-pi, pi]``.

    ``theta = atan2((R10 - R01)/2, (R00 + R11)/2)``, the angle of the rotation nearest to
    ``R`` (exact for a noisy block); ``-pi`` (what ``atan2`` gives for a ``-0.0`` sine, or for
    a sine of rounding size such as ``-sin(pi)`` of ``exp_se2`` at ``theta = -pi``) is returned
    as ``+pi`` and ``-0.0`` as ``0.0``: where ``atan2`` gives either ``+-pi``, the twist
    returned is the one of ``theta = +pi``, whatever the rounding. ``v = V**-1 p =
    (h cot h) p + h (p_y, -p_x)``, ``h = theta/2`` (series of ``h cot h`` below
    ``SE2_SERIES_MAX_ANGLE_SQ``). ``T`` must have bottom row ``(0, 0, 1)`` within ``BOTTOM_ROW_TOL``
    relative to ``max(1, max |T|)`` (as made by ``scipy.linalg.expm``, inverses and products;
    the row is not used) and ``max |R^T R - I| <= tol``, ``det R > 0``, else ValueError.
    Shape ``(..., 3, 3) -> (..., 3)``.
    """
    T = _as_real_array(T, "T", (3, 3))
    _check_homogeneous(T, "T", 1.0, BOTTOM_ROW_TOL)
    batch = T.shape[:-2]
    flat = T.reshape(-1, 3, 3)
    _check_rotation(flat[:, :2, :2], "the rotation block T[..., :2, :2]", batch, tol)
    sine = 0.5 * (flat[:, 1, 0] - flat[:, 0, 1])
    cosine = 0.5 * (flat[:, 0, 0] + flat[:, 1, 1])
    theta = np.arctan2(sine, cosine)
    theta = np.where(theta == -np.pi, np.pi, theta) + 0.0
    t2 = theta * theta
    h = 0.5 * theta
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(
            t2 < SE2_SERIES_MAX_ANGLE_SQ,
            1.0 - t2 * (1.0 / 12.0 + t2 * (1.0 / 720.0)),
            h / np.tan(h),
        )
    px, py = flat[:, 0, 2], flat[:, 1, 2]
    scale = _scales(px, py)
    px, py = scale * px, scale * py
    out = np.empty((flat.shape[0], 3))
    out[:, 0] = (f * px + h * py) / scale
    out[:, 1] = (f * py - h * px) / scale
    out[:, 2] = theta
    return out.reshape(batch + (3,))
