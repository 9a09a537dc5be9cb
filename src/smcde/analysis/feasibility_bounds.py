"""Bounds of the sampled sliding-mode loop behind the feasibility verdict.

Derivations used by :func:`smcde.analysis.feasibility.feasibility` (Eqs. 2, 11, 14).

Sliding dynamics. With the compensator (Eq. 11 driven by b_hat delta_u) the law
v = M / b_hat of Eq. 14 gives, since b u - b_hat delta_u = (b - b_hat) u + M,

    s' = -eta sw(s) - k s + Delta(t),   Delta = d + (f - f_hat)(x, t) + (b - b_hat) u,

whatever the saturation does, so |Delta| <= Delta_max = D + max|f - f_hat| +
|b - b_hat| max|u| (Eq. 16 with the saturated u). Without the compensator s' has the
extra term b_hat delta_u while the input saturates.

Surface filter. e is s through 1 / c(p), c(p) = c_1 + c_2 p + ... + p^(n-1): for any
s(t), |e^(j)| <= ||p^j / c(p)||_1 sup|s|, the L1 norm of the impulse response plus
the direct term (:class:`SurfaceFilter`). For j = 0 with real roots h >= 0 and the
norm is the DC gain 1 / c_1.

Quasi-sliding band of the sampled law (v held over Ts, :func:`quasi_sliding_band`).
``sign``: after s crosses 0 it keeps the wrong sign for at most one sample, in which
|s'| <= eta + Delta_max + k |s|, so |s| <= (eta + Delta_max) Ts / (1 - k Ts).
``sat``/``tanh``: outside s*, the root of eta sw(s*/phi) + k s* = Delta_max, s s' < 0;
inside the layer the sampled step s_{j+1} = s_j - Ts (eta sw(s_j/phi) + k s_j - Delta)
is a monotone contraction when Ts (eta/phi + k) <= 1, so |s| <= s*; a layer thinner
than that chatters like ``sign`` and gets the larger of both bounds.

Reaching (:func:`comparison_profile`). d/dt |s| <= -g(|s|), g(r) = eta sw(r) + k r -
Delta_max, so |s| reaches a level r_t after at most integral_{r_t}^{|s(0)|} dr / g(r)
(= (|s(0)| - r_t) / (eta - Delta_max) for ``sign`` with k = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ..control.controller import switching_array
from ..control.implicit import prediction_tables
from ..scenario.codes import DisturbanceEstimate, Switching

__all__ = ["SurfaceFilter", "surface_filter", "switching_values", "band_equilibrium",
           "quasi_sliding_band", "implicit_band", "implicit_gain_limit", "comparison_profile",
           "filter_response"]


def implicit_gain_limit(estimate: str, alpha: float) -> float:
    """The largest b / b_hat the implicit law's deadbeat correction settles for: 2, or
    4 / (2 + alpha) with the one-sample disturbance estimate (docs: the implicit law,
    Section 6a).

    Examples
    --------
    >>> implicit_gain_limit("none", 1.0), round(implicit_gain_limit("one-sample", 1.0), 4)
    (2.0, 1.3333)
    """
    if DisturbanceEstimate.of(estimate) == DisturbanceEstimate.NONE:
        return 2.0
    return 4.0 / (2.0 + alpha)


@dataclass(frozen=True)
class SurfaceFilter:
    """e = s / c(p) as a state-space system, and the L1 gains the bounds use.

    State z = (e, e', ..., e^(n-2)); outputs rows 0..n-1 are e^(0..n-1), row n is
    sum_{i=1}^{n-1} c_i e^(i) (the term of v in Eq. 14). n = 1 has no state (e = s).

    Attributes
    ----------
    a, b, c, d : ndarray
        Shapes (n-1, n-1), (n-1,), (n+1, n-1), (n+1,).
    l1 : ndarray, shape (n + 1,)
        ||.||_1 gain from s to each output.
    time_constant : float
        1 / min(-Re(root of c(p))), 0 for n = 1.
    fastest : float
        1 / max(-Re(root)), 0 for n = 1.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    l1: NDArray[np.float64]
    time_constant: float
    fastest: float


def _powers(a: np.ndarray, x0: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """exp(A k dt) x0 for k = 0 .. steps-1, columns, by doubling (vectorised)."""
    cols = x0[:, None]
    power = expm(a * dt)
    while cols.shape[1] < steps:
        cols = np.hstack([cols, power @ cols])
        power = power @ power
    return cols[:, :steps]


def _l1_of_impulse(a: np.ndarray, b: np.ndarray, out: np.ndarray, dt: float,
                   horizon: float) -> np.ndarray:
    """integral_0^horizon |out exp(A t) b| dt, trapezoid; the step doubles every 2000
    steps, so fast and slow roots are both resolved (the fast modes have died out by
    the time the step grows past their time constant)."""
    x, t_now = b.astype(float), 0.0
    total = np.zeros(out.shape[0])
    while t_now < horizon:
        cols = _powers(a, x, dt, 2001)
        mag = np.abs(out @ cols)
        total += (mag.sum(axis=1) - 0.5 * (mag[:, 0] + mag[:, -1])) * dt
        x, t_now, dt = cols[:, -1], t_now + 2000 * dt, 2.0 * dt
    return total


@lru_cache(maxsize=256)
def _filter(c: tuple[float, ...]) -> SurfaceFilter:
    n = len(c)
    if n == 1:
        return SurfaceFilter(np.zeros((0, 0)), np.zeros(0), np.zeros((2, 0)),
                             np.array([1.0, 0.0]), np.array([1.0, 0.0]), 0.0, 0.0)
    m = n - 1
    a = np.diag(np.ones(m - 1), 1) if m > 1 else np.zeros((1, 1))
    a[-1, :] = -np.asarray(c[:m])
    b = np.zeros(m)
    b[-1] = 1.0
    out_c, out_d = np.zeros((n + 1, m)), np.zeros(n + 1)
    out_c[:m] = np.eye(m)
    out_c[m], out_d[m] = a[-1], 1.0                     # e^(n-1) = s - sum c_i e^(i-1)
    lower = np.zeros(m)
    lower[1:] = c[: m - 1]                              # c_i e^(i), i = 1 .. n-2
    out_c[n], out_d[n] = lower + c[m - 1] * out_c[m], c[m - 1]
    rates = -np.roots(np.asarray(c[::-1], dtype=float)).real
    slow, fast = 1.0 / rates.min(), 1.0 / rates.max()
    l1 = np.abs(out_d) + _l1_of_impulse(a, b, out_c, fast / 100.0, slow * (40.0 + 10.0 * m))
    return SurfaceFilter(a, b, out_c, out_d, l1, slow, fast)


def surface_filter(c) -> SurfaceFilter:
    """The surface filter of ``controller.c`` (cached).

    Examples
    --------
    >>> f = surface_filter([10.0, 1.0])
    >>> [round(float(v), 3) for v in f.l1]   # e: 1/c_1; e': 2; c_1 e': 20
    [0.1, 2.0, 20.0]
    """
    return _filter(tuple(float(v) for v in c))


def _code(switching: Switching | str) -> Switching:
    return Switching.of(switching) if isinstance(switching, str) else Switching(switching)


def switching_values(switching: Switching | str, s: ArrayLike, phi: float) -> np.ndarray:
    """sw(s) of the law at every entry of s: the controller's own compiled
    :func:`~smcde.control.controller.switching` (sign, sat(s / phi) or tanh(s / phi)).
    ``switching`` is the code or its scenario value."""
    s = np.asarray(s, dtype=float)
    flat = np.ascontiguousarray(s.reshape(-1))
    return switching_array(int(_code(switching)), flat, float(phi)).reshape(s.shape)


def band_equilibrium(switching: Switching | str, eta: float, k: float, phi: float,
                     delta: float) -> float:
    """s* >= 0 where eta sw(s*) + k s* = delta (inf if none): the continuous band."""
    if not delta > 0:
        return 0.0
    switching = _code(switching)
    if switching == Switching.SIGN:
        if eta >= delta:
            return 0.0
        return (delta - eta) / k if k > 0 else math.inf
    if k == 0 and delta >= eta:
        return math.inf
    lo, hi = 0.0, (delta / k if k > 0 else math.inf)
    if k == 0 or delta < eta:
        hi = min(hi, phi * (delta / eta if switching == Switching.SAT
                            else math.atanh(delta / eta)))
    for _ in range(200):                                  # bisection: g is increasing
        mid = 0.5 * (lo + hi)
        g = eta * float(switching_values(switching, mid, phi)) + k * mid - delta
        lo, hi = (mid, hi) if g < 0 else (lo, mid)
    return hi


def quasi_sliding_band(switching: Switching | str, eta: float, k: float, phi: float, delta: float,
                       sample_time: float) -> float:
    """Bound on |s| once the sampled law slides (see the module docstring).

    Examples
    --------
    >>> round(quasi_sliding_band("sign", 10.5, 0.0, 0.05, 10.0, 1e-3), 6)
    0.0205
    """
    star = band_equilibrium(switching, eta, k, phi, delta)
    if _code(switching) != Switching.SIGN and sample_time * (eta / phi + k) <= 1.0:
        return star
    chatter = ((eta + delta) * sample_time / (1.0 - k * sample_time)
               if k * sample_time < 1.0 else math.inf)
    return max(star, chatter)


def implicit_band(switching: Switching | str, eta: float, k: float, phi: float, delta: float,
                  sample_time: float, c, gain_ratio: float, gain_limit: float = 2.0) -> float:
    """Bound on |sigma| once the implicit law slides (docs: the implicit law, Sections 3
    and 7): g delta for the sign law, phi delta / eta + g delta with a layer, where g is
    the one-step prediction's gain of the input (:func:`~smcde.control.implicit.
    prediction_tables`) and delta bounds |Delta_eff| (f - f_hat, d and (b - b_hat) u).
    It needs delta < eta (the projection's band holds the mismatch) and 0 < b / b_hat <
    ``gain_limit`` (the deadbeat correction does not overshoot: 2, or 4 / (2 + alpha) with
    the disturbance estimate, :func:`implicit_gain_limit`); inf where either fails.

    Examples
    --------
    >>> round(implicit_band("sign", 10.5, 0.0, 0.05, 10.0, 1e-3, [10.0, 1.0], 1.0), 6)
    0.01005
    """
    if not (delta < eta and 0.0 < gain_ratio < gain_limit):
        return math.inf
    _, g = prediction_tables(np.array([c], dtype=float), sample_time)
    own = float(g[0]) * delta
    if _code(switching) == Switching.SIGN:
        return own
    return phi * delta / eta + own


def comparison_profile(s0: float, target: float, rate, samples: int = 3000
                       ) -> tuple[np.ndarray, np.ndarray, float]:
    """|s|(t) of d|s|/dt = -rate(|s|) from |s0| down to ``target``.

    Returns
    -------
    times, levels : ndarray
        Increasing times and the decreasing levels |s| reached at them.
    reaching_time : float
        Time to reach ``target`` (inf if rate <= 0 on the way; 0 if |s0| <= target).
    """
    start = abs(s0)
    if start <= target:
        return np.array([0.0]), np.array([start]), 0.0
    levels = np.geomspace(start, target, samples)
    g = np.asarray(rate(levels), dtype=float)
    if not np.all(g > 0):
        stall = int(np.argmax(~(g > 0)))
        if stall == 0:  # no decrease from the start: nothing to integrate (and no 1/0)
            return np.array([0.0]), np.array([start]), math.inf
        levels, g = levels[:stall], g[:stall]
        reach = math.inf
    else:
        reach = None
    inverse = 1.0 / g
    steps = 0.5 * (inverse[1:] + inverse[:-1]) * -np.diff(levels)
    times = np.concatenate([[0.0], np.cumsum(steps)])
    return times, levels, float(times[-1]) if reach is None else reach


@njit(cache=True)
def _foh(phi, g0, g1, c, d, u, x0):
    count, m, rows = u.shape[0], x0.shape[0], c.shape[0]
    out = np.empty((count, rows))
    x = x0.copy()
    xn = np.empty(m)
    for k in range(count):
        for r in range(rows):
            total = d[r] * u[k]
            for j in range(m):
                total += c[r, j] * x[j]
            out[k, r] = total
        if k + 1 < count:
            for i in range(m):
                total = g0[i] * u[k] + g1[i] * u[k + 1]
                for j in range(m):
                    total += phi[i, j] * x[j]
                xn[i] = total
            for i in range(m):
                x[i] = xn[i]
    return out


def filter_response(filt: SurfaceFilter, s: np.ndarray, dt: float, z0: np.ndarray
                    ) -> np.ndarray:
    """Outputs of the surface filter for s on a uniform grid (linear between samples).

    Returns
    -------
    ndarray, shape (len(s), n + 1)
        e^(0..n-1) and sum_{i=1}^{n-1} c_i e^(i), exact for piecewise-linear s.
    """
    s = np.ascontiguousarray(s, dtype=float)
    m = filt.a.shape[0]
    if m == 0:
        return np.column_stack([s, np.zeros_like(s)])
    aug = np.zeros((m + 2, m + 2))
    aug[:m, :m], aug[:m, m], aug[m, m + 1] = filt.a * dt, filt.b * dt, 1.0
    big = expm(aug)
    phi, g1 = big[:m, :m], big[:m, m + 1]
    g0 = big[:m, m] - g1
    return _foh(np.ascontiguousarray(phi), np.ascontiguousarray(g0), np.ascontiguousarray(g1),
                np.ascontiguousarray(filt.c), filt.d, s, np.asarray(z0, dtype=float))
