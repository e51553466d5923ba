"""Exponential and logarithm maps of SO(3): the reference implementation.

Notation (as in the book): ``w = omega * tau`` is a rotation vector (unit axis ``omega``, angle
``tau``), ``W = [omega]x`` the hat of the unit axis, ``s_tau = sin(tau)``, ``c_tau = cos(tau)``,
``v_tau = 1 - cos(tau)``.

Every function works on one input or on a batch: leading axes are batch axes (``(..., 3)`` for
vectors, ``(..., 3, 3)`` for matrices). Each output element is computed from its own input
element by element-wise operations only, so a batch gives the same numbers as one call per
element. Branches (small angle, angle near pi) are chosen per element; their thresholds are the
named module constants below, each with the reason for its value.

Bad input (wrong shape, non-finite entries, a matrix that is not a rotation, an axis that is not
a unit vector) raises ``ValueError`` naming what was expected; no function returns NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "EXP_SERIES_MAX_ANGLE_SQ",
    "LOG_SERIES_MAX_SIN_SQ",
    "LOG_SYMMETRIC_MAX_COS",
    "ORTHOGONALITY_TOL",
    "SKEW_TOL",
    "UNIT_AXIS_TOL",
    "exp_so3",
    "exp_so3_axis_angle",
    "hat",
    "log_so3",
    "log_so3_axis_angle",
    "vee",
]

FloatArray = NDArray[np.float64]

EXP_SERIES_MAX_ANGLE_SQ: float = 1e-6
"""``exp_so3`` uses Taylor series where ``tau**2 = |w|**2`` is below this (``tau < 1e-3``).

The closed forms of ``2 sin(tau/2)/tau`` and ``cos(tau/2)`` have no cancellation at any angle,
so the series is only needed where ``tau = sqrt(|w|**2)`` divides 0 by 0 or loses digits to
underflow (``|w|**2`` below 2.2e-308 is subnormal). The series kept (up to ``tau**4``) have
truncation error below ``tau**6/46080 < 2.2e-23`` at the threshold, far under float64 eps
(2.2e-16), so both sides of the threshold agree to rounding; the threshold sits far above the
underflow range and far below angles where the series would need more terms.
"""

LOG_SERIES_MAX_SIN_SQ: float = 1e-6
"""``log_so3`` uses the series of ``tau/sin(tau)`` where ``sin(tau)**2`` is below this.

With ``a = vee((R - R^T)/2) = sin(tau) omega`` and ``s = |a| = sin(tau)``, the rotation vector is
``w = a * tau/s``. Below the threshold (``s < 1e-3``) ``tau/s = arcsin(s)/s =
1 + s**2/6 + 3 s**4/40 + O(s**6)``, truncation error ``5 s**6/112 < 4.5e-20`` (far under eps),
and it needs ``s**2`` only, so it stays exact when ``s**2`` underflows (``tau = 1e-300``).
Above it, ``atan2(s, c)/s`` has no 0/0 and ``s**2 >= 1e-6`` is far from underflow.
"""

LOG_SYMMETRIC_MAX_COS: float = 0.0
"""``log_so3`` takes the axis from the symmetric part where ``cos(tau)`` is below this.

The skew part ``(R - R^T)/2 = sin(tau) W`` amplifies the rounding of ``R`` (about eps) by
``tau/sin(tau)``, which is unbounded as ``tau -> pi``; the symmetric part
``(R + R^T)/2 - cos(tau) I = v_tau omega omega^T`` amplifies it by about
``1/(v_tau |omega_k|) <= sqrt(3)`` (column ``k`` of the largest diagonal entry,
``omega_k**2 >= 1/3``) once ``tau >= pi/2`` (``v_tau >= 1``), but without bound as
``tau -> 0``. At ``tau = pi/2`` (``cos(tau) = 0``) both factors are below 2, so the switch is
placed there.
"""

ORTHOGONALITY_TOL: float = 1e-6
"""Default ``tol`` of ``log_so3``: largest accepted ``max |R^T R - I|`` (entrywise).

Rotations computed in float64 (products of many rotations, or matrices read from files with
8-9 significant digits) are orthogonal to 1e-15 ... 1e-8; a matrix off by more than 1e-6 is not
a rotation that rounding explains, and its logarithm would be meaningless.
"""

SKEW_TOL: float = 1e-12
"""Default ``tol`` of ``vee``: largest accepted ``max |W + W^T| / max(1, max |W|)``.

``hat`` gives an exactly skew matrix, and sums or scalings of skew matrices stay skew to a few
eps relative to their size; 1e-12 leaves room for that and rejects anything else.
"""

UNIT_AXIS_TOL: float = 1e-9
"""Default ``tol`` of ``exp_so3_axis_angle``: largest accepted ``| |omega| - 1 |``.

A float64 vector divided by its norm is unit to about 1e-16; axes stored with 9-10 digits are
unit to about 1e-9. A larger deviation means the caller passed a non-unit vector (for example
a rotation vector where an axis was expected).
"""


_IDENTITY: FloatArray = np.eye(3)[:, :, None]
"""The identity as a (3, 3, 1) array: subtracted from the (3, 3, n) entries of ``R^T R``."""

_BLOCK: int = 8192
"""Batches are processed in blocks of this many elements, so that the temporaries stay in the
CPU cache. Every operation is element-wise, so the results do not depend on it."""


def _as_real_array(x: ArrayLike, name: str, trailing: tuple[int, ...]) -> FloatArray:
    """``x`` as a float64 array with the given trailing shape, or a ValueError naming ``name``."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiub":
        raise ValueError(
            f"{name} must be an array of real numbers, got dtype {arr.dtype} "
            f"(expected shape (..., {', '.join(map(str, trailing))}))"
        )
    arr = arr.astype(np.float64, copy=False)
    n = len(trailing)
    if arr.ndim < n or arr.shape[arr.ndim - n :] != trailing:
        want = ", ".join(map(str, trailing))
        raise ValueError(f"{name} must have shape (..., {want}), got shape {arr.shape}")
    return arr


def _at(flat_index: int, batch: tuple[int, ...]) -> str:
    """`` at batch index (i, j, ...)`` for error messages (empty for a single input)."""
    if not batch:
        return ""
    return f" at batch index {tuple(int(i) for i in np.unravel_index(flat_index, batch))}"


def _raise_non_finite(arr: FloatArray, name: str, n_trailing: int) -> None:
    """Raise a ValueError pointing at the first element of ``arr`` with a NaN or infinity."""
    batch = arr.shape[: arr.ndim - n_trailing]
    bad = ~np.isfinite(arr).reshape(-1, int(np.prod(arr.shape[arr.ndim - n_trailing :])))
    first = int(np.argmax(bad.any(axis=-1)))
    raise ValueError(f"{name} must have finite entries; found NaN or infinity{_at(first, batch)}")


def hat(w: ArrayLike) -> FloatArray:
    """Skew-symmetric matrix of a vector: ``hat(w) @ b == cross(w, b)``.

    ``hat((x, y, z)) = [[0, -z, y], [z, 0, -x], [-y, x, 0]]``; shape ``(..., 3) -> (..., 3, 3)``.
    """
    w = _as_real_array(w, "w", (3,))
    if not np.isfinite(w).all():
        _raise_non_finite(w, "w", 1)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1] = -z
    W[..., 0, 2] = y
    W[..., 1, 0] = z
    W[..., 1, 2] = -x
    W[..., 2, 0] = -y
    W[..., 2, 1] = x
    return W


def vee(W: ArrayLike, *, tol: float = SKEW_TOL) -> FloatArray:
    """Inverse of ``hat``: ``vee(W) = (W[2,1] - W[1,2], W[0,2] - W[2,0], W[1,0] - W[0,1]) / 2``.

    The skew part is averaged, so ``vee(hat(w)) == w`` exactly. ``W`` must be skew-symmetric:
    ``max |W + W^T| <= tol * max(1, max |W|)`` per matrix (diagonal included), else ValueError.
    Shape ``(..., 3, 3) -> (..., 3)``.
    """
    W = _as_real_array(W, "W", (3, 3))
    if not np.isfinite(W).all():
        _raise_non_finite(W, "W", 2)
    batch = W.shape[:-2]
    flat = W.reshape(-1, 3, 3)
    asym = np.abs(flat + np.swapaxes(flat, -1, -2)).max(axis=(-2, -1), initial=0.0)
    asym /= np.maximum(1.0, np.abs(flat).max(axis=(-2, -1), initial=0.0))
    bad = asym > tol
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"W must be skew-symmetric (W^T = -W within tol={tol:g} relative to max(1, |W|)); "
            f"got max |W + W^T| / max(1, |W|) = {asym[first]:.3g}{_at(first, batch)}"
        )
    out = np.empty(W.shape[:-1])
    np.subtract(W[..., 2, 1], W[..., 1, 2], out=out[..., 0])
    np.subtract(W[..., 0, 2], W[..., 2, 0], out=out[..., 1])
    np.subtract(W[..., 1, 0], W[..., 0, 1], out=out[..., 2])
    out *= 0.5
    return out


def _stable_norm(x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """``|(x, y, z)|`` without overflow or underflow: ``m * |(x, y, z) / m|``, ``m = max |.|``."""
    m = np.maximum(np.maximum(np.abs(x), np.abs(y)), np.abs(z))
    with np.errstate(invalid="ignore", divide="ignore"):
        xs, ys, zs = x / m, y / m, z / m
        n = m * np.sqrt(xs * xs + ys * ys + zs * zs)
    return np.where(m > 0, n, 0.0)


def _half_angle_from_tan(
    t: FloatArray, quarter: FloatArray, dk: FloatArray, q0: FloatArray, u: FloatArray, v: FloatArray
) -> None:
    """From ``t = tan(tau/4)``: ``dk = 2 sin(tau/2)/tau``, ``q0 = cos(tau/2)`` (``u, v``: scratch).

    ``sin(tau/2) = 2t/(1 + t**2)`` and ``cos(tau/2) = (1 - t)(1 + t)/(1 + t**2)``: one
    transcendental call instead of two, and no cancellation (``1 - t`` is exact near ``t = 1``).
    """
    one_plus_tt = np.multiply(t, t, out=u)
    one_plus_tt += 1.0
    np.divide(t, quarter, out=dk)
    dk /= one_plus_tt
    np.subtract(1.0, t, out=q0)
    q0 *= np.add(1.0, t, out=v)
    q0 /= one_plus_tt


def _exp_block(
    w: FloatArray, R: FloatArray, ws: FloatArray, offset: int, batch: tuple[int, ...]
) -> None:
    """``R[:] = exp_so3(w)`` for one block of ``n`` rotation vectors, in the workspace ``ws``."""
    n = w.shape[0]
    x, y, z = w[:, 0], w[:, 1], w[:, 2]
    t2, dk, q0, dx, dy, dz, qx, qy, qz, u, v = (row[:n] for row in ws[:11])
    with np.errstate(over="ignore", invalid="ignore"):
        np.multiply(x, x, out=t2)
        t2 += np.multiply(y, y, out=u)
        t2 += np.multiply(z, z, out=u)
    # One pass each, no temporaries: the max is NaN or inf where some |w|**2 is not finite.
    finite = bool(t2.max() < np.inf)
    if not finite and not np.isfinite(w).all():
        bad = ~np.isfinite(w).all(axis=-1)
        raise ValueError(
            "w must have finite entries; found NaN or infinity"
            + _at(offset + int(np.argmax(bad)), batch)
        )
    if finite and t2.min() >= EXP_SERIES_MAX_ANGLE_SQ:
        quarter = np.sqrt(t2, out=u)
        quarter *= 0.25
        t = np.tan(quarter, out=v)
        _half_angle_from_tan(t, quarter, dk, q0, qx, qy)
    else:
        # Per element: series where small, closed form elsewhere, overflow-safe norm where
        # |w|**2 overflowed. Each element gets the formula it would get on its own.
        small = t2 < EXP_SERIES_MAX_ANGLE_SQ
        s2 = t2[small]
        dk[small] = 1.0 - s2 * (1.0 / 24.0 - s2 * (1.0 / 1920.0))
        q0[small] = 1.0 - s2 * (0.125 - s2 * (1.0 / 384.0))
        big = ~small
        theta = np.sqrt(t2[big])
        huge = ~np.isfinite(theta)
        if huge.any():
            theta[huge] = _stable_norm(x[big][huge], y[big][huge], z[big][huge])
        quarter = 0.25 * theta
        t = np.tan(quarter)
        dk_big, q0_big = np.empty_like(t), np.empty_like(t)
        _half_angle_from_tan(t, quarter, dk_big, q0_big, np.empty_like(t), np.empty_like(t))
        dk[big] = dk_big
        q0[big] = q0_big
    # q = (sin(tau/2)/tau) w and d = 2 q (halving and doubling are exact): 2 q_i q_j = d_i q_j.
    np.multiply(dk, x, out=dx)
    np.multiply(dk, y, out=dy)
    np.multiply(dk, z, out=dz)
    np.multiply(0.5, dx, out=qx)
    np.multiply(0.5, dy, out=qy)
    np.multiply(0.5, dz, out=qz)
    # Diagonal: R[i,i] = (q0**2 + q_i**2) - (q_j**2 + q_k**2); the intermediates stay <= 1,
    # which rounds less than 1 - 2 (q_j**2 + q_k**2) (intermediates up to 2).
    sq0 = np.multiply(q0, q0, out=t2)
    sqx = np.multiply(qx, qx, out=dk)
    sqy = np.multiply(qy, qy, out=u)
    sqz = np.multiply(qz, qz, out=v)
    p, m = ws[11, :n], ws[12, :n]
    np.add(sq0, sqx, out=p)
    np.subtract(p, np.add(sqy, sqz, out=m), out=R[:, 0, 0])
    np.add(sq0, sqy, out=p)
    np.subtract(p, np.add(sqx, sqz, out=m), out=R[:, 1, 1])
    np.add(sq0, sqz, out=p)
    np.subtract(p, np.add(sqx, sqy, out=m), out=R[:, 2, 2])
    # Off-diagonal: R[i,j] = 2 (q_i q_j - q0 eps_ijk q_k).
    xy = np.multiply(dx, qy, out=t2)
    xz = np.multiply(dx, qz, out=dk)
    yz = np.multiply(dy, qz, out=u)
    np.multiply(q0, dz, out=v)
    np.subtract(xy, v, out=R[:, 0, 1])
    np.add(xy, v, out=R[:, 1, 0])
    np.multiply(q0, dy, out=v)
    np.add(xz, v, out=R[:, 0, 2])
    np.subtract(xz, v, out=R[:, 2, 0])
    np.multiply(q0, dx, out=v)
    np.subtract(yz, v, out=R[:, 1, 2])
    np.add(yz, v, out=R[:, 2, 1])


def exp_so3(w: ArrayLike) -> FloatArray:
    """Rotation matrix of a rotation vector, by Rodrigues' formula (any norm, 0 included).

    ``exp([w]x) = I + (sin tau / tau) [w]x + ((1 - cos tau) / tau**2) [w]x**2``, ``tau = |w|``.

    Computed in the half-angle (unit quaternion) form, which has no cancellation at any angle:
    with ``q0 = cos(tau/2)`` and ``q = (sin(tau/2)/tau) w`` (so ``sin tau / tau =
    2 q0 sin(tau/2)/tau`` and ``(1 - cos tau)/tau**2 = 2 (sin(tau/2)/tau)**2``),
    ``R = (q0**2 - |q|**2) I + 2 q q^T + 2 q0 [q]x``, entry by entry
    ``R[i,i] = (q0**2 + q_i**2) - (q_j**2 + q_k**2)``, ``R[i,j] = 2 (q_i q_j - q0 eps_ijk q_k)``.
    Both half-angle values come from one ``t = tan(tau/4)``: ``sin(tau/2) = 2t/(1 + t**2)``,
    ``cos(tau/2) = (1 - t)(1 + t)/(1 + t**2)``.
    For ``tau**2 < EXP_SERIES_MAX_ANGLE_SQ``: ``2 sin(tau/2)/tau = 1 - tau**2/24 + tau**4/1920``,
    ``cos(tau/2) = 1 - tau**2/8 + tau**4/384``.
    Shape ``(..., 3) -> (..., 3, 3)``.
    """
    w = _as_real_array(w, "w", (3,))
    batch = w.shape[:-1]
    flat = w.reshape(-1, 3)
    n = flat.shape[0]
    R = np.empty((n, 3, 3))
    ws = np.empty((13, min(n, _BLOCK)))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        _exp_block(flat[start:stop], R[start:stop], ws, start, batch)
    return R.reshape(batch + (3, 3))


def exp_so3_axis_angle(
    omega: ArrayLike, tau: ArrayLike, *, tol: float = UNIT_AXIS_TOL
) -> FloatArray:
    """Rotation by angle ``tau`` about the unit axis ``omega``: Rodrigues' formula.

    ``exp(tau W) = I + s_tau W + v_tau W**2``, ``W = [omega]x``, ``s_tau = sin tau``,
    ``v_tau = 1 - cos tau``; computed as ``exp_so3(tau * omega)``.
    ``omega`` has shape ``(..., 3)`` and must satisfy ``| |omega| - 1 | <= tol``; ``tau`` (any
    real) broadcasts against ``omega.shape[:-1]``. Returns shape ``(..., 3, 3)``.
    """
    omega = _as_real_array(omega, "omega", (3,))
    tau_arr = np.asarray(tau)
    if tau_arr.dtype.kind not in "fiub":
        raise ValueError(f"tau must be real numbers, got dtype {tau_arr.dtype}")
    tau_arr = tau_arr.astype(np.float64, copy=False)
    if not np.isfinite(omega).all():
        _raise_non_finite(omega, "omega", 1)
    if not np.isfinite(tau_arr).all():
        raise ValueError("tau must be finite; found NaN or infinity")
    try:
        np.broadcast_shapes(omega.shape[:-1], tau_arr.shape)
    except ValueError:
        raise ValueError(
            f"tau must broadcast against the batch shape of omega {omega.shape[:-1]}, "
            f"got shape {tau_arr.shape}"
        ) from None
    dev = np.abs(np.sqrt((omega * omega).sum(axis=-1)) - 1.0)
    if (dev > tol).any():
        raise ValueError(
            f"omega must be a unit vector (| |omega| - 1 | <= tol={tol:g}); "
            f"got | |omega| - 1 | = {float(dev.max()):.3g}"
        )
    return exp_so3(omega * tau_arr[..., None])


def _log_block(
    R: FloatArray, out: FloatArray, offset: int, batch: tuple[int, ...], tol: float
) -> None:
    """``out[:] = log_so3(R)`` for one block of matrices, after checking they are rotations."""
    # T[i, j] = R[:, i, j]: each entry contiguous over the block, so that the 3x3 products
    # below are one call per term (T[k, :, None] * T[k, None, :] is the outer product of row k).
    T = np.ascontiguousarray(R.transpose(1, 2, 0))
    # E = R^T R - I, E[i, j] = sum_k R[k, i] R[k, j] - delta_ij (symmetric).
    with np.errstate(over="ignore", invalid="ignore"):
        E = T[0, :, None] * T[0, None, :]
        E += T[1, :, None] * T[1, None, :]
        E += T[2, :, None] * T[2, None, :]
        E -= _IDENTITY
        err = np.abs(E).max(axis=(0, 1))
    # Check: max |R^T R - I| <= tol, then det R > 0.
    bad = ~(err <= tol)  # also catches NaN (non-finite input or overflow)
    if bad.any():
        first = int(np.argmax(bad))
        if not np.isfinite(R[first]).all():
            first = int(np.argmax(~np.isfinite(R).all(axis=(1, 2))))
            raise ValueError(
                "R must have finite entries; found NaN or infinity" + _at(offset + first, batch)
            )
        raise ValueError(
            f"R must be a rotation matrix (orthogonal: max |R^T R - I| <= tol={tol:g}); "
            f"got max |R^T R - I| = {err[first]:.3g}" + _at(offset + first, batch)
        )
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = T
    det = r00 * (r11 * r22 - r12 * r21)
    det -= r01 * (r10 * r22 - r12 * r20)
    det += r02 * (r10 * r21 - r11 * r20)
    bad = det <= 0.0
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"R must be a rotation matrix (det = +1); got det = {det[first]:.6g}, "
            "a reflection" + _at(offset + first, batch)
        )

    # An exactly symmetric R has a symmetric polar factor (R and (R^T R)^(-1/2) = (R**2)^(-1/2)
    # commute): I or a half turn, angle exactly 0 or pi. The rounding of R H below would give it
    # a skew part of rounding size, whose sign would decide the sign of the axis at pi; it is
    # set to zero instead, so that the sign rule at pi holds.
    symmetric = T[0, 1] == T[1, 0]
    symmetric &= T[0, 2] == T[2, 0]
    symmetric &= T[1, 2] == T[2, 1]

    # Replace R by its nearest rotation, the polar factor Q = R (R^T R)^(-1/2) = R (I + E)^(-1/2)
    # = R (I - E/2 + 3 E**2/8 - 5 E**3/16 + ...), to O(|E|**3): Q = R - R H with
    # H = E/2 - 3 E**2/8 (symmetric). H is of the size of E, so its rounding is far below that
    # of R; for an exact rotation up to rounding, H is of the order of eps.
    H = E[:, 0, None] * E[0, None, :]
    H += E[:, 1, None] * E[1, None, :]
    H += E[:, 2, None] * E[2, None, :]
    H *= -0.375
    E *= 0.5
    H += E
    Q = T[:, 0, None] * H[0, None, :]
    Q += T[:, 1, None] * H[1, None, :]
    Q += T[:, 2, None] * H[2, None, :]
    np.subtract(T, Q, out=Q)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = Q

    # From here on r_ij are the entries of Q.
    # a = vee((R - R^T)/2) = sin(tau) omega, c = (tr R - 1)/2 = cos(tau), tau = atan2(|a|, c).
    a0 = r21 - r12
    a0 *= 0.5
    a1 = r02 - r20
    a1 *= 0.5
    a2 = r10 - r01
    a2 *= 0.5
    if symmetric.any():
        a0[symmetric] = 0.0
        a1[symmetric] = 0.0
        a2[symmetric] = 0.0
    s_sq = a0 * a0
    s_sq += a1 * a1
    s_sq += a2 * a2
    c = r00 + r11
    c += r22
    c -= 1.0
    c *= 0.5
    s = np.sqrt(s_sq)
    tau = np.arctan2(s, c)

    sym = c < LOG_SYMMETRIC_MAX_COS
    all_sym = bool(sym.all())
    if not all_sym:
        # tau <= pi/2: w = a * tau / sin(tau), series of tau/sin(tau) for small sin(tau).
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.divide(tau, s, out=s)
        series = s_sq < LOG_SERIES_MAX_SIN_SQ
        if series.any():
            t2 = s_sq[series]
            f[series] = 1.0 + t2 * (1.0 / 6.0 + t2 * (3.0 / 40.0))
        np.multiply(a0, f, out=out[:, 0])
        np.multiply(a1, f, out=out[:, 1])
        np.multiply(a2, f, out=out[:, 2])
    if all_sym or sym.any():
        # tau > pi/2: axis from the symmetric part S = (R + R^T)/2 - c I = v_tau omega omega^T,
        # its column k of largest diagonal entry S[k, k] = v_tau omega_k**2 >= v_tau / 3.
        d0 = r00 - c
        d1 = r11 - c
        d2 = r22 - c
        s01 = r01 + r10
        s01 *= 0.5
        s02 = r02 + r20
        s02 *= 0.5
        s12 = r12 + r21
        s12 *= 0.5
        k0 = (d0 >= d1) & (d0 >= d2)
        k1 = ~k0 & (d1 >= d2)
        col0 = np.where(k0, d0, np.where(k1, s01, s02))
        col1 = np.where(k0, s01, np.where(k1, d1, s12))
        col2 = np.where(k0, s02, np.where(k1, s12, d2))
        # Sign: a . omega = sin(tau) > 0; at tau = pi (a = 0: R exactly symmetric), the first
        # nonzero entry > 0.
        dot = a0 * col0
        dot += a1 * col1
        dot += a2 * col2
        first = np.where(col0 != 0.0, col0, np.where(col1 != 0.0, col1, col2))
        negative = (dot < 0.0) | ((dot == 0.0) & (first < 0.0))
        n = col0 * col0
        n += col1 * col1
        n += col2 * col2
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.divide(tau, np.sqrt(n, out=n), out=n)
        np.negative(g, out=g, where=negative)
        where = True if all_sym else sym
        np.multiply(col0, g, out=out[:, 0], where=where)
        np.multiply(col1, g, out=out[:, 1], where=where)
        np.multiply(col2, g, out=out[:, 2], where=where)


def log_so3(R: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """Principal logarithm of a rotation: rotation vector ``w = tau omega``, ``tau in [0, pi]``.

    With ``a = vee((R - R^T)/2) = sin(tau) omega`` and ``c = (tr R - 1)/2 = cos(tau)``:
    ``tau = atan2(|a|, c)`` (accurate at every angle, unlike ``arccos(c)``), and

    - ``c >= LOG_SYMMETRIC_MAX_COS`` (``tau <= pi/2``): ``w = a * tau / sin(tau)``, with
      ``tau/sin(tau) = 1 + s**2/6 + 3 s**4/40`` (``s = |a|``) where
      ``s**2 < LOG_SERIES_MAX_SIN_SQ``; ``log(I) = 0``.
    - ``c < LOG_SYMMETRIC_MAX_COS`` (``tau > pi/2``): ``(R + R^T)/2 - c I = v_tau omega omega^T``;
      ``omega`` is its column ``k`` of largest diagonal entry, normalised, with the sign that
      makes ``a . omega > 0``. At ``tau = pi`` (both ``+-pi omega`` are logarithms), which in
      float64 is an exactly symmetric ``R`` (``R == R^T`` entry by entry, such as
      ``2 omega omega^T - I`` or ``diag(1, -1, -1)``: its polar factor is symmetric, ``a = 0``
      and ``tau = pi`` exactly), the sign makes the first nonzero component of ``omega``
      positive. A half turn symmetric only up to rounding (``exp_so3(pi * omega)``,
      ``scipy.linalg.expm``, SciPy's ``Rotation``, products) is a rotation by
      ``pi - O(eps)`` whose skew part is rounding: either sign may be returned, as that skew
      part decides; what holds is ``|w| <= pi`` and ``exp_so3(w) = R`` to rounding.

    A matrix that is a rotation only up to rounding or noise gets the logarithm of its nearest
    rotation, the orthogonal polar factor ``Q = R (R^T R)^(-1/2)``: the formulas above are applied
    to ``R (I - E/2 + 3 E**2/8)``, ``E = R^T R - I``, which is ``Q`` up to about
    ``5/16 |E|_2**3`` (below 1e-17 for ``max |E| <= 1e-6``), the first terms of
    ``(I + E)^(-1/2)``. A trace slightly above 3 or below -1 is fine. ``R`` must have
    ``max |R^T R - I| <= tol`` and ``det R > 0``, else ValueError.
    Shape ``(..., 3, 3) -> (..., 3)``.
    """
    R = _as_real_array(R, "R", (3, 3))
    batch = R.shape[:-2]
    flat = R.reshape(-1, 3, 3)
    n = flat.shape[0]
    out = np.empty((n, 3))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        _log_block(flat[start:stop], out[start:stop], start, batch, tol)
    return out.reshape(batch + (3,))


def log_so3_axis_angle(
    R: ArrayLike, *, tol: float = ORTHOGONALITY_TOL
) -> tuple[FloatArray, FloatArray]:
    """Unit axis and angle of a rotation: ``(omega, tau)`` with ``log_so3(R) = tau * omega``.

    ``tau = |log_so3(R)|`` in ``[0, pi]`` and ``omega = log_so3(R) / tau``. For ``tau = 0``
    (``R = I``) every axis works; ``omega = (0, 0, 1)`` is returned. At ``tau = pi`` the sign
    rule of ``log_so3`` applies. Shapes ``(..., 3, 3) -> ((..., 3), (...))``.
    """
    w = log_so3(R, tol=tol)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    tau = np.minimum(_stable_norm(x, y, z), np.pi)
    m = np.maximum(np.maximum(np.abs(x), np.abs(y)), np.abs(z))
    zero = m == 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        scaled = w / m[..., None]
        omega = scaled / np.sqrt((scaled * scaled).sum(axis=-1))[..., None]
    omega[zero] = (0.0, 0.0, 1.0)
    return omega, np.asarray(tau, dtype=np.float64)
