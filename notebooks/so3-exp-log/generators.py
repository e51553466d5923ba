"""Input generators of the graded tests of so3-exp-log (named by ``catalogue.toml``).

Each generator takes a NumPy random generator (seeded by the catalogue entry) and the entry's
``params``, and returns the inputs of one graded cell as a float array, one input per row.
Rotations are made with the reference module ``solutions`` (instructor side only).
"""

from __future__ import annotations

import numpy as np

from solutions import exp_so3, hat


def unit_vectors(rng: np.random.Generator, count: int) -> np.ndarray:
    """Random unit vectors, none close to a coordinate axis (all entries >= 0.15 in size)."""
    out = []
    while len(out) < count:
        v = rng.normal(size=3)
        v /= np.linalg.norm(v)
        if np.min(np.abs(v)) >= 0.15:
            out.append(v)
    return np.array(out)


def half_turn(axis) -> np.ndarray:
    """The rotation by pi about an axis, 2 omega omega^T - I (exactly symmetric)."""
    omega = np.asarray(axis, dtype=float)
    omega = omega / np.linalg.norm(omega)
    return 2.0 * np.outer(omega, omega) - np.eye(3)


def angles_of(rng: np.random.Generator, angles=None, uniform=None, pi_plus=None) -> np.ndarray:
    """Angles: listed, ``uniform = [low, high, count]``, or pi plus the listed offsets."""
    if angles is not None:
        return np.asarray(angles, dtype=float)
    if uniform is not None:
        low, high, count = uniform
        return rng.uniform(low, high, size=int(count))
    return np.pi + np.asarray(pi_plus, dtype=float)


def given(rng: np.random.Generator, values: list) -> np.ndarray:
    """The listed inputs, as they are."""
    return np.asarray(values, dtype=float)


def scaled_vectors(rng: np.random.Generator, count: int, scales: list[float]) -> np.ndarray:
    """Normal random vectors, each scaled by one of ``scales`` (picked at random)."""
    return rng.normal(size=(count, 3)) * rng.choice(scales, size=(count, 1))


def skew_matrices(
    rng: np.random.Generator, count: int, scales: list[float], noise: float = 0.0
) -> np.ndarray:
    """hat(w) of random vectors, plus normal noise of size ``noise`` on every entry."""
    vectors = scaled_vectors(rng, count, scales)
    return np.array([hat(w) + noise * rng.normal(size=(3, 3)) for w in vectors])


def rotation_vectors(rng: np.random.Generator, **angles) -> np.ndarray:
    """Random axes times the angles (see angles_of)."""
    tau = angles_of(rng, **angles)
    return unit_vectors(rng, len(tau)) * tau[:, None]


def rotations(rng: np.random.Generator, **angles) -> np.ndarray:
    """exp of rotation vectors (see rotation_vectors)."""
    return np.array([exp_so3(w) for w in rotation_vectors(rng, **angles)])


def half_turns(rng: np.random.Generator, axes: list, random_axes: int) -> np.ndarray:
    """Rotations by exactly pi about the listed axes and about random ones."""
    listed = [np.asarray(axis, dtype=float) for axis in axes]
    return np.array([half_turn(a) for a in [*listed, *unit_vectors(rng, random_axes)]])


def rounding_noise(rng: np.random.Generator, angles: list[float], noise: float) -> np.ndarray:
    """Rotations with rounding noise: five whose trace rounding puts just outside [-1, 3]
    (I and half turns scaled by 1 + a few ulps; inputs 2 to 4 are half turns), then rotations
    by the given angles plus normal noise of size ``noise``."""
    matrices = [
        np.eye(3) + np.diag([2e-16, 4e-16, 4e-16]),  # trace slightly above 3
        np.eye(3) * (1.0 + 1e-15),
        half_turn([1, 2, 2]) * (1.0 + 2e-15),  # trace slightly below -1
        half_turn(unit_vectors(rng, 1)[0]) * (1.0 + 4e-16),
        half_turn([0, 0, 1]) - np.diag([0.0, 0.0, 3e-16]),
    ]
    tau = np.asarray(angles, dtype=float)
    for w in unit_vectors(rng, len(tau)) * tau[:, None]:
        matrices.append(exp_so3(w) + noise * rng.normal(size=(3, 3)))
    return np.array(matrices)
