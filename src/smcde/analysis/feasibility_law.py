"""The controller's demand v of Eq. 14 along the reference and along predicted transients.

Used by :func:`smcde.analysis.feasibility.feasibility` (conditions 3 and 4 there): v with
lambda = 0, on the quasi-sliding band (feed-forward, switching, and the band's share
of the -c_i e^(i), f_hat and k s terms, bounded with the L1 gains of
:mod:`smcde.analysis.feasibility_bounds`), and along two comparison transients in which
|s| comes down at the worst-case slowest and fastest rates. v itself (and v_eq, the
centre of the band) is the controller's own arithmetic at the predicted states
(:func:`smcde.control.arithmetic.law_along`); the band's half-width is this module's.
"""

from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numpy as np
import sympy as sp

from ..control.arithmetic import law_along
from ..model.controller_inputs import controller_config, nominal_row
from ..model.problem import Problem
from ..scenario.codes import Switching
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, state_gradient, state_symbols
from .feasibility_bounds import (
    comparison_profile,
    filter_response,
    surface_filter,
    switching_values,
)

__all__ = ["ControllerDemand", "Transients", "compiled", "on_grid", "finite_max",
           "nominal_controller", "law_at", "predicted_transients"]

_NOMINAL: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def nominal_controller(problem: Problem):
    """(ControllerConfig, ControllerRow) of the problem's own controller, made once per
    problem for the report's calls of :func:`~smcde.control.arithmetic.law_along` (read,
    never written)."""
    found = _NOMINAL.get(problem)
    if found is None:
        found = _NOMINAL[problem] = (controller_config(problem), nominal_row(problem))
    return found


def law_at(problem: Problem, t: np.ndarray, yd: np.ndarray, x: np.ndarray, w: np.ndarray,
           *, reaching: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """e, s and v of the problem's own law at the rows of x (N, n), lambda = 0, xi = 0,
    the super-twisting integral at w (N,): :func:`~smcde.control.arithmetic.law_along`.

    The arrays are passed as fresh writeable C arrays, so every call runs one compiled
    specialisation (a read-only table would compile and load another)."""
    config, row = nominal_controller(problem)
    rows = np.array(t, dtype=float).shape[0]
    return law_along(config, row, np.array(t, dtype=float), np.array(yd, dtype=float),
                     np.array(x, dtype=float), np.array(w, dtype=float), np.zeros(rows),
                     reaching)


def compiled(expr: sp.Expr, n: int):
    """``expr`` as a NumPy function of (x1, ..., xn, t)."""
    return numpy_function(expr, (*state_symbols(n), T))


def on_grid(fn, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """fn at the rows of x (N, n) and times t (N,); non-finite where undefined."""
    with np.errstate(all="ignore"):
        values = np.asarray(fn(*x.T, t), dtype=float)
    return np.broadcast_to(values, t.shape).astype(float)


def finite_max(a: np.ndarray) -> float:
    """max over the finite entries, NaN if there are none."""
    finite = a[np.isfinite(a)]
    return float(np.max(finite)) if finite.size else float("nan")


class ControllerDemand:
    """The controller's v of Eq. 14 with lambda = 0, and its share on the band.

    Parameters
    ----------
    problem : Problem
    s_band : float
        The quasi-sliding band |s| <= s_band (finite).
    """

    def __init__(self, problem: Problem, s_band: float):
        ctrl, n = problem.scenario.controller, problem.order
        self.n, self.ctrl, self.b_hat = n, ctrl, problem.controller.b_hat
        self.filt = surface_filter(ctrl.c)
        self.problem = problem
        self.grad = [compiled(state_gradient(problem.f_hat, x), n) for x in state_symbols(n)]
        self.s_band = s_band
        self.sw_band = (1.0 if ctrl.switching_code == Switching.SIGN else
                        float(switching_values(ctrl.switching, s_band, ctrl.boundary_layer)))

    def band_terms(self, x: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Bound on the k s, sum c_i e^(i) and f_hat(x) - f_hat(y_d) terms of M.

        With |s| <= s_band, |e^(j)| <= l1[j] s_band and |sum c_i e^(i)| <= l1[n] s_band
        (:class:`~smcde.analysis.feasibility_bounds.SurfaceFilter`); f_hat changes by at
        most sum_j |df_hat/dx_j| |e^(j-1)| to first order. Shape (N,).
        """
        l1, sb = self.filt.l1, self.s_band
        total = np.full(t.shape, (l1[self.n] + self.ctrl.k) * sb)
        for j, g in enumerate(self.grad):
            slope = np.abs(on_grid(g, x, t))
            # where f_hat has no finite slope the band cannot be bounded: NaN, which the
            # ranges skip (those samples are reported as undefined or unbounded)
            total = total + np.where(np.isfinite(slope), slope, np.nan) * l1[j] * sb
        return total

    def demand(self, x: np.ndarray, t: np.ndarray, yd: np.ndarray, *, reaching: bool
               ) -> tuple[np.ndarray, np.ndarray]:
        """(s, v) of the controller's own law at the rows of x, lambda = 0
        (:func:`law_at`); ``reaching=False``: v_eq, the law without its reaching terms."""
        _, s, v = law_at(self.problem, t, yd, x, np.zeros(t.shape[0]), reaching=reaching)
        return s, v

    def envelope(self, v_eq: np.ndarray, x: np.ndarray, t: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(v_low, v_high) on the band, around the law's v_eq (:meth:`demand`)."""
        half = (self.ctrl.eta * self.sw_band + self.band_terms(x, t)) / abs(self.b_hat)
        return v_eq - half, v_eq + half


class Transients(NamedTuple):
    """What the two comparison transients predict.

    Attributes
    ----------
    reaching_time : float
        Slowest case: time for |s| to come down to the reaching level (inf: never).
    peak_control : float
        max |v| along both.
    first_outside : float
        First time v leaves [u_min, u_max] on either (inf: never).
    time_to_accuracy : float
        Last time |e| > mu - band bound, plus one grid step, over both (inf: not
        within the horizon, or the band alone exceeds mu).
    side : str or None
        Which limit v leaves first: ``"u_max"`` (above) or ``"u_min"`` (below).
    """

    reaching_time: float
    peak_control: float
    first_outside: float
    time_to_accuracy: float
    side: str | None = None


def predicted_transients(problem: Problem, law: ControllerDemand, s0: float, e0: np.ndarray,
                         delta: float, target: float, e_band: float) -> Transients:
    """v and e along the comparison transients, lambda = 0.

    |s| follows d|s|/dt = -(eta sw(|s|) + k |s| -+ Delta) from |s(0)| down to
    ``target`` (the slowest and the fastest reaching any admissible d allows), then
    stays on the band; e is s through the surface filter from e(0); v is Eq. 14 at the
    states x = y_d + e of that trajectory (the controller's own arithmetic, which
    computes s from x), exact while reaching and with the band envelope around its
    v_eq afterwards.
    """
    ctrl, n, filt = law.ctrl, law.n, law.filt
    t_final, mu = float(problem.t[-1]), float(problem.scenario.reference.mu)
    switching, phi, eta, k = ctrl.switching_code, ctrl.boundary_layer, ctrl.eta, ctrl.k

    def rate(sign: float):
        return lambda r: eta * switching_values(switching, r, phi) + k * r + sign * delta

    profiles = [comparison_profile(s0, target, rate(+1.0)),
                comparison_profile(s0, target, rate(-1.0))]
    reach = profiles[1][2]
    end = reach if math.isfinite(reach) else t_final
    horizon = min(t_final, end + 40.0 * filt.time_constant + 10.0 * problem.sample_time)
    step = horizon / 2000.0
    if filt.fastest > 0:
        step = min(step, filt.fastest / 10.0)
    count = int(min(math.ceil(horizon / step), 20_000)) + 1
    grid = np.linspace(0.0, horizon, count)
    yd = problem.reference.evaluate(grid)
    lo, hi = problem.plant.u_min, problem.plant.u_max
    level = mu - e_band
    peak, first_out, settle = 0.0, math.inf, (0.0 if level > 0 else math.inf)
    side = None
    for times, levels, t_reach in profiles:
        tail = 0.0 if math.isfinite(t_reach) else levels[-1]
        s = np.sign(s0) * np.where(grid <= times[-1], np.interp(grid, times, levels), tail)
        out = filter_response(filt, s, grid[1], e0[: n - 1])
        x = yd[:, :n] + out[:, :n]
        _, v_eq = law.demand(x, grid, yd, reaching=False)
        v_lo, v_hi = law.envelope(v_eq, x, grid)
        _, exact = law.demand(x, grid, yd, reaching=True)
        reaching = grid < t_reach
        v_lo, v_hi = np.where(reaching, exact, v_lo), np.where(reaching, exact, v_hi)
        peak = max(peak, finite_max(np.maximum(np.abs(v_lo), np.abs(v_hi))))
        outside = np.flatnonzero((v_hi > hi) | (v_lo < lo))
        if outside.size and float(grid[outside[0]]) < first_out:
            first_out = float(grid[outside[0]])
            side = "u_max" if v_hi[outside[0]] > hi else "u_min"
        late = np.flatnonzero(~(np.abs(out[:, 0]) <= level))
        if late.size and late[-1] == count - 1:
            settle = math.inf
        elif late.size:
            settle = max(settle, float(grid[late[-1] + 1]))
    return Transients(reach, peak, first_out, settle, side)
