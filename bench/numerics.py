"""Speed and accuracy of ``solutions.exp_so3`` / ``solutions.log_so3`` against SciPy's ``Rotation``,
speed of ``solutions.exp_se3`` / ``solutions.log_se3`` against SciPy's ``RigidTransform``, and of
the SE(3) Jacobian ``solutions.left_jacobian_se3`` against ``solutions.exp_se3`` on the same twists.

Speed: rotations (or twists) per second of both libraries on the same inputs, in the same run,
the two timed alternately (so that a change of machine load hits both); the median of the runs
is reported. SciPy's exponential coordinates are ordered ``(w, v)``, ours ``(v, w)``: SciPy gets
its inputs already in its order, and the reordering is not timed.

The Jacobian row times ``left_jacobian_se3`` against ``exp_se3`` in the same way (the goal: at
most 2x the time of the exponential at 1e6, whose output is 2.25x smaller). Run it alone with
``python -m bench.numerics`` (``--smoke``: tiny batches, few calls).

Accuracy: the largest error per angle regime, against a reference written here at 50 significant
digits with mpmath only:

- exp: Rodrigues' formula ``I + (sin t / t) W + (2 sin(t/2)**2 / t**2) W**2`` of the float64
  rotation vector taken as exact; error = ``max |R - R_ref|`` over the nine entries.
- log: the input is the float64 rounding of ``exp(w)``. A float64 matrix is almost never exactly
  orthogonal, so the true logarithm is that of its orthogonal polar factor ``Q`` (the nearest
  rotation, Newton iteration ``X <- (X + X^-T)/2``): ``w = a t / sin t`` with
  ``a = vee((Q - Q^T)/2)``, ``t = atan2(|a|, (tr Q - 1)/2)``, and at ``t = pi`` the axis from
  ``(Q + I)/2 = omega omega^T``. Error = ``|w - w_ref| / |w_ref|`` (relative); at ``t = pi``,
  where both ``+-w`` are logarithms, the nearer of the two (also in the regime "pi", whose
  float64 angle is within rounding of pi).
"""

from __future__ import annotations

import gc
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import mpmath
import numpy as np
from scipy.spatial.transform import RigidTransform, Rotation

from solutions import exp_se3, exp_so3, left_jacobian_se3, log_se3, log_so3

DPS = 50

# ----------------------------------------------------------------------------------------------
# Speed
# ----------------------------------------------------------------------------------------------


def scipy_exp(w: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(w).as_matrix()


def scipy_log(rot: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(rot).as_rotvec()


def scipy_exp_se3(coords: np.ndarray) -> np.ndarray:
    """SciPy's exponential of twists given in its ``(w, v)`` order."""
    return RigidTransform.from_exp_coords(coords).as_matrix()


def scipy_log_se3(tf: np.ndarray) -> np.ndarray:
    """SciPy's logarithm, in its ``(w, v)`` order."""
    return RigidTransform.from_matrix(tf).as_exp_coords()


@dataclass
class Speed:
    function: str
    batch: int
    ours: float  # seconds per call (median)
    scipy: float
    runs: int
    calls: int  # calls per run

    @property
    def ratio(self) -> float:
        """How many times faster than SciPy (above 1: faster)."""
        return self.scipy / self.ours


def _time_calls(f: Callable, x: np.ndarray, calls: int) -> float:
    """Seconds per call of ``f(x)``, over ``calls`` back-to-back calls."""
    start = time.perf_counter()
    for _ in range(calls):
        f(x)
    return (time.perf_counter() - start) / calls


def _compare(
    ours: Callable,
    theirs: Callable,
    x: np.ndarray,
    runs: int,
    calls: int,
    x_theirs: np.ndarray | None = None,
):
    """Median seconds per call of ``ours(x)`` and ``theirs(x_theirs)`` (default ``x``)."""
    x_theirs = x if x_theirs is None else x_theirs
    ours(x), theirs(x_theirs)  # warm up (imports, caches, page faults of the outputs)
    mine, scipy = [], []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for run in range(runs):
            pair = [(ours, mine, x), (theirs, scipy, x_theirs)]
            for f, times, arg in pair if run % 2 == 0 else pair[::-1]:
                times.append(_time_calls(f, arg, calls))
    finally:
        if gc_was_enabled:
            gc.enable()
    return statistics.median(mine), statistics.median(scipy)


def random_rotation_vectors(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniformly random axes times angles uniform in [0, pi)."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(0.0, np.pi, size=(n, 1))


def speed(
    batches: list[int], runs: int, rng: np.random.Generator, max_calls: int = 5000
) -> list[Speed]:
    """Median seconds per call of exp/log of SO(3) and SE(3), ours and SciPy, per batch size
    (at most ``max_calls`` calls per run: a smoke run takes few)."""
    results = []
    w_all = random_rotation_vectors(max(batches), rng)
    rot_all = scipy_exp(w_all)
    # twists (v, w): the rotation vectors above, translations with normal entries (their own
    # generator, so that the samples drawn from rng afterwards do not change)
    v_all = np.random.default_rng(20261215).normal(size=w_all.shape)
    xi_all = np.concatenate([v_all, w_all], axis=1)
    xi_scipy = np.ascontiguousarray(np.concatenate([xi_all[:, 3:], xi_all[:, :3]], axis=1))
    tf_all = exp_se3(xi_all)
    for name, ours, theirs, data, data_scipy in (
        ("exp_so3", exp_so3, scipy_exp, w_all, w_all),
        ("log_so3", log_so3, scipy_log, rot_all, rot_all),
        ("exp_se3", exp_se3, scipy_exp_se3, xi_all, xi_scipy),
        ("log_se3", log_se3, scipy_log_se3, tf_all, tf_all),
    ):
        for batch in batches:
            x = data[0] if batch == 1 else data[:batch]
            x_scipy = data_scipy[0] if batch == 1 else data_scipy[:batch]
            # 500 000 rotations per run (at least one call): 10 ... 100 ms of work
            calls = max(1, min(max_calls, 500_000 // batch))
            mine, scipy = _compare(ours, theirs, x, runs, calls, x_scipy)
            results.append(Speed(name, batch, mine, scipy, runs, calls))
    return results


JACOBIAN_GOAL = 2.0  # left_jacobian_se3 at most 2x the time of exp_se3 at 1e6 twists


@dataclass
class JacobianSpeed:
    batch: int
    jacobian: float  # seconds per call of left_jacobian_se3 (median)
    exp: float  # seconds per call of exp_se3 on the same twists (median)
    runs: int
    calls: int

    @property
    def ratio(self) -> float:
        """Time of the Jacobian over the time of the exponential (the goal: at most 2 at 1e6)."""
        return self.jacobian / self.exp


def jacobian_speed(batches: list[int], runs: int, max_calls: int = 5000) -> list[JacobianSpeed]:
    """Median seconds per call of ``left_jacobian_se3`` and ``exp_se3`` on the same twists (the
    rotation vectors of ``speed``, translations with normal entries; their own generator, so
    that the other sections draw the same samples), timed alternately, per batch size."""
    rng = np.random.default_rng(20261221)
    n = max(batches)
    xi_all = np.concatenate([rng.normal(size=(n, 3)), random_rotation_vectors(n, rng)], axis=1)
    results = []
    for batch in batches:
        x = xi_all[0] if batch == 1 else xi_all[:batch]
        calls = max(1, min(max_calls, 500_000 // batch))
        jac, exp = _compare(left_jacobian_se3, exp_se3, x, runs, calls)
        results.append(JacobianSpeed(batch, jac, exp, runs, calls))
    return results


def _microseconds(seconds: float) -> str:
    """Four significant digits, without an exponent (as the speed table of ``bench.run``)."""
    us = seconds * 1e6
    return f"{us:.0f}" if us >= 1000 else f"{us:.4g}"


def jacobian_speed_lines(results: list[JacobianSpeed], goal_batch: int = 10**6) -> list[str]:
    """The Jacobian rows as a markdown table, with the goal at ``goal_batch``."""
    lines = [
        f"**SE(3) Jacobian** (median of {results[0].runs} runs, `left_jacobian_se3` and "
        "`exp_se3` timed alternately on the same twists; ratio = Jacobian time / exp time)",
        "",
        "| batch | left_jacobian_se3: µs per call | exp_se3: µs per call | "
        "Jacobians/s | time ratio (×) | goal (≤ 2× exp_se3 at 1e6) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        goal = "-"
        if r.batch == goal_batch:
            goal = f"<= {JACOBIAN_GOAL:.1f}: {'met' if r.ratio <= JACOBIAN_GOAL else 'NOT met'}"
        power = round(math.log10(r.batch))
        batch = f"1e{power}" if r.batch >= 1000 and 10**power == r.batch else str(r.batch)
        lines.append(
            f"| {batch} | {_microseconds(r.jacobian)} | {_microseconds(r.exp)} | "
            f"{r.batch / r.jacobian:.3g} | {r.ratio:.2f} | {goal} |"
        )
    return lines


def output_allocation(batch: int, runs: int) -> float:
    """Median seconds to allocate a ``(batch, 3, 3)`` float64 array and write it once: the part
    of an exp call that both libraries pay for their output alone (fresh pages, first touch)."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        np.empty((batch, 3, 3)).fill(0.0)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


# ----------------------------------------------------------------------------------------------
# Accuracy
# ----------------------------------------------------------------------------------------------

REGIMES = ("tiny", "moderate", "near pi", "pi", "past pi")
REGIME_ANGLES = {
    "tiny": "1e-300 ... 1e-3",
    "moderate": "1e-3 ... 3",
    "near pi": "pi - (1e-4 ... 1e-14)",
    "pi": "pi (float64)",
    "past pi": "pi + 1e-3 ... 2 pi - 1e-3",
}


def regime_vectors(regime: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` float64 rotation vectors of the regime (random axes; coordinate axes at pi)."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    if regime == "tiny":
        tau = 10.0 ** rng.uniform(-300, -3, n)
    elif regime == "moderate":
        tau = rng.uniform(1e-3, 3.0, n)
    elif regime == "near pi":
        tau = np.pi - 10.0 ** rng.uniform(-14, -4, n)
    elif regime == "pi":
        tau = np.full(n, np.pi)
        special = np.array(
            [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1], [0.6, -0.8, 0]]
        )
        k = min(n, len(special))
        axes[:k] = special[:k]
    elif regime == "past pi":
        tau = rng.uniform(np.pi + 1e-3, 2 * np.pi - 1e-3, n)
    else:
        raise ValueError(f"regime must be one of {REGIMES}, got {regime!r}")
    return axes * tau[:, None]


def _mp_hat(v: list) -> mpmath.matrix:
    return mpmath.matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def mp_exp(w: np.ndarray) -> mpmath.matrix:
    """``I + (sin t/t) W + (2 sin(t/2)**2/t**2) W**2``, ``W = hat(w)``, exact float64 ``w``."""
    with mpmath.workdps(DPS):
        v = [mpmath.mpf(float(c)) for c in w]
        t2 = v[0] ** 2 + v[1] ** 2 + v[2] ** 2
        if t2 == 0:
            return mpmath.eye(3)
        t = mpmath.sqrt(t2)
        w_hat = _mp_hat(v)
        return (
            mpmath.eye(3)
            + (mpmath.sin(t) / t) * w_hat
            + (2 * mpmath.sin(t / 2) ** 2 / t2) * (w_hat * w_hat)
        )


def mp_log(rot: np.ndarray) -> tuple[list, bool]:
    """Principal log of the rotation nearest to the float64 ``rot``, and whether ``t == pi``."""
    with mpmath.workdps(DPS + 10):
        q = mpmath.matrix([[mpmath.mpf(float(rot[i, j])) for j in range(3)] for i in range(3)])
        for _ in range(60):
            q_next = (q + (q**-1).T) / 2
            done = mpmath.mnorm(q_next - q, "f") < mpmath.mpf(10) ** (-(DPS + 5))
            q = q_next
            if done:
                break
        else:
            raise RuntimeError("polar iteration did not converge")
        a = [(q[2, 1] - q[1, 2]) / 2, (q[0, 2] - q[2, 0]) / 2, (q[1, 0] - q[0, 1]) / 2]
        s = mpmath.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        c = (q[0, 0] + q[1, 1] + q[2, 2] - 1) / 2
        if s < mpmath.mpf(10) ** -40:
            if c > 0:
                return [mpmath.mpf(0)] * 3, False
            # t = pi: (Q + I)/2 = omega omega^T; column of the largest diagonal entry
            k = max(range(3), key=lambda i: q[i, i])
            col = [(q[i, k] + (1 if i == k else 0)) / 2 for i in range(3)]
            norm = mpmath.sqrt(sum(x**2 for x in col))
            return [mpmath.pi * x / norm for x in col], True
        t = mpmath.atan2(s, c)
        return [x * t / s for x in a], False


@dataclass
class Accuracy:
    regime: str
    samples: int
    exp_ours: float
    exp_scipy: float
    log_ours: float
    log_scipy: float


def _exp_error(rot: np.ndarray, ref: mpmath.matrix) -> float:
    with mpmath.workdps(DPS):
        return float(
            max(abs(mpmath.mpf(float(rot[i, j])) - ref[i, j]) for i in range(3) for j in range(3))
        )


def _log_error(w: np.ndarray, ref: list, either_sign: bool) -> float:
    with mpmath.workdps(DPS):
        norm = mpmath.sqrt(sum(x**2 for x in ref))
        got = [mpmath.mpf(float(x)) for x in w]

        def dist(sign: int) -> mpmath.mpf:
            return mpmath.sqrt(sum((g - sign * r) ** 2 for g, r in zip(got, ref, strict=True)))

        d = min(dist(1), dist(-1)) if either_sign else dist(1)
        return float(d / norm) if norm > 0 else float(d)


def accuracy(samples: int, rng: np.random.Generator) -> list[Accuracy]:
    """Largest exp and log errors per regime, ours and SciPy, against the mpmath reference."""
    results = []
    for regime in REGIMES:
        w = regime_vectors(regime, samples, rng)
        refs = [mp_exp(v) for v in w]
        rot_in = np.array(
            [[[float(ref[i, j]) for j in range(3)] for i in range(3)] for ref in refs]
        )
        logs = [mp_log(rot) for rot in rot_in]
        # float64 pi is 1.2e-16 below pi: the rounded input is within rounding of both +-w
        at_pi = regime == "pi"
        exp_ours, exp_scipy = exp_so3(w), scipy_exp(w)
        log_ours, log_scipy = log_so3(rot_in), scipy_log(rot_in)
        results.append(
            Accuracy(
                regime,
                samples,
                max(_exp_error(rot, ref) for rot, ref in zip(exp_ours, refs, strict=True)),
                max(_exp_error(rot, ref) for rot, ref in zip(exp_scipy, refs, strict=True)),
                max(_log_error(v, r, p or at_pi) for v, (r, p) in zip(log_ours, logs, strict=True)),
                max(
                    _log_error(v, r, p or at_pi) for v, (r, p) in zip(log_scipy, logs, strict=True)
                ),
            )
        )
    return results


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="the SE(3) Jacobian row of the speed section")
    parser.add_argument("--smoke", action="store_true", help="batches 1, 10, 100; 20 calls")
    args = parser.parse_args()
    smoke_batches, full_batches = [1, 10, 100], [1, 1000, 10**6]
    rows = jacobian_speed(
        smoke_batches if args.smoke else full_batches,
        runs=5 if args.smoke else 7,
        max_calls=20 if args.smoke else 5000,
    )
    print("\n".join(jacobian_speed_lines(rows)))
