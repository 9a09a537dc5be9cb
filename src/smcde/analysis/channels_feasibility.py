"""Feasibility of a multi-input scenario, channel by channel, honest about the coupling.

The loop is that of docs/many-inputs.md: the controller computes w_i (Eq. 14 for channel
i alone) and solves B_hat(x_k) v = w, so every channel obeys

    s_i' = d_i - eta_i sw(s_i) - k_i s_i + (f_i - f_hat_i) + ((B - B_hat) u)_i

whatever the actuators do (Eq. 11 driven by (B_hat Delta u)_i). The report asks, with
the single-input report's arithmetic (:mod:`smcde.analysis.feasibility`) where it applies:

1. necessary (decides INFEASIBLE): exact tracking needs u_req = B^-1 (y_d^(n) - f - d)
   along the reference (y_d^(n) stacks y_d_i^(n_i)); against every |d_i| <= D_i
   (D_i = max |d_i| over the run) input j needs u_req,j(d = 0) +- sum_i |(B^-1)_ji| D_i,
   and with the scenario's own d(t) u_req itself, each inside [u_min_j, u_max_j];
2. B_hat invertible where the controller can be: rcond_1 of B_hat at every sample of
   the reference and at every sampled point of the tube >= RCOND_MIN (below it the run
   stops: docs/many-inputs.md);
3. per channel, the reaching condition eta_i >= Delta_i = D_i + sup |f_i - f_hat_i|
   + sup |((B - B_hat) u)_i|, the sups over the reference, the tube of states the
   predicted transient can reach, and (the last) every u in the box of the limits;
4. per input, the controller's demand on the quasi-sliding bands inside the limits:
   v_ref = B_hat^-1 w_ref along the reference (w_ref_i = y_d_i^(n_i) - f_hat_i) plus the
   bands' share of w through B_hat^-1 (first order, like the single-input f_hat term);
5. the predicted transient (lambda = 0) does not saturate any input; a saturating one is
   NOT GUARANTEED for m > 1 (the deficit of one input reaches every channel it couples
   to through lambda; no recovery result is derived here);
6. per channel, |e_i| <= mu_i predicted by t_final / 2 and the sampled band's error
   bound <= mu_i (:func:`~smcde.analysis.feasibility_bounds.quasi_sliding_band`);
7. the held linear loop of all channels stable at Ts (the single-input check of
   :mod:`smcde.analysis.feasibility_sampled` on the stacked chains).

The tube is the single-input one per channel (:mod:`smcde.analysis.feasibility_tube`):
|e_i^(j)(t)| <= r_ij(t) from s_i's worst-case reaching profile through the surface
filter 1 / c_i(p); the states of all channels at once lie in the box x_ref(t) +- r(t).
Each channel's tube is sized by its own Delta_i, and Delta depends on the tube of every
channel (f_i and B depend on all the states), so the fixed point is taken over the
vector: Delta <- max(Delta, D + f and coupling sups over the tube of Delta), until no
entry grows (30 rounds at most). The sups are **sampled, not bounds**: on channel i's
own transient grid (the single-input grid of its profile) the box is evaluated at its
centre, its 2 N face centres and its 2^N corners (N <= 6; 64 seeded random corners
beyond), the other channels' radii interpolated onto that grid; beyond the grid, at up
to 4000 samples of the run with channel i at its final radius; and the reference itself
at every sample t_k. Channel i's sups come from its own passes (a channel that couples to
no other gets the single-input numbers); rcond and E from every pass. A function that
peaks between those points is missed.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import sympy as sp
from scipy.linalg import expm

from ..control.channels import RCOND_MIN
from ..errors import Finding, ScenarioError
from ..model.channels import ChannelsProblem
from ..model.reference import Reference
from ..runtime.arguments import instance
from ..runtime.threads import one_blas_thread
from ..scenario.codes import Compensation, Law
from ..scenario.expressions import T, state_gradient, state_symbols
from ..scenario.substitution import substitute
from .channels_feasibility_result import (
    ChannelFeasibility,
    ChannelsFeasibilityReport,
    InputFeasibility,
)
from .channels_feasibility_text import channels_verdict
from .feasibility_bounds import (
    comparison_profile,
    filter_response,
    quasi_sliding_band,
    surface_filter,
    switching_values,
)
from .feasibility_law import finite_max
from .feasibility_text import FEASIBLE, INFEASIBLE, NOT_GUARANTEED
from .feasibility_tube import ROUNDS, reaching_envelope, tube_offsets, tube_radius

__all__ = ["channels_feasibility_report", "ChannelsFeasibilityReport", "ChannelFeasibility",
           "InputFeasibility", "ChannelsModel", "rcond_1", "inverse_rcond", "box_sup"]

#: points of the reference at which the held loop is linearised (as the single-input check)
LOOP_POINTS = 24
#: evaluations per block of the tube (memory of the lambdified functions)
_BLOCK = 200_000


def inverse_rcond(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A^-1 and rcond_1 = 1 / (||A||_1 ||A^-1||_1) of every matrix of a stack (K, m, m):
    the inverse NaN and rcond 0 where A is singular (or its inverse overflows), both NaN
    where A is not finite.

    Examples
    --------
    >>> inverse_rcond(np.array([[[2.0, 0.0], [0.0, 0.5]], [[1.0, 1.0], [1.0, 1.0]]]))[1].tolist()
    [0.25, 0.0]
    """
    a = np.asarray(a, dtype=float)
    inverse = np.full(a.shape, np.nan)
    rcond = np.full(a.shape[0], np.nan)
    finite = np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    with np.errstate(all="ignore"):
        regular = finite.copy()
        regular[finite] = np.linalg.det(a[finite]) != 0.0
        try:
            inverse[regular] = np.linalg.inv(a[regular])
        except np.linalg.LinAlgError:  # a zero pivot the determinant did not show
            sv = np.linalg.svd(a[regular], compute_uv=False)
            keep = np.flatnonzero(regular)[sv[:, -1] > sv[:, 0] * 1e-300]
            regular[:] = False
            regular[keep] = True
            inverse[regular] = np.linalg.inv(a[regular])
        norm = np.abs(a).sum(axis=1).max(axis=1)
        norm_inv = np.abs(inverse).sum(axis=1).max(axis=1)
        rcond[finite] = 0.0
        good = regular & np.isfinite(norm_inv)
        rcond[good] = 1.0 / (norm[good] * norm_inv[good])
        inverse[~good] = np.nan
    return inverse, rcond


def rcond_1(a: np.ndarray) -> np.ndarray:
    """rcond_1 of every matrix of a stack (K, m, m) (:func:`inverse_rcond`), the number
    the controller computes from its LU factors (:func:`smcde.control.channels.lu_solve`).

    Examples
    --------
    >>> rcond_1(np.array([[[2.0, 0.0], [0.0, 0.5]], [[1.0, 1.0], [1.0, 1.0]]])).tolist()
    [0.25, 0.0]
    """
    return inverse_rcond(a)[1]


def box_sup(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """max over u in the box [lo, hi] of |rows @ u|, exactly (a linear function's largest
    |.| on a box is at a corner: each term at the end that pushes it furthest).

    Parameters
    ----------
    rows : ndarray, shape (..., m)

    Examples
    --------
    >>> float(box_sup(np.array([0.5, -2.0]), np.array([-1.0, -3.0]), np.array([1.0, 1.0])))
    6.5
    """
    a, b = rows * lo, rows * hi
    # + 0.0: a zero row gives 0.0, not -0.0
    return np.maximum(np.maximum(a, b).sum(axis=-1), -np.minimum(a, b).sum(axis=-1)) + 0.0


def _solve(a: np.ndarray, rhs: np.ndarray, regular: np.ndarray) -> np.ndarray:
    """a^-1 rhs for the stack (K, m, m) where ``regular``; NaN elsewhere."""
    out = np.full(rhs.shape, np.nan)
    if regular.any():
        with np.errstate(all="ignore"):
            out[regular] = np.linalg.solve(a[regular], rhs[regular][..., None])[..., 0]
    return out


def _inverse(a: np.ndarray, regular: np.ndarray) -> np.ndarray:
    out = np.full(a.shape, np.nan)
    if regular.any():
        with np.errstate(all="ignore"):
            out[regular] = np.linalg.inv(a[regular])
    return out


class ChannelsModel:
    """f, f_hat, B, B_hat of a multi-input problem and their state gradients, as NumPy
    functions of the states x_1..x_N and t (the plant at ``[plant.params]``, the model at
    ``[controller.params]``, as the loop evaluates them)."""

    def __init__(self, problem: ChannelsProblem):
        sc = problem.scenario
        self.m, self.size = sc.outputs, sc.states
        true = dict(sc.params)
        hat = {**sc.params, **sc.controller_params}
        parsed = sc.parsed
        self.f = tuple(substitute(e, true) for e in parsed["f"])
        self.f_hat = tuple(substitute(e, hat) for e in parsed["f"])
        self.b = tuple(substitute(e, true) for row in parsed["b"] for e in row)
        self.b_hat = tuple(substitute(e, hat) for row in parsed["b_hat"] for e in row)
        self.exact_f = self.f == self.f_hat
        self.exact_b = self.b == self.b_hat
        self._values = _compiled((*self.f, *self.f_hat, *self.b, *self.b_hat), self.size)
        # over the tube only what differs is evaluated (an exact f_hat or B_hat: 0 there)
        self._f_pair = None if self.exact_f else _compiled((*self.f, *self.f_hat), self.size)
        self._b = None if self.exact_b else _compiled(self.b, self.size)
        self._b_hat = _compiled(self.b_hat, self.size)

    def at(self, x: np.ndarray, t: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(f, f_hat, B, B_hat) at the rows of x (K, N) and times t (K,): shapes (K, m),
        (K, m), (K, m, m), (K, m, m); non-finite where undefined."""
        m, k = self.m, t.shape[0]
        cols = _columns(self._values, x, t)
        f, f_hat = cols[:, :m], cols[:, m:2 * m]
        b = cols[:, 2 * m:2 * m + m * m].reshape(k, m, m)
        b_hat = cols[:, 2 * m + m * m:].reshape(k, m, m)
        return f, f_hat, b, b_hat

    def differences(self, x: np.ndarray, t: np.ndarray
                    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray]:
        """(f - f_hat or None, B - B_hat or None, B_hat) at the rows of x: None where the
        expressions are the same (the difference is 0 everywhere), else non-finite where
        either is undefined."""
        m, k = self.m, t.shape[0]
        b_hat = _columns(self._b_hat, x, t).reshape(k, m, m)
        gap = None
        if self._f_pair is not None:
            pair = _columns(self._f_pair, x, t)
            with np.errstate(invalid="ignore", over="ignore"):
                gap = pair[:, :m] - pair[:, m:]
        coupling = None
        if self._b is not None:
            with np.errstate(invalid="ignore", over="ignore"):
                coupling = _columns(self._b, x, t).reshape(k, m, m) - b_hat
        return gap, coupling, b_hat

    def gradients(self, x: np.ndarray, t: np.ndarray, which: str) -> np.ndarray:
        """d/dx of f (``"f"``), f_hat, B or B_hat at the rows of x: shape (K, count, N)
        (count m or m^2); NaN where undefined."""
        exprs = {"f": self.f, "f_hat": self.f_hat, "b": self.b, "b_hat": self.b_hat}[which]
        fn = _gradient(exprs, self.size)
        k = t.shape[0]
        with np.errstate(all="ignore"):
            raw = fn(*np.asarray(x, dtype=float).T, np.asarray(t, dtype=float))
        cols = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (k,)) for v in raw])
        return cols.reshape(k, len(exprs), self.size)


def _columns(fn, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The values of a compiled list of expressions at the rows of x, shape (K, count)."""
    k = t.shape[0]
    with np.errstate(all="ignore"):
        raw = fn(*np.asarray(x, dtype=float).T, np.asarray(t, dtype=float))
    return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (k,)) for v in raw])


@lru_cache(maxsize=32)
def _compiled(exprs: tuple[sp.Expr, ...], size: int):
    # with common subexpressions eliminated: the definitions (an arm's mass matrix) are
    # substituted into every f_i and b_ij, and computed once per call this way
    return sp.lambdify((*state_symbols(size), T), list(exprs), modules="numpy", cse=True)


@lru_cache(maxsize=32)
def _gradient(exprs: tuple[sp.Expr, ...], size: int):
    states = state_symbols(size)
    return sp.lambdify((*states, T), [state_gradient(e, s) for e in exprs for s in states],
                       modules="numpy", cse=True)


def _reference_states(references, order, t: np.ndarray) -> tuple[np.ndarray, list]:
    """x_ref (K, N) and each channel's y_d_i^(0..n_i) (K, n_i + 1) at the times t."""
    tables = [ref.evaluate(t) for ref in references]
    return np.concatenate([tab[:, :n] for tab, n in zip(tables, order)], axis=1), tables


def _grid(profile, filt, t_final: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The single-input tube's grid for one reaching profile, and the envelope on it
    (:func:`smcde.analysis.feasibility_tube.transient_mismatch`)."""
    times, levels = profile
    horizon = min(t_final, float(times[-1]) + 40.0 * filt.time_constant + 10.0 * ts)
    step = horizon / 2000.0 if filt.fastest == 0 else min(horizon / 2000.0,
                                                          filt.fastest / 10.0)
    grid = np.linspace(0.0, horizon, int(min(math.ceil(horizon / step), 20_000)) + 1)
    env = np.where(grid <= times[-1], np.interp(grid, times, levels), levels[-1])
    return grid, env


class _Sampled:
    """Running maxima of the tube's sampled quantities."""

    def __init__(self, m: int):
        self.mismatch = np.zeros(m)
        self.coupling = np.zeros(m)
        self.row_sum = np.zeros(m)
        self.e_abs = np.zeros((m, m))
        self.rcond, self.rcond_time = math.inf, math.nan
        self.points = 0
        self.finite = True

    def add(self, model: ChannelsModel, x: np.ndarray, t: np.ndarray, lo, hi,
            channel: int) -> None:
        """Sample the points x at the times t, the pass of ``channel``'s grid: its f and
        coupling sups (each channel's from its own passes, as in the single-input tube),
        rcond and E of every point."""
        i = channel
        for start in range(0, t.size, _BLOCK):
            xs, ts = x[start:start + _BLOCK], t[start:start + _BLOCK]
            gap, coupling, b_hat = model.differences(xs, ts)
            self.points += ts.size
            inverse, rc = inverse_rcond(b_hat)
            if not (np.all(np.isfinite(rc)) and (gap is None or np.all(np.isfinite(gap)))
                    and (coupling is None or np.all(np.isfinite(coupling)))):
                self.finite = False
                return
            k = int(np.argmin(rc))
            if rc[k] < self.rcond:
                self.rcond, self.rcond_time = float(rc[k]), float(ts[k])
            if gap is not None:
                self.mismatch[i] = max(self.mismatch[i], float(np.abs(gap[:, i]).max()))
            regular = rc > 0
            if coupling is not None:
                with np.errstate(over="ignore"):
                    self.coupling[i] = max(self.coupling[i],
                                           float(box_sup(coupling[:, i, :], lo, hi).max()))
                if regular.any():  # E = B B_hat^-1 - I = (B - B_hat) B_hat^-1
                    with np.errstate(all="ignore"):
                        e = np.abs(coupling[regular] @ inverse[regular])
                    self.e_abs = np.maximum(self.e_abs, e.max(axis=0))
                    self.row_sum = np.maximum(self.row_sum, e.sum(axis=2).max(axis=0))
            if not (np.all(np.isfinite(self.mismatch)) and np.all(np.isfinite(self.coupling))):
                self.finite = False
                return


def channels_feasibility_report(problem: ChannelsProblem) -> ChannelsFeasibilityReport:
    """Feasibility of a multi-input scenario's reference under its input limits, per
    channel and per input, for the controller that runs (see the module docstring).

    :func:`smcde.feasibility` takes the scenario as well (it resolves it first).

    Parameters
    ----------
    problem : ChannelsProblem
        A resolved multi-input problem (:func:`smcde.model.channels.resolve_channels`).

    Returns
    -------
    ChannelsFeasibilityReport

    References
    ----------
    Eq. 1 per channel (u_req), Theorem 3.1 and Eq. 16 per channel (eta_i), Eqs. 2, 11
    and 14 per channel with B_hat v = w (docs/many-inputs.md).

    Examples
    --------
    >>> import smcde
    >>> from smcde.model.channels import resolve_channels
    >>> from smcde.scenario.channels import channels_from_dict
    >>> rep = channels_feasibility_report(resolve_channels(channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["2", "0.5"], ["0", "1"]],
    ...               "u_max": [1.0, 1.0]}, "reference": {"y_d": ["0.2*sin(t)", "0"]},
    ...     "controller": {"eta": [0.5, 0.5]}, "simulation": {"t_final": 4.0}})))
    >>> rep.classification, round(rep.inputs[0].required_u_max, 4)   # 0.2 cos(t) / 2
    ('FEASIBLE', 0.1)
    """
    instance("problem", problem, ChannelsProblem,
             what="a resolved multi-input problem (smcde.feasibility takes a scenario too)")
    sc = problem.scenario
    if sc.law_code != Law.SMC or sc.compensation_code not in (Compensation.PAPER,
                                                              Compensation.NONE):
        # the bands below are those of Eq. 14 with Eq. 11 (eta_i sw, lambda_i): another law
        # or compensation would be reported on the wrong controller
        key, value = ("controller.law", sc.law) if sc.law_code != Law.SMC else \
            ("controller.compensation", sc.compensation)
        raise ScenarioError(Finding(key, (
            f"= {value!r}: the multi-input feasibility report analyses law = \"smc\" with "
            'compensation = "paper" or "none" only')))
    with one_blas_thread():
        return _report(problem)


def _report(problem: ChannelsProblem) -> ChannelsFeasibilityReport:
    sc = problem.scenario
    m, order, size = sc.outputs, tuple(sc.order), sc.states
    offsets = sc.offsets
    lo, hi = np.array(sc.u_min, dtype=float), np.array(sc.u_max, dtype=float)
    t, ts, t_final = problem.t, problem.sample_time, float(problem.t[-1])
    model = ChannelsModel(problem)
    references = [Reference(tuple(sc.parsed["derivatives"][i])) for i in range(m)]
    x_ref = np.concatenate([problem.yd[i][:, :n] for i, n in enumerate(order)], axis=1)
    ydn = np.column_stack([problem.yd[i][:, n] for i, n in enumerate(order)])

    # 1. the need (true plant) and the controller's demand along the reference
    f, f_hat, b, b_hat = model.at(x_ref, t)
    rc_b, rc_hat = rcond_1(b), rcond_1(b_hat)
    regular_b = rc_b > 0
    regular_hat = rc_hat > 0
    big_d = np.abs(problem.d_fine).max(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        base = ydn - f
    u_need = _solve(b, base, regular_b)
    u_actual = _solve(b, base - problem.disturbance, regular_b)
    spread = np.abs(_inverse(b, regular_b)) @ big_d          # (K, m)
    with np.errstate(invalid="ignore"):
        need_lo, need_hi = u_need - spread, u_need + spread
    v_ref = _solve(b_hat, ydn - f_hat, regular_hat)
    undefined = ~(np.all(np.isfinite(u_need), axis=1) & np.all(np.isfinite(v_ref), axis=1))
    with np.errstate(invalid="ignore"):
        need_out = (need_hi > hi) | (need_lo < lo)
        actual_out = (u_actual > hi) | (u_actual < lo)
        ref_out = (v_ref > hi) | (v_ref < lo)
    with np.errstate(invalid="ignore", over="ignore"):  # undefined samples: NaN, skipped
        ref_mismatch = np.nan_to_num(
            np.array([finite_max(np.abs(f[:, i] - f_hat[:, i])) for i in range(m)]), nan=0.0)
        ref_coupling = np.nan_to_num(
            np.array([finite_max(box_sup(b[:, i, :] - b_hat[:, i, :], lo, hi))
                      for i in range(m)]), nan=0.0)

    # 2-3. the tube: the fixed point on the vector Delta
    filters = [surface_filter(c) for c in sc.c]
    l1 = [filt.l1 for filt in filters]
    e0 = [np.asarray(sc.x0[o:o + n], dtype=float) - problem.yd[i][0, :n]
          for i, (o, n) in enumerate(zip(offsets, order))]
    s0 = [float(np.dot(sc.c[i], e0[i])) for i in range(m)]
    mu = np.array(sc.mu, dtype=float)
    eta, k_gain = np.array(sc.eta, dtype=float), np.array(sc.k, dtype=float)
    phi = np.array(sc.boundary_layer, dtype=float)
    switching = sc.switching_code

    def band_of(i: int, delta: float) -> float:
        if not math.isfinite(delta):  # no tube: no band (and no inf - inf below)
            return math.inf
        return quasi_sliding_band(switching, eta[i], k_gain[i], phi[i], delta, ts)

    def target_of(i: int, delta: float) -> float:
        return max(2.0 * band_of(i, delta), mu[i] / (2.0 * l1[i][0]))

    def rate(i: int, delta: float):
        return lambda r: (eta[i] * switching_values(switching, r, phi[i]) + k_gain[i] * r
                          - delta)

    offsets_unit = tube_offsets(size)
    delta = big_d + ref_mismatch + ref_coupling
    sampled, radii, bounded, converged, rounds = _Sampled(m), None, True, False, 0
    for round_ in range(1, ROUNDS + 1):
        rounds = round_
        grids, envs = [], []
        for i in range(m):
            band = band_of(i, delta[i])
            profile = (reaching_envelope(s0[i], target_of(i, delta[i]), rate(i, delta[i]))
                       if math.isfinite(band) else None)
            if profile is None:
                bounded = False
                break
            grid, env = _grid(profile, filters[i], t_final, ts)
            grids.append(grid)
            envs.append(tube_radius(filters[i], env, float(grid[1]), e0[i]))
        if not bounded:
            break
        sampled = _Sampled(m)
        def radius_at(times: np.ndarray, i: int, grids=grids, envs=envs) -> np.ndarray:
            """Every channel's radius at the times (channel i's exact on its grid; the
            others' interpolated on theirs, their final radius after it)."""
            return np.concatenate([
                envs[j] if j == i and times is grids[i] else np.column_stack(
                    [np.interp(times, grids[j], envs[j][:, q]) for q in range(order[j])])
                for j in range(m)], axis=1)

        for i in range(m):
            rest = t[t > grids[i][-1]]
            passes = [grids[i]]
            if rest.size:  # the rest of the run, at most 4000 samples of it
                passes.append(rest[np.unique(np.linspace(0, rest.size - 1, min(
                    rest.size, 4000)).astype(int))])
            for times in passes:
                centre, _ = _reference_states(references, order, times)
                points = (centre[:, None, :] + radius_at(times, i)[:, None, :]
                          * offsets_unit[None]).reshape(-1, size)
                sampled.add(model, points, np.repeat(times, offsets_unit.shape[0]), lo, hi, i)
                if not sampled.finite:
                    break
            if not sampled.finite:
                break
        if not sampled.finite:
            bounded = False
            break
        radii = envs
        new = big_d + np.maximum(ref_mismatch, sampled.mismatch) + np.maximum(
            ref_coupling, sampled.coupling)
        settled_now = new <= delta * (1 + 1e-9) + 1e-12
        if np.all(settled_now):
            converged = True
            break
        # a channel whose Delta agrees with its tube keeps it (the single-input rule);
        # it moves again if the other channels' tubes make its sups grow
        delta = np.where(settled_now, delta, np.maximum(delta, new))
        if np.any(delta > eta):  # Delta only grows: that channel's condition fails anyway
            break
    if not bounded:
        delta = np.full(m, math.inf)
    # the bands and the transients need the fixed point; short of it Delta is a lower bound
    settled = delta if converged else np.full(m, math.inf)

    # 4. the law on the bands, per input (first order around v_ref)
    bands = np.array([band_of(i, settled[i]) for i in range(m)])
    e_bands = np.array([l1[i][0] * bands[i] for i in range(m)])
    rows_lo, rows_hi = np.full((len(t), m), np.nan), np.full((len(t), m), np.nan)
    if np.all(np.isfinite(bands)):
        half = _band_half(model, problem, x_ref, t, v_ref, bands, l1, filters)
        spread_v = np.abs(_inverse(b_hat, regular_hat)) @ half[..., None]
        rows_lo, rows_hi = v_ref - spread_v[..., 0], v_ref + spread_v[..., 0]

    # 5. the transient from the first sample, and 6. the time to accuracy
    transient = _transients(problem, model, references, filters, l1, e0, s0, settled, bands,
                            e_bands, target_of, lo, hi, x_ref, ydn)
    saturates = transient["first_out"] < math.inf

    # 7. the held loop
    radius, suggested_ts = _held_loop(problem, model, x_ref, ydn, v_ref)

    rcond_ref = float(np.nanmin(rc_hat)) if np.isfinite(rc_hat).any() else math.nan
    at_ref = float(t[int(np.nanargmin(rc_hat))]) if np.isfinite(rc_hat).any() else math.nan
    rcond_tube = sampled.rcond if bounded else math.nan
    rcond_time = at_ref if not (rcond_tube < rcond_ref) else sampled.rcond_time
    b_hat_ok = bool(rcond_ref >= RCOND_MIN and (not bounded or rcond_tube >= RCOND_MIN))

    channels = []
    for i in range(m):
        settle = transient["settle"][i]
        predicted = float(settle) if math.isfinite(settle) and not saturates else None
        channels.append(ChannelFeasibility(
            channel=i + 1, order=order[i], mu=float(mu[i]), eta=float(eta[i]),
            disturbance_bound=float(big_d[i]), f_mismatch=float(ref_mismatch[i]),
            f_mismatch_transient=float(sampled.mismatch[i]) if bounded else math.inf,
            coupling_reference=float(ref_coupling[i]),
            coupling_term=float(sampled.coupling[i]) if bounded else math.inf,
            coupling_row_sum=float(sampled.row_sum[i]) if bounded else math.inf,
            uncertainty_bound=float(delta[i]),
            eta_covers_uncertainty=bool(converged and eta[i] >= delta[i]),
            transient_tube_radius=(tuple(float(v) for v in radii[i].max(axis=0))
                                   if bounded and radii is not None
                                   else tuple(math.inf for _ in range(order[i]))),
            initial_sliding_variable=s0[i], quasi_sliding_band=float(bands[i]),
            band_error_bound=float(e_bands[i]), sample_time_fits=bool(e_bands[i] <= mu[i]),
            reaching_time=float(transient["reach"][i]), predicted_time_to_accuracy=predicted,
            reaching_fits=bool(predicted is not None and predicted <= t_final / 2)))
    inputs = []
    for j in range(m):
        v_min, v_max = -finite_max(-rows_lo[:, j]), finite_max(rows_hi[:, j])
        headroom = min(hi[j] - v_max, v_min - lo[j])
        inputs.append(InputFeasibility(
            input=j + 1, u_min=float(lo[j]), u_max=float(hi[j]),
            required_u_min=-finite_max(-need_lo[:, j]), required_u_max=finite_max(need_hi[:, j]),
            required_exceeds_limit_fraction=float(np.mean(need_out[:, j])),
            required_margin=_margin(need_lo[:, j], need_hi[:, j], lo[j], hi[j]),
            required_u_actual_min=-finite_max(-u_actual[:, j]),
            required_u_actual_max=finite_max(u_actual[:, j]),
            actual_exceeds_limit_fraction=float(np.mean(actual_out[:, j])),
            reference_demand_min=-finite_max(-v_ref[:, j]),
            reference_demand_max=finite_max(v_ref[:, j]),
            reference_demand_exceeds_fraction=float(np.mean(ref_out[:, j])),
            reference_demand_margin=_margin(v_ref[:, j], v_ref[:, j], lo[j], hi[j]),
            manifold_control_min=v_min, manifold_control_max=v_max,
            manifold_headroom=float(headroom),
            switching_fits=bool(v_max <= hi[j] and v_min >= lo[j]),
            initial_control=float(transient["v0"][j]),
            peak_transient_control=float(transient["peak"][j])))
    necessary = not (need_out.any() or actual_out.any())
    sufficient = (not undefined.any() and b_hat_ok and converged
                  and all(c.eta_covers_uncertainty and c.reaching_fits and c.sample_time_fits
                          for c in channels)
                  and all(u.switching_fits for u in inputs) and not saturates
                  and radius < 1.0)
    classification = (INFEASIBLE if not necessary else
                      FEASIBLE if sufficient else NOT_GUARANTEED)
    fields = dict(
        classification=classification, feasible=classification == FEASIBLE, verdict="",
        channels=tuple(channels), inputs=tuple(inputs),
        undefined_fraction=float(np.mean(undefined)),
        rcond_reference=rcond_ref, rcond_tube=float(rcond_tube), rcond_time=rcond_time,
        b_hat_invertible=b_hat_ok,
        rcond_b_reference=float(np.nanmin(rc_b)) if np.isfinite(rc_b).any() else math.nan,
        coupling_matrix=tuple(tuple(float(v) for v in row) for row in sampled.e_abs)
        if bounded else tuple(tuple(math.inf for _ in range(m)) for _ in range(m)),
        tube_bounded=bool(bounded), tube_converged=bool(converged),
        tube_points=int(sampled.points), tube_rounds=rounds,
        transient_saturates=bool(saturates),
        transient_saturation_time=(float(transient["first_out"]) if saturates else None),
        transient_saturation_input=transient["input"] if saturates else None,
        sampled_loop_radius=float(radius), sampled_loop_stable=bool(radius < 1.0),
        suggested_sample_time=suggested_ts,
        t=problem.t, reference_demand=_frozen(v_ref), required_u=_frozen(u_need))
    fields["verdict"] = channels_verdict(fields, problem, t[undefined])
    return ChannelsFeasibilityReport(**fields)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _margin(low: np.ndarray, high: np.ndarray, lo: float, hi: float) -> float:
    """min over t of the distance of [low, high] to the nearer limit (negative: outside)."""
    return float(min(hi - finite_max(high), -finite_max(-low) - lo))


def _band_half(model: ChannelsModel, problem: ChannelsProblem, x: np.ndarray, t: np.ndarray,
               v: np.ndarray, bands: np.ndarray, l1, filters) -> np.ndarray:
    """Half-width of w_i on the bands, (K, m): eta_i sw(band_i), (l1_i[n_i] + k_i) band_i,
    and to first order the change of f_hat_i and of (B_hat v)_i with the state, each state
    within its band error l1_j[q] band_j (the single-input
    :meth:`~smcde.analysis.feasibility_law.ControllerDemand.band_terms`, per channel)."""
    sc = problem.scenario
    m, order = sc.outputs, sc.order
    reach = np.concatenate([l1[j][:order[j]] * bands[j] for j in range(m)])   # (N,)
    grad_f = model.gradients(x, t, "f_hat")                               # (K, m, N)
    grad_b = model.gradients(x, t, "b_hat").reshape(len(t), m, m, -1)   # (K, m, m, N)
    grad_bv = np.einsum("kijq,kj->kiq", grad_b, np.nan_to_num(v))
    slopes = np.abs(grad_f) + np.abs(grad_bv)
    slopes = np.where(np.isfinite(slopes), slopes, np.nan)
    half = slopes @ reach
    for i in range(m):
        sw = (1.0 if sc.switching_code == sc.switching_code.SIGN else
              float(switching_values(sc.switching, bands[i], sc.boundary_layer[i])))
        half[:, i] += sc.eta[i] * sw + (l1[i][order[i]] + sc.k[i]) * bands[i]
    return half


def _transients(problem, model, references, filters, l1, e0, s0, delta, bands, e_bands,
                target_of, lo, hi, x_ref, ydn) -> dict:
    """v along the two comparison transients of every channel (all slowest, all fastest:
    |s_i| comes down at eta_i sw + k_i |s_i| -+ Delta_i), lambda = 0, on one grid; exact
    while channel i reaches, w_i on its band afterwards (the single-input
    :func:`~smcde.analysis.feasibility_law.predicted_transients`); and v(0), the
    controller's first sample."""
    sc = problem.scenario
    m, order, ts = sc.outputs, sc.order, problem.sample_time
    t_final = float(problem.t[-1])
    eta, k_gain, phi = sc.eta, sc.k, sc.boundary_layer
    switching = sc.switching_code
    mu = np.array(sc.mu, dtype=float)
    # v(0): the law at x0 with lambda = 0 (what the controller's first sample computes)
    x0 = np.asarray(sc.x0, dtype=float)[None, :]
    _, fh0, _, bh0 = model.at(x0, np.zeros(1))
    w0 = np.empty((1, m))
    for i in range(m):
        lower = sum(sc.c[i][j - 1] * e0[i][j] for j in range(1, order[i]))
        sw = float(switching_values(switching, s0[i], phi[i]))
        w0[0, i] = -lower + ydn[0, i] - fh0[0, i] - eta[i] * sw - k_gain[i] * s0[i]
    v0 = _solve(bh0, w0, rcond_1(bh0) > 0)[0]
    peak = np.abs(v0)
    first_out, which = (0.0, int(np.argmax(np.maximum(v0 - hi, lo - v0))) + 1) if np.any(
        (v0 > hi) | (v0 < lo)) else (math.inf, None)
    if not np.all(np.isfinite(v0)):  # B_hat(x0) singular: no first command
        first_out, which = 0.0, None
    reach = np.full(m, math.inf)
    settle = np.full(m, math.inf)
    if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(bands))):
        return dict(v0=v0, peak=peak, first_out=first_out, input=which, reach=reach,
                    settle=settle)
    profiles = []
    for i in range(m):
        target = target_of(i, delta[i])
        pair = []
        for sign in (+1.0, -1.0):
            pair.append(comparison_profile(s0[i], target, lambda r, i=i, sign=sign: (
                eta[i] * switching_values(switching, r, phi[i]) + k_gain[i] * r
                + sign * delta[i])))
        profiles.append(pair)
        reach[i] = pair[1][2]
    ends = [reach[i] if math.isfinite(reach[i]) else t_final for i in range(m)]
    horizon = min(t_final, max(ends[i] + 40.0 * filters[i].time_constant for i in range(m))
                  + 10.0 * ts)
    step = horizon / 2000.0
    fastest = [f.fastest for f in filters if f.fastest > 0]
    if fastest:
        step = min(step, min(fastest) / 10.0)
    count = int(min(math.ceil(horizon / step), 20_000)) + 1
    grid = np.linspace(0.0, horizon, count)
    xr, tables = _reference_states(references, order, grid)
    ydn_grid = np.column_stack([tables[i][:, n] for i, n in enumerate(order)])
    settle = np.array([0.0 if mu[i] - e_bands[i] > 0 else math.inf for i in range(m)])
    for case in (0, 1):
        outs, slides = [], []
        for i in range(m):
            times, levels, t_reach = profiles[i][case]
            tail = 0.0 if math.isfinite(t_reach) else levels[-1]
            s = np.sign(s0[i]) * np.where(grid <= times[-1], np.interp(grid, times, levels),
                                          tail)
            outs.append((s, filter_response(filters[i], s, grid[1], e0[i][: order[i] - 1])))
            slides.append(grid >= t_reach)
        x = np.concatenate([out[:, :order[i]] for i, (_, out) in enumerate(outs)], axis=1)
        x = xr + x
        _, fh, _, bh = model.at(x, grid)
        centre = np.empty((count, m))
        for i, (s, out) in enumerate(outs):
            reaching_terms = eta[i] * switching_values(switching, s, phi[i]) + k_gain[i] * s
            centre[:, i] = -out[:, order[i]] + ydn_grid[:, i] - fh[:, i] - np.where(
                slides[i], 0.0, reaching_terms)
        regular = rcond_1(bh) > 0
        v_c = _solve(bh, centre, regular)
        half = _band_half(model, problem, x, grid, v_c, bands, l1, filters)
        half = np.where(np.column_stack(slides), half, 0.0)
        spread = (np.abs(_inverse(bh, regular)) @ half[..., None])[..., 0]
        v_lo, v_hi = v_c - spread, v_c + spread
        peak = np.maximum(peak, [finite_max(np.maximum(np.abs(v_lo[:, j]), np.abs(v_hi[:, j])))
                                 for j in range(m)])
        with np.errstate(invalid="ignore"):
            outside = (v_hi > hi) | (v_lo < lo) | ~np.isfinite(v_c)
        rows = np.flatnonzero(outside.any(axis=1))
        if rows.size and float(grid[rows[0]]) < first_out:
            first_out = float(grid[rows[0]])
            which = int(np.argmax(outside[rows[0]])) + 1
        for i, (_, out) in enumerate(outs):
            late = np.flatnonzero(~(np.abs(out[:, 0]) <= mu[i] - e_bands[i]))
            if late.size and late[-1] == count - 1:
                settle[i] = math.inf
            elif late.size:
                settle[i] = max(settle[i], float(grid[late[-1] + 1]))
    return dict(v0=v0, peak=peak, first_out=first_out, input=which, reach=reach,
                settle=settle)


def held_radius(c_rows, order, jac_f: np.ndarray, b: np.ndarray, feedback: np.ndarray,
                ts: float) -> float:
    """rho(M_zz) of the held linear loop of all channels at one point of the reference.

    xi' = A xi + G u (A the stacked chains, the row of y_i^(n_i) = jac_f[i]; G = B at the
    chains' tops), u_k = -feedback xi_k held over Ts: xi_{k+1} = M xi_k, M = Phi - Gamma
    feedback; in the coordinates (z, s), z_i = (e_i, .., e_i^(n_i - 2)) and s_i = c_i .
    xi_i held in its band, M_zz[a, b'] = M[a, b'] - M[a, top_j] c_j[q] for b' the q-th
    state of channel j (the single-input
    :func:`~smcde.analysis.feasibility_sampled.held_surface_radius`, per block).
    """
    size, m = jac_f.shape[1], len(order)
    a = np.zeros((size, size))
    g = np.zeros((size, m))
    z_index, tops, at = [], [], 0
    for i, n in enumerate(order):
        for q in range(n - 1):
            a[at + q, at + q + 1] = 1.0
        a[at + n - 1] += jac_f[i]
        g[at + n - 1] = b[i]
        tops.append(at + n - 1)
        z_index += [(at + q, i, q) for q in range(n - 1)]
        at += n
    if not z_index:
        return 0.0
    aug = np.zeros((size + m, size + m))
    aug[:size, :size], aug[:size, size:] = a * ts, g * ts
    big = expm(aug)
    phi, gamma = big[:size, :size], big[:size, size:]
    full = phi - gamma @ feedback
    rows = [p for p, _, _ in z_index]
    m_zz = np.empty((len(rows), len(rows)))
    for col, (p, j, q) in enumerate(z_index):
        m_zz[:, col] = full[rows, p] - full[rows, tops[j]] * c_rows[j][q]
    return float(np.max(np.abs(np.linalg.eigvals(m_zz))))


def _held_loop(problem, model, x_ref, ydn, v_ref) -> tuple[float, float | None]:
    """The largest rho(M_zz) at :data:`LOOP_POINTS` samples of the reference, with the
    Jacobians of f + B u and of the law's w - B_hat v along it (u = v_ref there); and
    when it is >= 1, half the largest sample time that makes it < 1 (None: none found)."""
    sc = problem.scenario
    m, order, size = sc.outputs, sc.order, sc.states
    pick = np.unique(np.linspace(0, problem.t.size - 1, LOOP_POINTS).astype(int))
    t, x, v = problem.t[pick], x_ref[pick], np.nan_to_num(v_ref[pick])
    u = np.clip(v, sc.u_min, sc.u_max)
    _, _, b, b_hat = model.at(x, t)
    jf = model.gradients(x, t, "f") + np.einsum(
        "kijq,kj->kiq", model.gradients(x, t, "b").reshape(len(t), m, m, size), u)
    jh = model.gradients(x, t, "f_hat") + np.einsum(
        "kijq,kj->kiq", model.gradients(x, t, "b_hat").reshape(len(t), m, m, size), v)
    lower = np.zeros((m, size))
    for i, (o, n) in enumerate(zip(sc.offsets, order)):
        c = np.asarray(sc.c[i], dtype=float)
        lower[i, o + 1:o + n] += c[:n - 1]      # sum_{j=1}^{n-1} c_j e^(j)
        lower[i, o:o + n] += sc.k[i] * c        # k s
    rows = []
    for r in range(len(t)):
        jac_f = np.nan_to_num(jf[r], nan=0.0, posinf=0.0, neginf=0.0)
        jac_h = np.nan_to_num(jh[r], nan=0.0, posinf=0.0, neginf=0.0)
        if not (np.all(np.isfinite(b[r])) and rcond_1(b_hat[r][None])[0] > 0):
            continue
        rows.append((jac_f, b[r], np.linalg.solve(b_hat[r], jac_h + lower)))

    def radius(step: float) -> float:
        return max((held_radius(sc.c, order, jf_r, b_r, fb, step) for jf_r, b_r, fb in rows),
                   default=0.0)

    ts = problem.sample_time
    rho = radius(ts)
    if rho < 1.0:
        return rho, None
    # as the single-input check: half the largest stable sample time, when there is one
    fastest = max(float(np.max(np.abs(np.roots(np.asarray(c, dtype=float)[::-1]))))
                  for c in sc.c if len(c) > 1)
    tiny = 1e-3 / fastest
    if not tiny < ts or radius(tiny) >= 1.0:
        return rho, None
    good, bad = tiny, ts
    for _ in range(30):   # geometric bisection (feasibility_sampled._boundary)
        mid = math.sqrt(good * bad)
        good, bad = (mid, bad) if radius(mid) < 1.0 else (good, mid)
    return rho, 0.5 * good
