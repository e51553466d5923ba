"""Input generators and known wrong answers of the graded tests of se3-jacobians (named by
``catalogue.toml``; instructor side only).

Each generator takes a NumPy random generator (seeded by the catalogue entry) and the entry's
``params``, and returns the inputs of one graded cell as a float array, one input per row. The
functions of several arguments (``arguments`` in the catalogue) get one row per call: their
arguments raveled and concatenated, e.g. ``T`` (16 numbers) then ``xi`` (6) for ``plus_se3``.
Transforms are made with the reference module ``solutions``.

The functions under "Known wrong answers" are the catalogue's ``[[wrong_answer]]`` values:
called with the arguments of the graded function, each returns what a known mix-up of
conventions returns (e.g. the left Jacobian where the right one is asked for), so that the
feedback can name it.
"""

from __future__ import annotations

import numpy as np

from solutions import (
    adjoint_se3,
    exp_se3,
    exp_so3,
    left_jacobian_se3,
    left_jacobian_se3_inv,
    left_jacobian_so3,
    left_jacobian_so3_inv,
    log_se3,
    log_so3,
    minus_se3,
    right_jacobian_se3,
    right_jacobian_so3_inv,
)


def unit_vectors(rng: np.random.Generator, count: int) -> np.ndarray:
    """Random unit vectors, none close to a coordinate axis (all entries >= 0.15 in size)."""
    out = []
    while len(out) < count:
        v = rng.normal(size=3)
        v /= np.linalg.norm(v)
        if np.min(np.abs(v)) >= 0.15:
            out.append(v)
    return np.array(out)


def angles_of(rng: np.random.Generator, angles=None, uniform=None, pi_plus=None) -> np.ndarray:
    """Angles: listed, ``uniform = [low, high, count]``, or pi plus the listed offsets."""
    if angles is not None:
        return np.asarray(angles, dtype=float)
    if uniform is not None:
        low, high, count = uniform
        return rng.uniform(low, high, size=int(count))
    return np.pi + np.asarray(pi_plus, dtype=float)


def rotation_vectors(rng: np.random.Generator, **angles) -> np.ndarray:
    """Rotation vectors w = omega tau: random axes times the angles (see angles_of)."""
    tau = angles_of(rng, **angles)
    return unit_vectors(rng, len(tau)) * tau[:, None]


def twists(rng: np.random.Generator, sizes=(1.0,), **angles) -> np.ndarray:
    """Twists (v, w): random axes times the angles (see angles_of), and translations v of the
    sizes in turn, in random directions with a part along the axis and a part across it (so
    that w . v != 0 and the (w . v) terms of Q count)."""
    tau = angles_of(rng, **angles)
    axes = unit_vectors(rng, len(tau))
    v = []
    for i, omega in enumerate(axes):
        while True:
            direction = unit_vectors(rng, 1)[0]
            if 0.2 < abs(direction @ omega) < 0.9:
                break
        v.append(sizes[i % len(sizes)] * direction)
    return np.hstack([np.array(v), axes * tau[:, None]])


def poses(rng: np.random.Generator, count: int, sizes=(1.0,), angles=(0.3, 3.0)) -> np.ndarray:
    """Generic transforms: exp_se3 of twists with angles uniform in ``angles`` and translations
    of the sizes in turn (none near the identity: every rotation is by 0.3 rad or more)."""
    return exp_se3(twists(rng, sizes=sizes, uniform=[angles[0], angles[1], count]))


def _rows(*arrays: np.ndarray) -> np.ndarray:
    """The arguments of each call raveled and concatenated: one row per call."""
    count = len(arrays[0])
    return np.hstack([np.asarray(a, dtype=float).reshape(count, -1) for a in arrays])


def plus_inputs(rng: np.random.Generator, pose_sizes=(1.0,), sizes=(1.0,), **angles) -> np.ndarray:
    """Rows (T, xi): a generic transform T and a twist xi (see twists)."""
    xi = twists(rng, sizes=sizes, **angles)
    return _rows(poses(rng, len(xi), pose_sizes), xi)


def minus_inputs(rng: np.random.Generator, pose_sizes=(1.0,), sizes=(1.0,), **angles) -> np.ndarray:
    """Rows (T1, T0): a generic transform T0 and T1 = T0 exp(xi) for twists xi (see twists);
    where xi = 0, T1 is T0 itself (bit for bit)."""
    xi = twists(rng, sizes=sizes, **angles)
    T0 = poses(rng, len(xi), pose_sizes)
    T1 = T0 @ exp_se3(xi)
    zero = ~np.any(xi, axis=1)
    T1[zero] = T0[zero]
    return _rows(T1, T0)


def interpolate_inputs(
    rng: np.random.Generator, s: list[float], pose_sizes=(1.0,), sizes=(1.0,), **angles
) -> np.ndarray:
    """Rows (T0, T1, s): T1 = T0 exp(xi) as in minus_inputs (in the order of interpolate_se3's
    arguments) and the parameters ``s`` in turn."""
    rows = minus_inputs(rng, pose_sizes, sizes, **angles)
    T1, T0 = rows[:, :16], rows[:, 16:]
    s_values = np.array([s[i % len(s)] for i in range(len(rows))], dtype=float)
    return _rows(T0, T1, s_values)


def covariances(rng: np.random.Generator, count: int, scales=(1.0,)) -> np.ndarray:
    """Random covariances (6, 6): A A^T / 6 with A normal, times the scales in turn (positive
    definite, exactly symmetric)."""
    A = rng.normal(size=(count, 6, 6))
    S = A @ np.swapaxes(A, 1, 2) / 6.0
    S = 0.5 * (S + np.swapaxes(S, 1, 2))
    return S * np.array([scales[i % len(scales)] for i in range(count)])[:, None, None]


def covariance_inputs(
    rng: np.random.Generator,
    count: int,
    pose_sizes=(1.0,),
    angles=(0.3, 3.0),
    scales=(1.0,),
) -> np.ndarray:
    """Rows (T1, S1, T2, S2): two generic transforms (T2 with the translation sizes and angles
    given) and two random covariances (see covariances)."""
    T1 = poses(rng, count, (1.0,))
    T2 = poses(rng, count, pose_sizes, angles)
    return _rows(T1, covariances(rng, count, scales), T2, covariances(rng, count, scales))


# -- Known wrong answers (the catalogue's [[wrong_answer]] values) -------------------------------


def _blocks(upper_left: np.ndarray, upper_right: np.ndarray) -> np.ndarray:
    """[[A, B], [0, A]] for 3x3 blocks A and B."""
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = upper_left
    out[:3, 3:] = upper_right
    return out


def _q(xi: np.ndarray) -> np.ndarray:
    """Q(v, w), the upper-right block of J_l(xi)."""
    return left_jacobian_se3(xi)[:3, 3:]


def so3_left_for_right(w: np.ndarray) -> np.ndarray:
    """J_l(w) where J_r(w) = J_l(-w) is asked for."""
    return left_jacobian_so3(w)


def so3_left_inverse_for_right(w: np.ndarray) -> np.ndarray:
    """J_l(w)^-1 where J_r(w)^-1 is asked for (the sign of the [w]x/2 term)."""
    return left_jacobian_so3_inv(w)


def so3_right_not_inverted(w: np.ndarray) -> np.ndarray:
    """J_r(w) itself where its inverse is asked for."""
    return left_jacobian_so3(-np.asarray(w, dtype=float))


def se3_right_for_left(xi: np.ndarray) -> np.ndarray:
    """J_r(xi) where J_l(xi) is asked for."""
    return right_jacobian_se3(xi)


def se3_left_for_right(xi: np.ndarray) -> np.ndarray:
    """J_l(xi) where J_r(xi) is asked for."""
    return left_jacobian_se3(xi)


def se3_left_transposed(xi: np.ndarray) -> np.ndarray:
    """J_l(xi)^T where J_r(xi) is asked for: Q^T in the lower-left block."""
    return left_jacobian_se3(xi).T


def left_q_transposed(xi: np.ndarray) -> np.ndarray:
    """J_l(xi) with its Q block transposed: Q(v, w)^T = Q(-v, -w), the right Jacobian's."""
    xi = np.asarray(xi, dtype=float)
    return _blocks(left_jacobian_so3(xi[3:]), _q(xi).T)


def left_q_missing(xi: np.ndarray) -> np.ndarray:
    """J_l(xi) without its Q block: [[J_l(w), 0], [0, J_l(w)]]."""
    return _blocks(left_jacobian_so3(np.asarray(xi, dtype=float)[3:]), np.zeros((3, 3)))


def right_q_transposed(xi: np.ndarray) -> np.ndarray:
    """J_r(xi) with its Q block transposed: Q(-v, -w)^T = Q(v, w), the left Jacobian's."""
    xi = np.asarray(xi, dtype=float)
    return _blocks(left_jacobian_so3(-xi[3:]), _q(xi))


def right_q_missing(xi: np.ndarray) -> np.ndarray:
    """J_r(xi) without its Q block: [[J_r(w), 0], [0, J_r(w)]]."""
    return _blocks(left_jacobian_so3(-np.asarray(xi, dtype=float)[3:]), np.zeros((3, 3)))


def se3_left_inverse_for_right(xi: np.ndarray) -> np.ndarray:
    """J_l(xi)^-1 where J_r(xi)^-1 is asked for."""
    return left_jacobian_se3_inv(xi)


def right_inverse_q_transposed(xi: np.ndarray) -> np.ndarray:
    """J_r(xi)^-1 made with Q(v, w) (the left Jacobian's, or Q(-v, -w) transposed):
    [[J_r(w)^-1, -J_r(w)^-1 Q(v, w) J_r(w)^-1], [0, J_r(w)^-1]]."""
    xi = np.asarray(xi, dtype=float)
    inverse = right_jacobian_so3_inv(xi[3:])
    return _blocks(inverse, -inverse @ _q(xi) @ inverse)


def right_inverse_q_missing(xi: np.ndarray) -> np.ndarray:
    """J_r(xi)^-1 made without the Q block: [[J_r(w)^-1, 0], [0, J_r(w)^-1]]."""
    return _blocks(right_jacobian_so3_inv(np.asarray(xi, dtype=float)[3:]), np.zeros((3, 3)))


def right_inverse_sign(xi: np.ndarray) -> np.ndarray:
    """J_r(xi)^-1 with the sign of its upper-right block lost: +J_r(w)^-1 Q J_r(w)^-1."""
    xi = np.asarray(xi, dtype=float)
    inverse = right_jacobian_so3_inv(xi[3:])
    return _blocks(inverse, inverse @ _q(-xi) @ inverse)


def plus_on_the_left(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """exp(xi) T, the left plus, where T (+) xi = T exp(xi) is asked for."""
    return exp_se3(xi) @ T


def minus_swapped(T1: np.ndarray, T0: np.ndarray) -> np.ndarray:
    """T0 (-) T1 = log(T1^-1 T0), the arguments swapped."""
    return minus_se3(T0, T1)


def minus_on_the_left(T1: np.ndarray, T0: np.ndarray) -> np.ndarray:
    """log(T1 T0^-1), the twist from T0 to T1 in the fixed frame, where the body-frame one
    log(T0^-1 T1) is asked for."""
    return log_se3(T1 @ np.linalg.inv(T0))


def interpolate_entrywise(T0: np.ndarray, T1: np.ndarray, s: float) -> np.ndarray:
    """(1 - s) T0 + s T1: the matrices blended entry by entry (not a rigid motion)."""
    return (1.0 - s) * T0 + s * T1


def interpolate_decoupled(T0: np.ndarray, T1: np.ndarray, s: float) -> np.ndarray:
    """The decoupled SO(3) x R^3 interpolation: R0 exp(s log(R0^T R1)) and (1 - s) p0 + s p1."""
    out = np.eye(4)
    R0 = T0[:3, :3]
    out[:3, :3] = R0 @ exp_so3(s * log_so3(R0.T @ T1[:3, :3]))
    out[:3, 3] = (1.0 - s) * T0[:3, 3] + s * T1[:3, 3]
    return out


def interpolate_step_on_the_left(T0: np.ndarray, T1: np.ndarray, s: float) -> np.ndarray:
    """exp(s xi) T0 with the body twist xi = log(T0^-1 T1): the step applied on the left."""
    return exp_se3(s * minus_se3(T1, T0)) @ T0


def interpolate_backwards(T0: np.ndarray, T1: np.ndarray, s: float) -> np.ndarray:
    """T0 exp(s log(T1^-1 T0)) = T0 exp(-s xi): the twist of the swapped minus, away from T1."""
    return T0 @ exp_se3(-s * minus_se3(T1, T0))


def covariance_with_ad(T1, S1, T2, S2) -> tuple[np.ndarray, np.ndarray]:
    """(T1 T2, Ad_T2 S1 Ad_T2^T + S2): S1 carried by Ad_T2 instead of Ad_{T2^-1}."""
    A = adjoint_se3(T2)
    return T1 @ T2, A @ S1 @ A.T + S2


def covariance_not_carried(T1, S1, T2, S2) -> tuple[np.ndarray, np.ndarray]:
    """(T1 T2, S1 + S2): S1 added as it is, not carried into the frame of T1 T2."""
    return T1 @ T2, S1 + S2
