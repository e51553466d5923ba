"""Rigid-body motions SE(3): twists, exponential, logarithm, adjoint, Jacobians of SO(3).

Notation (as in the book): a twist is ``xi = (v, w)``, linear part first (Murray-Li-Sastry,
Sophus); ``w`` is a rotation vector of angle ``tau = |w|``; ``W = [w]x``. A transform is the 4x4
homogeneous matrix ``T = [[R, p], [0, 1]]``. Lynch-Park's *Modern Robotics* and SciPy's
``RigidTransform.from_exp_coords`` order the twist ``(w, v)``: convert with
``np.concatenate([xi[..., 3:], xi[..., :3]], axis=-1)`` (the same expression converts back).

The rotation parts are ``solutions.so3.exp_so3`` and ``solutions.so3.log_so3``; this module adds
the translation, through the left Jacobian of SO(3),

    ``V = J_l(w) = sum_n W**n / (n + 1)! = I + B W + C W**2``,
    ``B = (1 - cos tau)/tau**2``, ``C = (tau - sin tau)/tau**3``,
    ``V**-1 = I - W/2 + D W**2``, ``D = (1 - (tau/2) cot(tau/2))/tau**2``.

Every function works on one input or on a batch: leading axes are batch axes. Each output
element is computed from its own input element by element-wise operations only, and the
branch (series or closed form) is chosen per element, so a batch gives the same numbers as
one call per element. Bad input raises ``ValueError`` naming what was expected; no function
returns NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from solutions.so3 import (
    ORTHOGONALITY_TOL,
    SKEW_TOL,
    FloatArray,
    _as_real_array,
    _at,
    _raise_non_finite,
    _stable_norm,
    hat,
    vee,
)
from solutions.so3 import _exp_block as _exp_so3_block  # exp_so3 written into a view
from solutions.so3 import _log_block as _log_so3_block  # log_so3 written into a view

__all__ = [
    "BOTTOM_ROW_TOL",
    "JACOBIAN_SERIES_MAX_ANGLE_SQ",
    "adjoint_se3",
    "exp_se3",
    "hat_se3",
    "left_jacobian_so3",
    "left_jacobian_so3_inv",
    "log_se3",
    "right_jacobian_so3",
    "right_jacobian_so3_inv",
    "vee_se3",
]

JACOBIAN_SERIES_MAX_ANGLE_SQ: float = 1e-6
"""Below this ``tau**2`` the coefficients of ``V = J_l`` and ``V**-1`` come from their series.

``B = 1/2 - tau**2/24 + tau**4/720``, ``C = 1/6 - tau**2/120 + tau**4/5040`` and
``D = 1/12 + tau**2/720 + tau**4/30240``; the first terms left out are ``tau**6/40320``,
``tau**6/362880`` and ``tau**6/1209600``, below ``2.5e-23``, ``2.8e-24`` and ``8.3e-25`` at the
threshold (``tau < 1e-3``): relative errors under ``1e-22``, far below float64 eps (2.2e-16).
The series need ``tau**2`` only, so they stay right where ``tau**2`` underflows
(``tau = 1e-300``) and at ``w = 0``, where the closed forms divide 0 by 0.
Above the threshold the closed forms are used with the unit axis ``a = w/tau``:
``V = I + b [a]x + c [a]x**2``, ``b = (1 - cos tau)/tau = sin(tau/2)**2/(tau/2)``,
``c = 1 - sin(tau)/tau``, and ``V**-1 = I - (tau/2) [a]x + (1 - (tau/2) cot(tau/2)) [a]x**2``.
``c`` and ``1 - (tau/2) cot(tau/2)`` cancel for small ``tau``, but each rounding error (about
eps) multiplies ``[a]x**2``, of norm 1, so it adds about eps ``|v|`` to ``V v``: no loss beyond
eps at any angle. The unit-axis form cannot overflow, whatever ``|w|``.
"""


BOTTOM_ROW_TOL: float = 1e-10
"""Largest accepted ``max |M[-1, :] - (0, ..., 0, 1)| / max(1, max |M|)`` of a transform ``M``.

The bottom row of a transform is never measured, only computed, so it is off by rounding
alone: ``exp_se3`` and ``exp_se2`` write it exactly, but ``scipy.linalg.expm`` (scaling and
squaring), ``np.linalg.inv`` and products of such matrices do not keep it, and their error grows
with the entries of the matrix (a bottom row ``r`` times ``T2`` adds ``r[:-1] . p2`` to the
last entry). Measured relative to ``max(1, max |M|)``: up to 21 eps for ``expm`` of twists with
``|w| <= 100`` and ``|v| <= 1e3`` (and their inverses and products), 38 eps after 1e4 products,
830 eps at ``|w| = 1e3`` (eps = 2.2e-16). 1e-10 (4.5e5 eps) leaves a margin of 500 over that, and
rejects every row rounding cannot explain: one off by 1e-6, a projective matrix, a transposed
transform (whose bottom row holds ``p``). The bottom row is only checked: no function uses it.
"""

_RESCALE_ABOVE: float = 2.0**1020
"""``J_l(w) u`` and ``J_l(w)**-1 u`` are computed from ``u / 8`` (then times 8, both exact for
normal numbers) where ``max |u_i|`` is above this, so that no intermediate overflows while the
result is representable. With ``m = max |u_i|``, a unit axis and the coefficients of ``exp``
(``|beta| <= 0.73``, ``0 <= gamma <= 1.22``) or of ``log`` (``|beta| <= pi/2``,
``0 <= gamma <= 1``, ``tau <= pi``), every intermediate of ``_apply`` is below ``5.6 m``
(Cauchy-Schwarz: ``|a x u|_i <= |u|``): below ``2**1023`` for ``m <= 2**1020``, and after the
scaling for any finite ``m``. Components below ``2**-1019`` of such an element lose bits in the
scaling, far below the rounding of the result (about ``eps * 2**1020``).
"""

_BLOCK: int = 8192
"""Batches are processed in blocks of this many elements, so that the temporaries stay in the
CPU cache. Every operation is element-wise, so the results do not depend on it."""


def _cross(
    a0: FloatArray, a1: FloatArray, a2: FloatArray, b0: FloatArray, b1: FloatArray, b2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Components of ``a x b``."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def _angles(w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(|w|**2, |w|)`` of rotation vectors given as rows ``w`` of shape ``(3, n)``; ``|w|`` is
    overflow-safe (where ``|w|**2`` overflows, ``|w|`` comes from ``_stable_norm``)."""
    x, y, z = w
    with np.errstate(over="ignore"):
        t2 = x * x
        t2 += y * y
        t2 += z * z
    tau = np.sqrt(t2)
    if not tau.max(initial=0.0) < np.inf:
        huge = ~np.isfinite(tau)
        tau[huge] = _stable_norm(x[huge], y[huge], z[huge])
    return t2, tau


def _coefficients(w: FloatArray, inverse: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(a, beta, gamma)`` with ``J_l(w) = I + beta [a]x + gamma [a]x**2`` (or ``J_l(w)**-1``
    if ``inverse``) for rotation vectors given as rows ``w`` of shape ``(3, n)``.

    Where ``tau**2 < JACOBIAN_SERIES_MAX_ANGLE_SQ``: ``a = w`` and the series of ``B, C`` (or
    ``-1/2, D``); elsewhere ``a = w/tau`` and ``b = sin(h)**2/h``, ``c = 1 - sin(h) cos(h)/h``
    (or ``-h``, ``1 - h/tan(h)``), ``h = tau/2``. ``tau`` is overflow-safe.
    """
    x, y, z = w
    t2, tau = _angles(w)
    h = 0.5 * tau
    with np.errstate(invalid="ignore", divide="ignore"):
        if inverse:
            beta = np.negative(h)
            gamma = np.tan(h)
            np.divide(h, gamma, out=gamma)
            np.subtract(1.0, gamma, out=gamma)
        else:
            s = np.sin(h)
            gamma = np.cos(h)
            gamma *= s
            gamma /= h
            np.subtract(1.0, gamma, out=gamma)
            beta = np.multiply(s, s, out=s)
            beta /= h
    small = t2 < JACOBIAN_SERIES_MAX_ANGLE_SQ
    if small.any():
        s2 = t2[small]
        if inverse:
            beta[small] = -0.5
            gamma[small] = 1.0 / 12.0 + s2 * (1.0 / 720.0 + s2 * (1.0 / 30240.0))
        else:
            beta[small] = 0.5 - s2 * (1.0 / 24.0 - s2 * (1.0 / 720.0))
            gamma[small] = 1.0 / 6.0 - s2 * (1.0 / 120.0 - s2 * (1.0 / 5040.0))
        tau[small] = 1.0
    return w / tau, beta, gamma


def _apply(
    a: FloatArray, beta: FloatArray, gamma: FloatArray, u: FloatArray, out: FloatArray
) -> None:
    """``out[:, i] = (u + beta (a x u) + gamma (a x (a x u)))_i``; ``a, u`` rows ``(3, n)``."""
    c = _cross(*a, *u)
    d = _cross(*a, *c)
    for i in range(3):
        t = np.multiply(beta, c[i], out=c[i])
        t += np.multiply(gamma, d[i], out=d[i])
        np.add(u[i], t, out=out[:, i])


def _apply_blocks(w: FloatArray, u: FloatArray, out: FloatArray, inverse: bool) -> None:
    """``out = J_l(w) u`` (or ``J_l(w)**-1 u``) for ``(n, 3)`` arrays, block by block; elements
    with ``max |u_i| > _RESCALE_ABOVE`` are computed from ``u / 8`` and multiplied by 8."""
    for start in range(0, w.shape[0], _BLOCK):
        stop = min(start + _BLOCK, w.shape[0])
        a, beta, gamma = _coefficients(np.ascontiguousarray(w[start:stop].T), inverse)
        ub = np.ascontiguousarray(u[start:stop].T)
        huge = np.abs(ub).max(axis=0, initial=0.0) > _RESCALE_ABOVE
        if huge.any():
            ub = np.where(huge, 0.125 * ub, ub)  # a new array: u itself is left alone
        _apply(a, beta, gamma, ub, out[start:stop])
        if huge.any():
            out[start:stop][huge] *= 8.0


def _matrix(a: FloatArray, beta: FloatArray, gamma: FloatArray) -> FloatArray:
    """``I + beta [a]x + gamma [a]x**2`` as ``(n, 3, 3)``, from ``[a]x**2 = a a^T - |a|**2 I``."""
    s0, s1, s2 = a * a
    J = np.empty((a.shape[1], 3, 3))
    J[:, 0, 0] = 1.0 - gamma * (s1 + s2)
    J[:, 1, 1] = 1.0 - gamma * (s0 + s2)
    J[:, 2, 2] = 1.0 - gamma * (s0 + s1)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        sym = gamma * (a[i] * a[j])
        skew = beta * a[k]
        J[:, i, j] = sym - skew
        J[:, j, i] = sym + skew
    return J


def _jacobian(w: ArrayLike, inverse: bool, right: bool) -> FloatArray:
    """``J_l``, ``J_r``, or their inverses (``J_r(w) = J_l(-w)``), shape ``(..., 3, 3)``."""
    flat, batch = _vectors(w, "w", 3)
    a, beta, gamma = _coefficients(np.ascontiguousarray(flat.T), inverse)
    if right:
        np.negative(beta, out=beta)
    return _matrix(a, beta, gamma).reshape(batch + (3, 3))


def _vectors(w: ArrayLike, name: str, size: int) -> tuple[FloatArray, tuple[int, ...]]:
    """``w`` as finite ``(n, size)`` float64 rows and its batch shape, or a ValueError."""
    arr = _as_real_array(w, name, (size,))
    if not np.isfinite(arr).all():
        _raise_non_finite(arr, name, 1)
    return arr.reshape(-1, size), arr.shape[:-1]


def _check_homogeneous(M: FloatArray, name: str, last: float, tol: float) -> None:
    """ValueError unless ``M`` is finite and its bottom row is ``(0, ..., 0, last)`` to within
    ``tol`` relative to the matrix: ``max |M[-1, :] - (0, ..., 0, last)| <= tol max(1, max |M|)``.

    ``tol`` is ``BOTTOM_ROW_TOL`` for transforms (``last = 1``) and ``vee``'s ``tol`` for twist
    matrices (``last = 0``).
    """
    if not np.isfinite(M).all():
        _raise_non_finite(M, name, 2)
    size = M.shape[-1]
    flat = M.reshape(-1, size, size)
    expected = np.zeros(size)
    expected[-1] = last
    dev = np.abs(flat[:, -1, :] - expected).max(axis=-1, initial=0.0)
    dev /= np.maximum(1.0, np.abs(flat).max(axis=(-2, -1), initial=0.0))
    bad = dev > tol
    if bad.any():
        first = int(np.argmax(bad))
        want = ", ".join(["0"] * (size - 1) + [f"{last:g}"])
        raise ValueError(
            f"{name} must have bottom row ({want}) within tol={tol:g} relative to "
            f"max(1, max |{name}|); got {tuple(flat[first, -1].tolist())}, off by "
            f"{dev[first]:.3g} relative" + _at(first, M.shape[:-2])
        )


def _check_rotation(R: FloatArray, name: str, batch: tuple[int, ...], tol: float) -> None:
    """ValueError unless each ``(n, d, d)`` block has ``max |R^T R - I| <= tol`` and ``det > 0``."""
    d = R.shape[-1]
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(d)).max(axis=(-2, -1), initial=0.0)
    bad = ~(err <= tol)
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"{name} must be a rotation matrix (orthogonal: max |R^T R - I| <= tol={tol:g}); "
            f"got max |R^T R - I| = {err[first]:.3g}" + _at(first, batch)
        )
    det = np.linalg.det(R)
    bad = det <= 0.0
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"{name} must be a rotation matrix (det = +1); got det = {det[first]:.6g}, "
            "a reflection" + _at(first, batch)
        )


def hat_se3(xi: ArrayLike) -> FloatArray:
    """4x4 matrix of a twist ``xi = (v, w)``: ``hat_se3(xi) = [[hat(w), v], [0, 0]]``.

    ``hat_se3(xi) @ (q, 1) = (w x q + v, 0)``; shape ``(..., 6) -> (..., 4, 4)``.
    """
    flat, batch = _vectors(xi, "xi", 6)
    X = np.zeros((flat.shape[0], 4, 4))
    X[:, :3, :3] = hat(flat[:, 3:])
    X[:, :3, 3] = flat[:, :3]
    return X.reshape(batch + (4, 4))


def vee_se3(X: ArrayLike, *, tol: float = SKEW_TOL) -> FloatArray:
    """Inverse of ``hat_se3``: ``(v, w) = (X[:3, 3], vee(X[:3, :3]))``.

    ``X`` must be a twist matrix: bottom row ``(0, 0, 0, 0)`` within ``tol`` relative to
    ``max(1, max |X|)`` (it is not used) and a skew-symmetric rotation block (``vee``'s test
    with ``tol``), else ValueError. ``vee_se3(hat_se3(xi)) == xi`` exactly.
    Shape ``(..., 4, 4) -> (..., 6)``.
    """
    X = _as_real_array(X, "X", (4, 4))
    _check_homogeneous(X, "X", 0.0, tol)
    try:
        w = vee(X[..., :3, :3], tol=tol)
    except ValueError as err:
        raise ValueError(f"the block X[..., :3, :3] of a twist matrix: {err}") from None
    return np.concatenate([X[..., :3, 3], w], axis=-1)


def exp_se3(xi: ArrayLike) -> FloatArray:
    """Homogeneous transform of a twist: ``exp(hat_se3(xi)) = [[exp_so3(w), V v], [0, 1]]``.

    ``V = J_l(w) = I + ((1 - cos tau)/tau**2) W + ((tau - sin tau)/tau**3) W**2``,
    ``tau = |w|``; series below ``JACOBIAN_SERIES_MAX_ANGLE_SQ``; ``V = I`` at ``w = 0`` (pure
    translation). Bottom row exactly ``(0, 0, 0, 1)``. Any finite ``xi``: the rotation block
    for any ``w``, and the translation is finite wherever ``V v`` is representable (``v`` near
    the float64 limit is scaled, see ``_RESCALE_ABOVE``; ``|V v| <= |v|``).
    Shape ``(..., 6) -> (..., 4, 4)``.
    """
    flat, batch = _vectors(xi, "xi", 6)
    v, w = flat[:, :3], flat[:, 3:]
    n = flat.shape[0]
    T = np.empty((n, 4, 4))
    T[:, 3, :3] = 0.0
    T[:, 3, 3] = 1.0
    ws = np.empty((13, min(n, _BLOCK)))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        _exp_so3_block(w[start:stop], T[start:stop, :3, :3], ws, start, batch)
    _apply_blocks(w, v, T[:, :3, 3], inverse=False)
    return T.reshape(batch + (4, 4))


def log_se3(T: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """Twist ``(v, w)`` of a transform, the angle ``tau = |w|`` in ``[0, pi]``.

    ``w = log_so3(R)`` and ``v = V**-1 p``, ``V**-1 = I - W/2 + D W**2``,
    ``D = (1 - (tau/2) cot(tau/2))/tau**2`` (series ``1/12 + tau**2/720 + tau**4/30240`` below
    ``JACOBIAN_SERIES_MAX_ANGLE_SQ``). At ``tau = pi`` the twists ``(v, w)`` and
    ``(v + w x p, -w)`` give the same ``T``; the one returned has the ``w`` of ``log_so3``: for
    an exactly symmetric rotation block the one whose first nonzero component is positive, for
    a half turn symmetric only up to rounding either one (what is guaranteed:
    ``exp_se3(log_se3(T)) = T`` to rounding, ``tau <= pi``). ``T`` must have bottom row
    ``(0, 0, 0, 1)`` within ``BOTTOM_ROW_TOL`` relative to ``max(1, max |T|)`` (as made by
    ``scipy.linalg.expm``, inverses and products; the row is not used) and a rotation block
    accepted by ``log_so3`` with ``tol`` (a noisy block gets the logarithm of its nearest
    rotation), else ValueError. Shape ``(..., 4, 4) -> (..., 6)``.
    """
    T = _as_real_array(T, "T", (4, 4))
    _check_homogeneous(T, "T", 1.0, BOTTOM_ROW_TOL)
    batch = T.shape[:-2]
    flat = T.reshape(-1, 4, 4)
    n = flat.shape[0]
    out = np.empty((n, 6))
    w = out[:, 3:]
    try:
        for start in range(0, n, _BLOCK):
            stop = min(start + _BLOCK, n)
            _log_so3_block(flat[start:stop, :3, :3], w[start:stop], start, batch, tol)
    except ValueError as err:
        message = str(err).replace("R must", "the rotation block T[..., :3, :3] must", 1)
        raise ValueError(message) from None
    _apply_blocks(w, flat[:, :3, 3], out[:, :3], inverse=True)
    return out.reshape(batch + (6,))


def adjoint_se3(T: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """Adjoint of a transform on twists ``(v, w)``: ``Ad_T = [[R, [p]x R], [0, R]]``.

    Defined by ``T hat_se3(xi) T**-1 = hat_se3(Ad_T xi)``, so ``xi_s = Ad_T xi_b``. ``T`` is
    checked as by ``log_se3`` (bottom row within ``BOTTOM_ROW_TOL``, not used;
    ``max |R^T R - I| <= tol``, ``det R > 0``). Shape ``(..., 4, 4) -> (..., 6, 6)``.
    """
    T = _as_real_array(T, "T", (4, 4))
    _check_homogeneous(T, "T", 1.0, BOTTOM_ROW_TOL)
    batch = T.shape[:-2]
    flat = T.reshape(-1, 4, 4)
    R = flat[:, :3, :3]
    _check_rotation(R, "the rotation block T[..., :3, :3]", batch, tol)
    p0, p1, p2 = flat[:, 0, 3], flat[:, 1, 3], flat[:, 2, 3]
    Ad = np.zeros((flat.shape[0], 6, 6))
    Ad[:, :3, :3] = R
    Ad[:, 3:, 3:] = R
    for j in range(3):  # column j of [p]x R is p x R[:, j]
        c0, c1, c2 = _cross(p0, p1, p2, R[:, 0, j], R[:, 1, j], R[:, 2, j])
        Ad[:, 0, 3 + j] = c0
        Ad[:, 1, 3 + j] = c1
        Ad[:, 2, 3 + j] = c2
    return Ad.reshape(batch + (6, 6))


def left_jacobian_so3(w: ArrayLike) -> FloatArray:
    """``J_l(w) = I + ((1 - cos tau)/tau**2) W + ((tau - sin tau)/tau**3) W**2`` (``= V``).

    ``J_l(w) = sum_n W**n/(n + 1)!``; series below ``JACOBIAN_SERIES_MAX_ANGLE_SQ``.
    ``J_l(w) = exp_so3(w) J_r(w)``. Shape ``(..., 3) -> (..., 3, 3)``.
    """
    return _jacobian(w, inverse=False, right=False)


def right_jacobian_so3(w: ArrayLike) -> FloatArray:
    """``J_r(w) = J_l(-w) = I - ((1 - cos tau)/tau**2) W + ((tau - sin tau)/tau**3) W**2``.

    The body angular velocity of ``R(t) = exp_so3(w(t))`` is ``w_b = J_r(w) dw/dt``.
    Shape ``(..., 3) -> (..., 3, 3)``.
    """
    return _jacobian(w, inverse=False, right=True)


def left_jacobian_so3_inv(w: ArrayLike) -> FloatArray:
    """``J_l(w)**-1 = I - W/2 + ((1 - (tau/2) cot(tau/2))/tau**2) W**2`` (``= V**-1``).

    Series ``1/12 + tau**2/720 + tau**4/30240`` of the last coefficient below
    ``JACOBIAN_SERIES_MAX_ANGLE_SQ``. ``J_l`` is singular at ``tau = 2 pi k``, ``k >= 1``; near
    there the entries grow like ``1/(tau - 2 pi k)``. Shape ``(..., 3) -> (..., 3, 3)``.
    """
    return _jacobian(w, inverse=True, right=False)


def right_jacobian_so3_inv(w: ArrayLike) -> FloatArray:
    """``J_r(w)**-1 = J_l(-w)**-1 = I + W/2 + ((1 - (tau/2) cot(tau/2))/tau**2) W**2``.

    First-order composition: ``exp(a) exp(d) = exp(a + J_r(a)**-1 d + O(|d|**2))``.
    Shape ``(..., 3) -> (..., 3, 3)``.
    """
    return _jacobian(w, inverse=True, right=True)
