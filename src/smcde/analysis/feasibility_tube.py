"""The region the predicted transient can reach, and |f - f_hat| over it (condition 2).

Theorem 3.1 needs eta >= Delta along the path the state takes, not only along the
reference. While |s(t)| <= S(t), the error e = s / c(p) started from e(0) obeys, per
derivative j (:class:`~smcde.analysis.feasibility_bounds.SurfaceFilter`, z0 = e(0)..e^(n-2)(0)),

    |e^(j)(t)| <= r_j(t) = |C_j exp(A t) z0| + int_0^t |C_j exp(A tau) B| S(t - tau) dtau
                           + |D_j| S(t),

so x(t) lies in the tube |x_j - y_d^(j-1)(t)| <= r_{j-1}(t). S is the worst-case
reaching profile of :func:`~smcde.analysis.feasibility_bounds.comparison_profile` (and the
reaching level after it), which itself depends on Delta: :func:`transient_mismatch`
iterates Delta_{i+1} = D + max(|f - f_hat| over the tube of Delta_i) + |b - b_hat| max|u|
from the reference value until it stops growing (a fixed point: the tube is then
consistent with the Delta that sized it). It fails (inf) when the reaching stalls (no
bounded tube), f or f_hat is not finite in the tube, or 30 rounds do not settle.

The maximum over the tube is sampled, not an interval bound: at each time of the
transient grid (and of the run beyond it, with the final radius) f - f_hat is evaluated
at the box's centre, its 2n face centres and (n <= 6) its 2^n corners, or 64 seeded
random corners for larger n.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .feasibility_bounds import comparison_profile, filter_response
from .feasibility_law import on_grid

__all__ = ["Tube", "tube_offsets", "reaching_envelope", "tube_radius", "tube_mismatch",
           "transient_mismatch"]

#: rounds of the fixed-point iteration on Delta
ROUNDS = 30


class Tube(NamedTuple):
    """The converged tube.

    Attributes
    ----------
    delta : float
        Delta = D + max(|f - f_hat| on the reference and over the tube) + |b - b_hat| max|u|
        (inf: not bounded).
    mismatch : float
        max |f - f_hat| over the tube (inf: not bounded or not finite there).
    radius : tuple of float
        max over time of r_j, j = 0 .. n-1 (inf when not bounded).
    rounds : int
        Iterations used.
    """

    delta: float
    mismatch: float
    radius: tuple[float, ...]
    rounds: int


def tube_offsets(n: int, seed: int = 0) -> np.ndarray:
    """Unit offsets in [-1, 1]^n at which the tube is sampled, shape (K, n)."""
    points = [np.zeros(n)]
    eye = np.eye(n)
    points += [eye, -eye]
    if n <= 6:
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * n, indexing="ij")).reshape(n, -1).T
    else:
        corners = np.random.default_rng(seed).choice([-1.0, 1.0], size=(64, n))
    points.append(corners)
    return np.vstack([np.atleast_2d(p) for p in points])


def reaching_envelope(s0: float, target: float, rate
                      ) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, levels) of the slowest |s| profile from |s0| down to ``target`` (None when
    it stalls: |s| is not shown to decrease)."""
    times, levels, reach = comparison_profile(s0, target, rate)
    if not math.isfinite(reach):
        return None
    return times, np.maximum(levels, target)


def tube_radius(filt, envelope: np.ndarray, dt: float, e0: np.ndarray) -> np.ndarray:
    """r_j(t) of the module docstring, shape (len(envelope), n)."""
    m = filt.a.shape[0]
    if m == 0:
        return envelope[:, None].copy()
    zeros = np.zeros_like(envelope)
    free = np.abs(filter_response(filt, zeros, dt, e0[:m]))[:, :m + 1]
    impulse = np.abs(filter_response(filt, zeros, dt, filt.b))[:, :m + 1]
    from scipy.signal import fftconvolve  # 1 s of import, only here
    conv = np.column_stack([fftconvolve(impulse[:, j], envelope)[: envelope.size] * dt
                            for j in range(m + 1)])
    return free + np.clip(conv, 0.0, None) + np.abs(filt.d[: m + 1]) * envelope[:, None]


def tube_mismatch(f_true, f_model, t: np.ndarray, centre: np.ndarray, radius: np.ndarray,
                  offsets: np.ndarray) -> float:
    """max |f - f_hat| at centre + radius * offset over the given times (inf if not finite)."""
    worst = 0.0
    budget = max(1, 400_000 // offsets.shape[0])
    for start in range(0, t.size, budget):
        sl = slice(start, start + budget)
        x = (centre[sl, None, :] + radius[sl, None, :] * offsets[None, :, :]).reshape(
            -1, centre.shape[1])
        tt = np.repeat(t[sl], offsets.shape[0])
        f, f_hat = on_grid(f_true, x, tt), on_grid(f_model, x, tt)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(f_hat))):
            return math.inf  # f or f_hat undefined or overflowing in the tube (inf - inf)
        with np.errstate(over="ignore"):  # beyond the float range: not bounded, inf below
            gap = np.abs(f - f_hat)
        if not np.all(np.isfinite(gap)):
            return math.inf
        worst = max(worst, float(gap.max(initial=0.0)))
    return worst


def transient_mismatch(problem, f_true, f_model, filt, *, e0: np.ndarray, base_delta: float,
                       reference_mismatch: float, envelope_of) -> Tube:
    """The fixed point of the module docstring.

    Parameters
    ----------
    f_true, f_model
        f and f_hat as NumPy functions of (x1, ..., xn, t).
    base_delta : float
        D + |b - b_hat| max|u| (the parts of Delta that do not depend on x).
    reference_mismatch : float
        max |f - f_hat| along the reference.
    envelope_of : callable
        Delta -> (times, levels): |s(t)| <= levels, linear between the times and equal
        to the last level after them; None when |s| is not shown bounded.
    """
    n = problem.order
    if problem.plant.f_true == problem.f_hat:  # the same expression: no mismatch anywhere
        return Tube(base_delta + reference_mismatch, 0.0, tuple(0.0 for _ in range(n)), 0)
    t_final, ts = float(problem.t[-1]), float(problem.sample_time)
    offsets = tube_offsets(n)
    delta = base_delta + reference_mismatch
    inf = Tube(math.inf, math.inf, tuple(math.inf for _ in range(n)), 0)
    for rounds in range(1, ROUNDS + 1):
        profile = envelope_of(delta)
        if profile is None:
            return inf._replace(rounds=rounds)
        times, levels = profile
        horizon = min(t_final, float(times[-1]) + 40.0 * filt.time_constant + 10.0 * ts)
        step = horizon / 2000.0 if filt.fastest == 0 else min(horizon / 2000.0,
                                                              filt.fastest / 10.0)
        grid = np.linspace(0.0, horizon, int(min(math.ceil(horizon / step), 20_000)) + 1)
        env = np.where(grid <= times[-1], np.interp(grid, times, levels), levels[-1])
        radius = tube_radius(filt, env, float(grid[1]), np.asarray(e0, dtype=float))
        worst = tube_mismatch(f_true, f_model, grid, problem.reference.evaluate(grid)[:, :n],
                              radius, offsets)
        rest = problem.t[problem.t > horizon]
        if rest.size and math.isfinite(worst):  # the rest of the run, at the final radius
            rest = rest[np.unique(np.linspace(0, rest.size - 1, min(rest.size, 4000))
                                  .astype(int))]
            worst = max(worst, tube_mismatch(
                f_true, f_model, rest, problem.reference.evaluate(rest)[:, :n],
                np.broadcast_to(radius[-1], (rest.size, n)), offsets))
        if not math.isfinite(worst):
            return inf._replace(rounds=rounds)
        new = base_delta + max(reference_mismatch, worst)
        if new <= delta * (1 + 1e-9) + 1e-12:
            return Tube(delta, worst, tuple(float(v) for v in radius.max(axis=0)), rounds)
        delta = new
    return inf._replace(rounds=ROUNDS)
