"""Input generators of the graded tests of se3-exp-log (named by ``catalogue.toml``).

Each generator takes a NumPy random generator (seeded by the catalogue entry) and the entry's
``params``, and returns the inputs of one graded cell as a float array, one input per row.
Transforms are made with the reference module ``solutions`` (instructor side only).
``other_twist_at_pi`` is the catalogue's ``alternative`` of the tests at tau = pi: the second
twist accepted there.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from solutions import exp_se2, exp_se3, hat_se2, hat_se3

# Below this distance from pi an expected rotation angle counts as pi (the half turns below are
# exact: 2 omega omega^T - I, whose logarithm has angle pi up to rounding).
AT_PI = 1e-9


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


def translations(
    rng: np.random.Generator, axes: np.ndarray, kind: str, sizes: list[float]
) -> np.ndarray:
    """One translation per axis, of the sizes in turn: ``generic`` (random direction, with a
    part along the axis and a part across it), ``perpendicular`` to the axis or ``along`` it
    (either way)."""
    out = []
    for i, omega in enumerate(axes):
        size = sizes[i % len(sizes)]
        if kind == "along":
            direction = omega * rng.choice([-1.0, 1.0])
        else:
            while True:
                direction = unit_vectors(rng, 1)[0]
                if kind == "perpendicular":
                    direction = direction - (direction @ omega) * omega
                elif abs(direction @ omega) < 0.2:
                    continue  # generic: keep a part along the axis too
                if np.linalg.norm(direction) > 0.3:
                    break
            direction = direction / np.linalg.norm(direction)
        out.append(size * direction)
    return np.array(out)


def given(rng: np.random.Generator, values: list) -> np.ndarray:
    """The listed inputs, as they are."""
    return np.asarray(values, dtype=float)


def scaled_vectors(
    rng: np.random.Generator, count: int, scales: list[float], size: int
) -> np.ndarray:
    """Normal random vectors of ``size`` entries, each scaled by one of ``scales``."""
    return rng.normal(size=(count, size)) * rng.choice(scales, size=(count, 1))


def twists(
    rng: np.random.Generator, translation: str = "generic", sizes=(1.0,), **angles
) -> np.ndarray:
    """Twists (v, w): random axes times the angles (see angles_of), translations of the kind
    and sizes given (see translations)."""
    tau = angles_of(rng, **angles)
    axes = unit_vectors(rng, len(tau))
    return np.hstack([translations(rng, axes, translation, list(sizes)), axes * tau[:, None]])


def transforms(rng: np.random.Generator, via: str = "exp_se3", **params) -> np.ndarray:
    """exp_se3 of twists (see twists), or with ``via = "expm"`` scipy.linalg.expm of their
    matrices, whose bottom row is (0, 0, 0, 1) only up to rounding (off by about 1e-16 in
    about half of them), as in transforms computed outside the course's code."""
    xi = twists(rng, **params)
    if via == "expm":
        return np.array([expm(hat_se3(x)) for x in xi])
    if via != "exp_se3":
        raise ValueError(f"via must be 'exp_se3' or 'expm', got {via!r}")
    return exp_se3(xi)


def half_turn_transforms(
    rng: np.random.Generator, axes: list, random_axes: int, sizes: list[float]
) -> np.ndarray:
    """Transforms whose rotation is by exactly pi, 2 omega omega^T - I, about the listed axes
    and random ones, with generic translations of the sizes in turn."""
    listed = [np.asarray(a, dtype=float) / np.linalg.norm(a) for a in axes]
    omegas = np.array([*listed, *unit_vectors(rng, random_axes)])
    out = np.tile(np.eye(4), (len(omegas), 1, 1))
    out[:, :3, :3] = 2.0 * omegas[:, :, None] * omegas[:, None, :] - np.eye(3)
    out[:, :3, 3] = translations(rng, omegas, "generic", sizes)
    return out


def other_twist_at_pi(transform: np.ndarray, xi: np.ndarray) -> np.ndarray | None:
    """At tau = pi the second twist of a transform besides xi = (v, w): (v + w x p, -w), with p
    the translation (not (-v, -w), unless v is perpendicular to w); None at other angles."""
    v, w = xi[:3], xi[3:]
    if abs(np.linalg.norm(w) - np.pi) > AT_PI:
        return None
    return np.concatenate([v + np.cross(w, transform[:3, 3]), -w])


def twist_matrices(
    rng: np.random.Generator, count: int, scales: list[float], noise: float = 0.0
) -> np.ndarray:
    """hat_se3 of random twists, with normal noise of size ``noise`` on the rotation block."""
    xi = rng.normal(size=(count, 6)) * rng.choice(scales, size=(count, 1))
    out = hat_se3(xi)
    out[:, :3, :3] += noise * rng.normal(size=(count, 3, 3))
    return out


# -- SE(2) --------------------------------------------------------------------------------------


def planar_twists(
    rng: np.random.Generator, thetas=None, uniform=None, sizes=(1.0,), both_signs: bool = True
) -> np.ndarray:
    """Planar twists (v_x, v_y, theta): the angles listed or ``uniform = [low, high, count]``
    in size, each of a random sign when ``both_signs``, and random translations of the sizes
    in turn."""
    theta = angles_of(rng, angles=thetas, uniform=uniform)
    if both_signs:
        theta = theta * rng.choice([-1.0, 1.0], size=len(theta))
    phi = rng.uniform(0.0, 2.0 * np.pi, size=len(theta))
    size = np.array([sizes[i % len(sizes)] for i in range(len(theta))])
    return np.column_stack([size * np.cos(phi), size * np.sin(phi), theta])


def planar_transforms(rng: np.random.Generator, **params) -> np.ndarray:
    """exp_se2 of planar twists (see planar_twists)."""
    return exp_se2(planar_twists(rng, **params))


def planar_half_turns(rng: np.random.Generator, sizes: list[float]) -> np.ndarray:
    """Planar transforms rotating by exactly pi: R = [[-1, a], [b, -1]] with the off-diagonal
    zeros (a, b) of each pair of signs in turn, b = -0.0 in half of them (where atan2 of b
    gives -pi), translations random of the sizes in turn."""
    zeros = [(0.0, -0.0), (-0.0, 0.0), (0.0, 0.0), (-0.0, -0.0)]
    out = []
    for i, size in enumerate(sizes):
        a, b = zeros[i % len(zeros)]
        phi = rng.uniform(0.0, 2.0 * np.pi)
        p = size * np.array([np.cos(phi), np.sin(phi)])
        out.append([[-1.0, a, p[0]], [b, -1.0, p[1]], [0.0, 0.0, 1.0]])
    return np.array(out)


def planar_twist_matrices(rng: np.random.Generator, count: int, scales: list[float]) -> np.ndarray:
    """hat_se2 of random planar twists."""
    return hat_se2(rng.normal(size=(count, 3)) * rng.choice(scales, size=(count, 1)))
