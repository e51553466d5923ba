"""Calculus on SE(3): the 6x6 Jacobians, the right plus and minus, geodesic interpolation and the
first-order propagation of a covariance.

Conventions (as in ``se3.py`` and the book): a twist is ``xi = (v, w)``, linear part first;
``tau = |w|``; ``V = [v]x``, ``W = [w]x``. Perturbations are on the right, in the body frame:

    ``T (+) xi = T exp(hat(xi))``, ``T1 (-) T0 = log(T0^-1 T1)`` (so ``T0 (+) (T1 (-) T0) = T1``),

and the same for SO(3) with ``R`` and a rotation vector. The Jacobians of SE(3) are those of
SO(3) lifted to twists, defined as in ``so3-jacobians.md``: for every ``delta``,

    ``d/dt exp(hat(xi + t delta)) exp(-hat(xi)) = hat(J_l(xi) delta)`` (at ``t = 0``),
    ``exp(-hat(xi)) d/dt exp(hat(xi + t delta)) = hat(J_r(xi) delta)``.

With ``ad_xi = [[W, V], [0, W]]`` (``hat(ad_xi eta) = [hat(xi), hat(eta)]``),
``J_l(xi) = sum_n ad_xi**n / (n + 1)!``. ``ad_xi`` is block upper-triangular, so

    ``J_l(xi) = [[J_l(w), Q(v, w)], [0, J_l(w)]]``,
    ``Q(v, w) = sum_n (sum_{i + j = n} W**i V W**j) / (n + 2)!``,

and ``J_r(xi) = J_l(-xi)``, ``J_l(xi) = Ad_{exp(xi)} J_r(xi)``, ``J_l(xi)**-1 =
[[J_l(w)**-1, -J_l(w)**-1 Q J_l(w)**-1], [0, J_l(w)**-1]]``. The series of ``Q`` reduces, with
``W**3 = -tau**2 W`` and, for unit ``a``, ``[a]x [v]x [a]x = -(a . v) [a]x``,
``[a]x [v]x + [v]x [a]x = v a^T + a v^T - 2 (a . v) I``, ``[a]x**2 V + V [a]x**2 =
-V - (a . v) [a]x``, to the closed form (Barfoot's ``Q``, rewritten in fewer terms):

    ``Q = B V + C (v w^T + w v^T - 2 (w . v) I) + (w . v) (E W + F W**2)``,
    ``B = (1 - cos tau)/tau**2``, ``C = (tau - sin tau)/tau**3``,
    ``E = (tau sin tau - 2 (1 - cos tau))/tau**4``,
    ``F = -(2 tau - 3 sin tau + tau cos tau)/tau**5``

(``E = B'(tau)/tau``, ``F = C'(tau)/tau``). Covariances are of a right perturbation:
``T = T_bar exp(hat(eps))``, ``eps ~ N(0, S)``.

Every function works on one input or on a batch (leading axes); batch shapes broadcast. Bad
input raises ``ValueError`` naming what was expected; no function returns NaN.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from solutions.se3 import (
    BOTTOM_ROW_TOL,
    JACOBIAN_SERIES_MAX_ANGLE_SQ,
    _angles,
    _check_homogeneous,
    _check_rotation,
    _vectors,
    adjoint_se3,
    exp_se3,
    log_se3,
)
from solutions.so3 import (
    ORTHOGONALITY_TOL,
    FloatArray,
    _as_real_array,
    _at,
    _raise_non_finite,
    exp_so3,
    log_so3,
)

__all__ = [
    "COVARIANCE_TOL",
    "Q_SERIES_MAX_ANGLE_SQ",
    "compose_covariance_se3",
    "interpolate_se3",
    "inverse_covariance_se3",
    "left_jacobian_se3",
    "left_jacobian_se3_inv",
    "minus_se3",
    "minus_so3",
    "plus_se3",
    "plus_so3",
    "right_jacobian_se3",
    "right_jacobian_se3_inv",
]

Q_SERIES_MAX_ANGLE_SQ: float = 0.25
"""Below this ``tau**2`` (``tau < 1/2``) the coefficients ``C, E, F`` of ``Q`` come from series.

In the unit axis ``a = w/tau``, ``Q = B V + k (v a^T + a v^T - 2 (a . v) I) + (a . v)
(e [a]x + f [a]x**2)`` with ``k = C tau = (1 - sin(tau)/tau)/tau``, ``e = E tau**2 =
sin(tau)/tau - 2 B`` and ``f = F tau**3 = (1 - cos tau)/tau - 3 k``. Computed from
``g = 1 - sin(tau)/tau`` (absolute error about 0.75 eps, eps = 2.2e-16), ``k`` has absolute error
about ``0.75 eps/tau`` and ``f`` about ``2.3 eps/tau``; the matrices they multiply have
Frobenius norm at most ``5.5 |v|`` and ``1.5 |v|``, and ``|Q| >= 0.7 |v|`` there, so the relative
error of ``Q`` is at most about ``10 eps/tau``: 4.7e-15 at ``tau = 1/2``, growing as ``tau``
falls. Below the threshold, the series (in ``tau**2``, seven terms each)

    ``C = sum_k (-1)**k tau**(2k) / (2k + 3)!``,
    ``E = sum_{m >= 2} (-1)**m (2 - 2m) tau**(2m - 4) / (2m)!``,
    ``F = -sum_{k >= 2} (-1)**k (2k - 2) tau**(2k - 4) / (2k + 1)!``

leave out terms below ``2e-19``, ``2e-19`` and ``1e-20`` at ``tau**2 = 1/4`` (relative ``< 2e-18``),
and need ``tau**2`` only (right at ``w = 0`` and where ``tau**2`` underflows). ``B`` is
``sin(tau/2)**2/(2 (tau/2)**2)``, exact to rounding at every angle, with the series of
``JACOBIAN_SERIES_MAX_ANGLE_SQ`` (``se3.py``) below 1e-6, as are the ``J_l(w)`` blocks.
"""

COVARIANCE_TOL: float = 1e-9
"""Default ``cov_tol``: a covariance ``S`` must be symmetric,
``max |S - S^T| <= cov_tol max |S|``, and positive semidefinite, smallest eigenvalue
``>= -cov_tol max |eigenvalue|``.

Covariances computed in float64 (``A S A^T``, sums, sample covariances) are symmetric and
semidefinite to a few eps times their size (a singular one, with no noise in some direction,
has eigenvalues of rounding size, either sign); 1e-9 leaves room for that and for values stored
with ten digits, and refuses a matrix that is not a covariance (a sign error, a transposed
block, a negative variance).
"""

_SERIES_C = (
    1.0 / 6.0,
    -1.0 / 120.0,
    1.0 / 5040.0,
    -1.0 / 362880.0,
    1.0 / 39916800.0,
    -1.0 / 6227020800.0,
    1.0 / 1307674368000.0,
)
"""``C = (tau - sin tau)/tau**3``: ``(-1)**k / (2k + 3)!``, ``k = 0 ... 6``."""

_SERIES_E = (
    -1.0 / 12.0,
    1.0 / 180.0,
    -1.0 / 6720.0,
    1.0 / 453600.0,
    -1.0 / 47900160.0,
    1.0 / 7264857600.0,
    -1.0 / 1494484992000.0,
)
"""``E = (tau sin tau - 2 (1 - cos tau))/tau**4``: ``(-1)**m (2 - 2m) / (2m)!``, ``m = 2 ... 8``."""

_SERIES_F = (
    -1.0 / 60.0,
    1.0 / 1260.0,
    -1.0 / 60480.0,
    1.0 / 4989600.0,
    -1.0 / 622702080.0,
    1.0 / 108972864000.0,
    -1.0 / 25406244864000.0,
)
"""``F = -(2 tau - 3 sin tau + tau cos tau)/tau**5``: ``-(-1)**k (2k - 2)/(2k + 1)!``,
``k = 2 ... 8``."""

_RESCALE_ABOVE: float = 2.0**1020
"""``Q`` is computed from ``v / 8`` (then times 8, both exact) where ``max |v_i|`` is above this:
every intermediate of ``Q`` is below ``6 max |v_i|`` (``|B|, |k|, |e|, |f| <= 1``, ``|a| = 1``), so
none overflows; an entry of ``Q`` itself is infinite only where the exact one is not
representable."""

_BLOCK: int = 8192
"""Batches are processed in blocks of this many elements (temporaries in the CPU cache); every
operation is element-wise, so the results do not depend on it."""

_CYCLIC = ((0, 1, 2), (1, 2, 0), (2, 0, 1))


def _horner(t2: FloatArray, coefficients: tuple[float, ...]) -> FloatArray:
    """``sum_k coefficients[k] t2**k``."""
    out = np.full_like(t2, coefficients[-1])
    for c in coefficients[-2::-1]:
        out *= t2
        out += c
    return out


def _coefficients(w: FloatArray, inverse: bool) -> tuple[FloatArray, ...]:
    """``(a, beta, gamma, B, k, e, f, f_diag)`` for rotation vectors as rows ``w`` ``(3, n)``:

    ``J_l(w) = I + beta [a]x + gamma [a]x**2`` (``J_l(w)**-1`` if ``inverse``) and
    ``Q = B V + k (v a^T + a v^T - 2 (a . v) I) + (a . v) (e [a]x + f [a]x**2)``,
    ``f [a]x**2 = f a a^T - f_diag I``.

    ``a = w/tau`` (``a = w``, ``f_diag = f tau**2`` and the coefficients of ``W`` where
    ``tau**2 < JACOBIAN_SERIES_MAX_ANGLE_SQ``); ``beta, gamma`` are those of
    ``solutions.se3._coefficients``, computed by the same operations (the same bits).
    """
    x, y, z = w
    t2, tau = _angles(w)
    h = 0.5 * tau
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sin(h)
        sinc = np.cos(h)  # sin(tau)/tau = sin(h) cos(h)/h
        sinc *= s
        sinc /= h
        g = np.subtract(1.0, sinc)  # 1 - sin(tau)/tau: se3's gamma of J_l
        b = np.multiply(s, s, out=s)  # (1 - cos tau)/tau = sin(h)**2/h: se3's beta of J_l
        b /= h
        B = np.divide(b, tau)
        k = np.divide(g, tau)
        e = np.divide(b, h)
        np.subtract(sinc, e, out=e)
        f = np.multiply(-3.0, k)
        f += b
        if inverse:
            beta = np.negative(h)
            gamma = np.tan(h)
            np.divide(h, gamma, out=gamma)
            np.subtract(1.0, gamma, out=gamma)
        else:
            beta, gamma = b, g
    small = t2 < JACOBIAN_SERIES_MAX_ANGLE_SQ
    if small.any():
        s2 = t2[small]
        if inverse:
            beta[small] = -0.5
            gamma[small] = 1.0 / 12.0 + s2 * (1.0 / 720.0 + s2 * (1.0 / 30240.0))
        else:
            beta[small] = 0.5 - s2 * (1.0 / 24.0 - s2 * (1.0 / 720.0))
            gamma[small] = 1.0 / 6.0 - s2 * (1.0 / 120.0 - s2 * (1.0 / 5040.0))
        B[small] = 0.5 - s2 * (1.0 / 24.0 - s2 * (1.0 / 720.0))
        tau[small] = 1.0
    series = t2 < Q_SERIES_MAX_ANGLE_SQ
    if series.any():
        s2 = t2[series]
        scale = tau[series]  # tau, or 1 where a = w
        k[series] = _horner(s2, _SERIES_C) * scale
        scale2 = scale * scale
        e[series] = _horner(s2, _SERIES_E) * scale2
        f[series] = _horner(s2, _SERIES_F) * (scale2 * scale)
    # [a]x**2 = a a^T - |a|**2 I: |a|**2 = 1, or tau**2 where a = w
    f_diag = f
    if small.any():
        f_diag = f.copy()
        f_diag[small] *= t2[small]
    return w / tau, beta, gamma, B, k, e, f, f_diag


def _q_entries(
    a: FloatArray,
    v: FloatArray,
    B: FloatArray,
    k: FloatArray,
    e: FloatArray,
    f: FloatArray,
    f_diag: FloatArray,
    sign: float,
    out: FloatArray,
) -> None:
    """``out[i, j] = Q_ij`` (``Q(v, w)``, or ``Q(-v, -w)`` with ``sign = -1``): the symmetric
    part ``q_i a_j + a_i q_j - (2 k + f_diag) p delta_ij`` with ``p = a . v`` and
    ``q = k v + (p f/2) a`` (``= k (v_i a_j + a_i v_j) + p f a_i a_j - ...``), plus
    ``sign [B v + p e a]x``. ``a, v`` rows ``(3, n)``, ``out`` ``(3, 3, n)``."""
    p = a[0] * v[0]
    p += a[1] * v[1]
    p += a[2] * v[2]
    half_pf = 0.5 * p
    half_pf *= f
    q = np.multiply(k, v)
    q += half_pf * a
    pe = np.multiply(p, e, out=half_pf)
    u = np.multiply(B, v)
    u += pe * a
    d = 2.0 * k
    d += f_diag
    d *= p
    for i in range(3):
        t = np.multiply(q[i], a[i], out=out[i, i])
        t += t
        t -= d
    low, high = (np.subtract, np.add) if sign > 0 else (np.add, np.subtract)
    for i, j, m in _CYCLIC:
        sym = np.multiply(q[i], a[j], out=d)
        sym += a[i] * q[j]
        low(sym, u[m], out=out[i, j])
        high(sym, u[m], out=out[j, i])


def _so3_entries(a: FloatArray, beta: FloatArray, gamma: FloatArray, out: FloatArray) -> None:
    """``out[i, j]`` (``(3, 3, n)``) set to ``I + beta [a]x + gamma [a]x**2``, entry by entry
    by the operations of ``solutions.se3._matrix`` (the same bits)."""
    s0, s1, s2 = a * a
    for i, (x, y) in enumerate(((s1, s2), (s0, s2), (s0, s1))):
        t = np.add(x, y, out=out[i, i])
        t *= gamma
        np.subtract(1.0, t, out=t)
    for i, j, m in _CYCLIC:
        sym = gamma * (a[i] * a[j])
        skew = beta * a[m]
        np.subtract(sym, skew, out=out[i, j])
        np.add(sym, skew, out=out[j, i])


def _product(A: FloatArray, B: FloatArray, out: FloatArray) -> None:
    """``out[i, j] = sum_k A[i, k] B[k, j]`` for ``(3, 3, n)`` stacks of 3x3 matrices."""
    for i in range(3):
        for j in range(3):
            t = np.multiply(A[i, 0], B[0, j], out=out[i, j])
            t += A[i, 1] * B[1, j]
            t += A[i, 2] * B[2, j]


def _rows(x: FloatArray) -> FloatArray:
    """The ``(n, 3)`` array ``x`` as contiguous rows ``(3, n)``."""
    return np.ascontiguousarray(x.T)


def _jacobian_se3(xi: ArrayLike, right: bool, inverse: bool) -> FloatArray:
    """``J_l(xi)``, ``J_r(xi) = J_l(-xi)`` or their inverses, shape ``(..., 6, 6)``.

    Per block the 36 entries are computed as contiguous rows of a ``(6, 6, n)`` workspace (the
    lower-left block stays zero), then written into the output by one transposing copy.
    """
    flat, batch = _vectors(xi, "xi", 6)
    n = flat.shape[0]
    out = np.empty((n, 36))
    sign = -1.0 if right else 1.0
    stage = np.zeros((6, 6, min(n, _BLOCK)))
    scratch = np.empty((2, 3, 3, min(n, _BLOCK))) if inverse else None
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        m = stop - start
        rows = stage[:, :, :m]
        a, beta, gamma, B, k, e, f, fd = _coefficients(_rows(flat[start:stop, 3:]), inverse)
        v = _rows(flat[start:stop, :3])
        huge = np.abs(v).max(axis=0, initial=0.0) > _RESCALE_ABOVE
        if huge.any():
            v = np.where(huge, 0.125 * v, v)
        if right:
            np.negative(beta, out=beta)
        _so3_entries(a, beta, gamma, rows[:3, :3])
        rows[3:, 3:] = rows[:3, :3]
        if inverse:
            Q, X = scratch[0, :, :, :m], scratch[1, :, :, :m]
            _q_entries(a, v, B, k, e, f, fd, sign, Q)
            _product(Q, rows[3:, 3:], X)
            _product(rows[3:, 3:], X, rows[:3, 3:])
            np.negative(rows[:3, 3:], out=rows[:3, 3:])
        else:
            _q_entries(a, v, B, k, e, f, fd, sign, rows[:3, 3:])
        if huge.any():
            rows[:3, 3:, huge] *= 8.0
        out[start:stop] = rows.reshape(36, m).T
    return out.reshape(batch + (6, 6))


def left_jacobian_se3(xi: ArrayLike) -> FloatArray:
    """``J_l(xi) = sum_n ad_xi**n/(n + 1)! = [[J_l(w), Q(v, w)], [0, J_l(w)]]``, twists ``(v, w)``.

    ``Q = B V + C (v w^T + w v^T - 2 (w . v) I) + (w . v) (E W + F W**2)`` with
    ``B = (1 - cos tau)/tau**2``, ``C = (tau - sin tau)/tau**3``,
    ``E = (tau sin tau - 2 (1 - cos tau))/tau**4``,
    ``F = -(2 tau - 3 sin tau + tau cos tau)/tau**5`` (series of ``C, E, F`` below
    ``Q_SERIES_MAX_ANGLE_SQ``; ``J_l(w)`` is ``left_jacobian_so3``, the same bits).
    ``hat(J_l(xi) delta) = d/dt exp(hat(xi + t delta)) exp(-hat(xi))``;
    ``exp(hat(xi + delta)) = exp(hat(J_l(xi) delta)) exp(hat(xi))`` to first order.
    Any finite ``xi``. Shape ``(..., 6) -> (..., 6, 6)``.
    """
    return _jacobian_se3(xi, right=False, inverse=False)


def right_jacobian_se3(xi: ArrayLike) -> FloatArray:
    """``J_r(xi) = J_l(-xi) = [[J_r(w), Q(-v, -w)], [0, J_r(w)]]``.

    ``J_l(xi) = Ad_{exp xi} J_r(xi)``. ``Q(-v, -w)`` is ``Q(v, w)`` with its skew part
    ``[B v + (w . v) E w]x`` negated.
    ``hat(J_r(xi) delta) = exp(-hat(xi)) d/dt exp(hat(xi + t delta))``: the body velocity of
    ``exp(hat(xi(t)))`` is ``J_r(xi) dxi/dt``. Shape ``(..., 6) -> (..., 6, 6)``.
    """
    return _jacobian_se3(xi, right=True, inverse=False)


def left_jacobian_se3_inv(xi: ArrayLike) -> FloatArray:
    """``J_l(xi)**-1 = [[J_l(w)**-1, -J_l(w)**-1 Q J_l(w)**-1], [0, J_l(w)**-1]]``.

    ``J_l(w)**-1`` is ``left_jacobian_so3_inv`` (the same bits); singular at ``tau = 2 pi k``,
    ``k >= 1``, where the entries grow like ``1/(tau - 2 pi k)**2``.
    ``log(exp(hat(d)) exp(hat(xi))) = xi + J_l(xi)**-1 d + O(|d|**2)`` for ``tau < pi``.
    Shape ``(..., 6) -> (..., 6, 6)``.
    """
    return _jacobian_se3(xi, right=False, inverse=True)


def right_jacobian_se3_inv(xi: ArrayLike) -> FloatArray:
    """``J_r(xi)**-1 = J_l(-xi)**-1``, in the block form of ``left_jacobian_se3_inv``.

    ``log(exp(hat(xi)) exp(hat(d))) = xi + J_r(xi)**-1 d + O(|d|**2)`` for ``tau < pi``:
    ``minus_se3(plus_se3(T, d), I)`` moves by ``J_r**-1 d`` in the twist of ``T``.
    Shape ``(..., 6) -> (..., 6, 6)``.
    """
    return _jacobian_se3(xi, right=True, inverse=True)


# ----------------------------------------------------------------------------------------------
# Plus, minus, interpolation
# ----------------------------------------------------------------------------------------------


def _broadcast(shapes: dict[str, tuple[int, ...]]) -> tuple[int, ...]:
    """The broadcast of the batch shapes, or a ValueError naming them all."""
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        listed = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
        raise ValueError(f"the batch shapes must broadcast together; got {listed}") from None


def _rotations(R: ArrayLike, name: str, tol: float) -> FloatArray:
    """``R`` as a finite float64 ``(..., 3, 3)`` array of rotations, or a ValueError."""
    R = _as_real_array(R, name, (3, 3))
    if not np.isfinite(R).all():
        _raise_non_finite(R, name, 2)
    _check_rotation(R.reshape(-1, 3, 3), name, R.shape[:-2], tol)
    return R


def _transforms(T: ArrayLike, name: str, tol: float) -> FloatArray:
    """``T`` as a float64 ``(..., 4, 4)`` array of rigid transforms, or a ValueError."""
    T = _as_real_array(T, name, (4, 4))
    _check_homogeneous(T, name, 1.0, BOTTOM_ROW_TOL)
    _check_rotation(
        T.reshape(-1, 4, 4)[:, :3, :3], f"the rotation block {name}[..., :3, :3]", T.shape[:-2], tol
    )
    return T


def _inverse(T: FloatArray) -> FloatArray:
    """``[[R^T, -R^T p], [0, 1]]`` of transforms ``(..., 4, 4)`` (bottom row exact)."""
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros(T.shape)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3:])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def _relative(T1: FloatArray, T0: FloatArray) -> FloatArray:
    """``T0^-1 T1 = [[R0^T R1, R0^T (p1 - p0)], [0, 1]]`` (bottom row exact)."""
    R0t = np.swapaxes(T0[..., :3, :3], -1, -2)
    batch = np.broadcast_shapes(T1.shape[:-2], T0.shape[:-2])
    out = np.zeros(batch + (4, 4))
    out[..., :3, :3] = R0t @ T1[..., :3, :3]
    out[..., :3, 3] = (R0t @ (T1[..., :3, 3:] - T0[..., :3, 3:]))[..., 0]
    out[..., 3, 3] = 1.0
    return out


def plus_so3(R: ArrayLike, w: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """``R (+) w = R exp_so3(w)``: ``w`` a rotation vector in the body frame (right).

    ``R`` ``(..., 3, 3)`` a rotation (``max |R^T R - I| <= tol``, ``det > 0``), ``w`` ``(..., 3)``
    any finite vector; batch shapes broadcast. Shape ``(..., 3, 3)``.
    """
    R = _rotations(R, "R", tol)
    w = _as_real_array(w, "w", (3,))
    _broadcast({"R": R.shape[:-2], "w": w.shape[:-1]})
    return R @ exp_so3(w)


def minus_so3(R1: ArrayLike, R0: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """``R1 (-) R0 = log_so3(R0^T R1)``, the body-frame rotation vector from ``R0`` to ``R1``.

    ``R0 (+) (R1 (-) R0) = R1``; the angle is in ``[0, pi]`` (at ``pi`` the sign rule of
    ``log_so3``). Both must be rotations (``tol`` each; the product is accepted up to
    ``3 tol``). Batch shapes broadcast. Shape ``(..., 3, 3) -> (..., 3)``.
    """
    R1 = _rotations(R1, "R1", tol)
    R0 = _rotations(R0, "R0", tol)
    _broadcast({"R1": R1.shape[:-2], "R0": R0.shape[:-2]})
    return log_so3(np.swapaxes(R0, -1, -2) @ R1, tol=3.0 * tol)


def plus_se3(T: ArrayLike, xi: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """``T (+) xi = T exp_se3(xi)``: the twist ``xi = (v, w)`` in the body frame (right).

    ``T`` ``(..., 4, 4)`` a rigid transform (bottom row within ``BOTTOM_ROW_TOL``, rotation block
    within ``tol``), ``xi`` ``(..., 6)`` any finite twist; batch shapes broadcast. The bottom row
    of the result is that of ``T`` (exact if ``T``'s is). Shape ``(..., 4, 4)``.
    """
    T = _transforms(T, "T", tol)
    xi = _as_real_array(xi, "xi", (6,))
    _broadcast({"T": T.shape[:-2], "xi": xi.shape[:-1]})
    return T @ exp_se3(xi)


def minus_se3(T1: ArrayLike, T0: ArrayLike, *, tol: float = ORTHOGONALITY_TOL) -> FloatArray:
    """``T1 (-) T0 = log_se3(T0^-1 T1)``, the body-frame twist from ``T0`` to ``T1``.

    ``T0^-1 T1 = [[R0^T R1, R0^T (p1 - p0)], [0, 1]]``; ``T0 (+) (T1 (-) T0) = T1``; the angle is
    in ``[0, pi]`` (at ``pi`` either twist, as ``log_se3``). Both must be transforms (rotation
    blocks within ``tol`` each; the product is accepted up to ``3 tol``). Batch shapes
    broadcast. Shape ``(..., 4, 4) -> (..., 6)``.
    """
    T1 = _transforms(T1, "T1", tol)
    T0 = _transforms(T0, "T0", tol)
    _broadcast({"T1": T1.shape[:-2], "T0": T0.shape[:-2]})
    return log_se3(_relative(T1, T0), tol=3.0 * tol)


def interpolate_se3(
    T0: ArrayLike, T1: ArrayLike, s: ArrayLike, *, tol: float = ORTHOGONALITY_TOL
) -> FloatArray:
    """The geodesic (screw motion) from ``T0`` to ``T1``: ``T0 exp_se3(s log_se3(T0^-1 T1))``.

    ``s = 0`` gives ``T0``, ``s = 1`` gives ``T1`` (to rounding), ``s = 1/2`` the midpoint
    ``M`` with ``M^-1 T1 = T0^-1 M``; ``s`` outside ``[0, 1]`` extrapolates along the same screw.
    The screw is the one of ``minus_se3`` (angle of ``T0^-1 T1`` at most ``pi``; at ``pi``
    either one). ``s``: a real scalar or array (finite) broadcast against the batch shapes of
    ``T0`` and ``T1``. Shape ``(..., 4, 4)``, the broadcast batch.
    """
    T0 = _transforms(T0, "T0", tol)
    T1 = _transforms(T1, "T1", tol)
    s_arr = np.asarray(s)
    if s_arr.dtype.kind not in "fiub":
        raise ValueError(f"s must be real numbers, got dtype {s_arr.dtype}")
    s_arr = s_arr.astype(np.float64, copy=False)
    if not np.isfinite(s_arr).all():
        raise ValueError("s must be finite; found NaN or infinity")
    batch = _broadcast({"T0": T0.shape[:-2], "T1": T1.shape[:-2], "s": s_arr.shape})
    xi = log_se3(_relative(T1, T0), tol=3.0 * tol)
    step = np.broadcast_to(xi, batch + (6,)) * s_arr[..., None]
    return T0 @ exp_se3(step)


# ----------------------------------------------------------------------------------------------
# Covariance of right perturbations
# ----------------------------------------------------------------------------------------------


def _covariances(S: ArrayLike, name: str, cov_tol: float) -> FloatArray:
    """``S`` as ``(..., 6, 6)`` symmetric positive semidefinite float64 matrices, or ValueError."""
    S = _as_real_array(S, name, (6, 6))
    if not np.isfinite(S).all():
        _raise_non_finite(S, name, 2)
    batch = S.shape[:-2]
    flat = S.reshape(-1, 6, 6)
    size = np.abs(flat).max(axis=(-2, -1), initial=0.0)
    asym = np.abs(flat - np.swapaxes(flat, -1, -2)).max(axis=(-2, -1), initial=0.0)
    bad = asym > cov_tol * size
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"{name} must be a covariance: symmetric (max |S - S^T| <= cov_tol={cov_tol:g} "
            f"times max |S|); got max |S - S^T| = {asym[first]:.3g}, max |S| = "
            f"{size[first]:.3g}" + _at(first, batch)
        )
    eig = np.linalg.eigvalsh(0.5 * (flat + np.swapaxes(flat, -1, -2)))
    scale = np.abs(eig).max(axis=-1, initial=0.0)
    bad = eig[:, 0] < -cov_tol * scale
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(
            f"{name} must be a covariance: positive semidefinite (smallest eigenvalue >= "
            f"-cov_tol={cov_tol:g} times the largest |eigenvalue|); got smallest eigenvalue "
            f"{eig[first, 0]:.3g}, largest |eigenvalue| {scale[first]:.3g}" + _at(first, batch)
        )
    return S


def _congruence(A: FloatArray, S: FloatArray) -> FloatArray:
    """``A S A^T``, made exactly symmetric (the mean of it and its transpose)."""
    M = A @ S @ np.swapaxes(A, -1, -2)
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def compose_covariance_se3(
    T1: ArrayLike,
    S1: ArrayLike,
    T2: ArrayLike,
    S2: ArrayLike,
    *,
    tol: float = ORTHOGONALITY_TOL,
    cov_tol: float = COVARIANCE_TOL,
) -> tuple[FloatArray, FloatArray]:
    """Mean and first-order covariance of ``T1 T2`` for independent right perturbations.

    With ``T1 = T1_bar exp(hat(e1))``, ``T2 = T2_bar exp(hat(e2))``, ``e1 ~ N(0, S1)``,
    ``e2 ~ N(0, S2)`` independent: ``T1 T2 = T1_bar T2_bar exp(hat(Ad_{T2_bar^-1} e1))
    exp(hat(e2))`` (``T^-1 exp(hat(e)) T = exp(hat(Ad_{T^-1} e))``), so to first order
    ``e = Ad_{T2^-1} e1 + e2`` and ``S = Ad_{T2^-1} S1 Ad_{T2^-1}^T + S2`` (exact when both
    ``e1`` and ``e2`` are pure translations). Returns ``(T1 @ T2, S)``, ``S`` exactly symmetric.
    ``T1, T2`` ``(..., 4, 4)`` transforms (as ``plus_se3``), ``S1, S2`` ``(..., 6, 6)`` covariances
    in the ``(v, w)`` order (symmetric, positive semidefinite, within ``cov_tol``); batch shapes
    broadcast.
    """
    T1 = _transforms(T1, "T1", tol)
    T2 = _transforms(T2, "T2", tol)
    S1 = _covariances(S1, "S1", cov_tol)
    S2 = _covariances(S2, "S2", cov_tol)
    _broadcast({"T1": T1.shape[:-2], "S1": S1.shape[:-2], "T2": T2.shape[:-2], "S2": S2.shape[:-2]})
    A = adjoint_se3(_inverse(T2), tol=3.0 * tol)
    S = _congruence(A, S1) + S2
    return T1 @ T2, S


def inverse_covariance_se3(
    T: ArrayLike,
    S: ArrayLike,
    *,
    tol: float = ORTHOGONALITY_TOL,
    cov_tol: float = COVARIANCE_TOL,
) -> tuple[FloatArray, FloatArray]:
    """Mean and first-order covariance of ``T^-1`` for a right perturbation of ``T``.

    ``(T_bar exp(hat(e)))^-1 = exp(-hat(e)) T_bar^-1 = T_bar^-1 exp(hat(-Ad_{T_bar} e))``, so
    ``S_inv = Ad_T S Ad_T^T`` (exact: the map ``e -> -Ad_T e`` is linear). Returns
    ``(T^-1, S_inv)`` with ``T^-1 = [[R^T, -R^T p], [0, 1]]`` (bottom row exact) and ``S_inv``
    exactly symmetric. ``T`` ``(..., 4, 4)`` a transform, ``S`` ``(..., 6, 6)`` a covariance in the
    ``(v, w)`` order; batch shapes broadcast.
    """
    T = _transforms(T, "T", tol)
    S = _covariances(S, "S", cov_tol)
    _broadcast({"T": T.shape[:-2], "S": S.shape[:-2]})
    return _inverse(T), _congruence(adjoint_se3(T, tol=tol), S)
