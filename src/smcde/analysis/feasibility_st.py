"""Feasibility conditions of the super-twisting law (``controller.law = "super-twisting"``).

The necessary condition on the limits (u_req inside [u_min, u_max]) does not depend
on the law and is computed by :func:`smcde.analysis.feasibility.feasibility`. For the
super-twisting law it adds:

- the gain condition of Levant (1993, Int. J. Control 58, Theorem 3 as usually
  quoted): with |Delta'| <= L, k2 > L and k1^2 >= 4 L (k2 + L) / (k2 - L) give
  finite-time convergence of s. L is known here only when the controller's model is
  exact (f_hat = f, b_hat = b): then Delta = d and L = max |d'| over the run; with a
  model error the derivative of (f - f_hat) + (b - b_hat) u is not bounded by the
  report, and the condition is reported as not shown. The recommended gains the
  defaults use (k1 = 1.5 sqrt L, k2 = 1.1 L) do not satisfy this conservative
  condition; the benchmark shows they track well anyway, and the report says which
  holds, not what works.
- the demand while sliding: once s = 0, w -> -Delta and v = (y_d^(n) - f_hat +/-
  Delta) / b_hat, which must lie inside the limits;
- the predicted transient (:func:`predicted_super_twisting`): with the exact model and
  the input unsaturated, s follows the sampled law's own recursion
  s_{k+1} = s_k + Ts (-k1 |s_k|^(1/2) sign(s_k) + w_k - k s_k + Delta_k),
  w_{k+1} = w_k - Ts k2 sign(s_k), from s(0) and w_0 = 0, for Delta = +D_max, -D_max
  and the scenario's own d(t); e is s through the surface filter and v is the law on
  that path. The recursion, v and the demand while sliding are the controller's own
  arithmetic (:mod:`smcde.control.arithmetic`). Where v leaves the limits the
  transient saturates: Levant's condition (stated for an unsaturated input) then says
  nothing about convergence, and the integral w keeps integrating (windup:
  :func:`windup_sentence`).

Reaching time and the sampled band are not bounded for super-twisting, so the report
never calls a super-twisting run FEASIBLE; it is NOT GUARANTEED at best, and the
verdict says so.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.arithmetic import sliding_recursion
from ..model.problem import Problem
from ..scenario.codes import Compensation
from .feasibility_bounds import filter_response, surface_filter
from .feasibility_law import finite_max, law_at, nominal_controller

__all__ = ["super_twisting_fields", "super_twisting_sentences", "predicted_super_twisting",
           "sliding_demand", "windup_sentence"]

#: samples of the predicted transient at most (the start of the run beyond that)
MAX_STEPS = 200_000


def predicted_super_twisting(problem: Problem, s0: float, delta: float) -> dict:
    """The super-twisting law along its predicted transients (module docstring).

    Returns
    -------
    dict
        ``first_outside`` (s, inf: never), ``side`` (``"u_max"``/``"u_min"``/None),
        ``peak`` (max |v|), ``fraction`` (largest share of samples with v outside; the
        prediction ignores the saturation, so a run can saturate longer),
        ``envelope`` ((times, levels): max |s| over the three cases, for the tube).
    """
    ctrl, n = problem.scenario.controller, problem.order
    steps = min(problem.t.size, MAX_STEPS)
    grid, ts = problem.t[:steps], float(problem.sample_time)
    yd = problem.yd[:steps]
    filt = surface_filter(ctrl.c)
    e0 = problem.plant.x0 - yd[0, :n]
    config, row = nominal_controller(problem)
    lo, hi = problem.plant.u_min, problem.plant.u_max
    out = dict(first_outside=math.inf, side=None, peak=0.0, fraction=0.0)
    levels = np.zeros(steps)
    for pert in (np.full(steps, delta), np.full(steps, -delta),
                 np.array(problem.disturbance[:steps], dtype=float)):  # one specialisation
        s, w = sliding_recursion(config, row, float(s0), pert)
        levels = np.maximum(levels, np.abs(s))
        path = filter_response(filt, s, ts, e0[: n - 1])
        _, _, v = law_at(problem, grid, yd, yd[:, :n] + path[:, :n], w)
        outside = ~((v >= lo) & (v <= hi))
        out["peak"] = max(out["peak"], finite_max(np.abs(v)))
        out["fraction"] = max(out["fraction"], float(np.mean(outside)))
        first = np.flatnonzero(outside)
        if first.size and grid[first[0]] < out["first_outside"]:
            out["first_outside"] = float(grid[first[0]])
            out["side"] = "u_max" if not v[first[0]] <= hi else "u_min"
    out["envelope"] = (grid, levels)
    return out


def sliding_demand(problem: Problem, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """v of the law on the reference (e = 0, s = 0) with w = -Delta sign(b_hat) and with
    w = +Delta sign(b_hat): the demand once sliding, w having absorbed Delta = -+ delta
    (the controller's own arithmetic, :func:`~smcde.analysis.feasibility_law.law_at`)."""
    t, yd, n = problem.t, problem.yd, problem.order
    w = delta * np.sign(problem.controller.b_hat)
    _, _, v_lo = law_at(problem, t, yd, yd[:, :n], np.full(t.size, -w))
    _, _, v_hi = law_at(problem, t, yd, yd[:, :n], np.full(t.size, w))
    return v_lo, v_hi


def super_twisting_fields(problem: Problem, delta: float, s0: float, v0: float,
                          exact_model: bool, predicted: dict) -> dict:
    """The report's fields for the super-twisting law (overriding the Eq. 14 ones).

    ``s0`` and ``v0`` are s and v of the controller's first sample (w = 0);
    ``predicted`` is :func:`predicted_super_twisting`; the demand while sliding is
    :func:`sliding_demand`.
    """
    plant = problem.plant
    gains = problem.controller.gains
    k1, k2 = gains["k1"], gains["k2"]
    lo, hi = plant.u_min, plant.u_max
    step = problem.sample_time / problem.substeps / 2
    rate = float(np.max(np.abs(np.diff(problem.d_fine)))) / step \
        if problem.d_fine.size > 1 else 0.0
    lip = rate if exact_model else math.nan
    gain_ok = bool(exact_model and k2 > lip and k1 ** 2 >= 4 * lip * (k2 + lip) / (k2 - lip))
    v_lo, v_hi = sliding_demand(problem, delta)
    v_min = -finite_max(-np.minimum(v_lo, v_hi))
    v_max = finite_max(np.maximum(v_lo, v_hi))
    starts_outside = not lo <= v0 <= hi
    first = 0.0 if starts_outside else predicted["first_outside"]
    saturates = bool(math.isfinite(first))
    side = ("u_max" if v0 > hi else "u_min") if starts_outside else predicted["side"]
    return dict(
        law="super-twisting", super_twisting_rate_bound=lip,
        super_twisting_gain_condition=gain_ok, eta_covers_uncertainty=gain_ok,
        manifold_control_min=v_min, manifold_control_max=v_max, band_control_terms=0.0,
        manifold_headroom=min(hi - v_max, v_min - lo), switching_demand=0.0,
        peak_nominal_control=max(abs(v_min), abs(v_max)),
        switching_fits=bool(v_max <= hi and v_min >= lo),
        initial_sliding_variable=s0, initial_control=float(v0),
        peak_transient_control=max(abs(float(v0)), predicted["peak"]),
        transient_saturation_time=first if saturates else None,
        transient_saturates=saturates, transient_saturation_side=side if saturates else None,
        predicted_saturated_fraction=max(predicted["fraction"], float(starts_outside)
                                         / max(problem.t.size, 1)),
        saturation_recovery_guaranteed=not saturates,
        reaching_time=math.inf, predicted_time_to_accuracy=None, reaching_fits=False,
        quasi_sliding_band=math.nan, band_error_bound=math.nan, sample_time_fits=False)


def windup_sentence(r: dict, problem: Problem) -> str | None:
    """The windup warning when a saturated transient meets the integral state w."""
    if not r.get("windup_risk"):
        return None
    comp, g = problem.scenario.controller.compensation_code, problem.controller.gains
    k_aw = g["antiwindup_gain"]
    when = (f"Windup: the predicted transient saturates from t = "
            f"{r['transient_saturation_time']:.3g} s while the integral w")
    if comp == Compensation.BACK_CALCULATION:
        return (f"{when} is pulled by k_aw b_hat (u - v) with k_aw = {k_aw:.4g} 1/s, "
                f"which loads w with the deficit and unwinds only at k2 = {g['k2']:.4g} per "
                "second; compensation = \"clamping\" stops the integration instead.")
    return (f"{when} integrates -k2 sign(s) unchecked (compensation = \"{comp}\" does not act "
            "on w); compensation = \"clamping\" stops that integration.")


def super_twisting_sentences(r: dict, problem: Problem, limits: str
                             ) -> tuple[list[str], list[str]]:
    """(failing, holding) sentences of the super-twisting conditions, with their numbers."""
    g = problem.controller.gains
    k1, k2, lip = g["k1"], g["k2"], r["super_twisting_rate_bound"]
    fail, hold = [], []
    saturates = r["transient_saturates"]
    if math.isnan(lip):
        fail.append(f"The model is not exact (max|f - f_hat| = {r['f_mismatch']:.4g}, "
                    f"|b - b_hat| max|u| = {r['b_mismatch_term']:.4g}): L is unknown and "
                    "Levant's gain condition is not shown.")
    else:
        need = 4 * lip * (k2 + lip) / (k2 - lip) if k2 > lip else math.inf
        text = (f"Levant's condition with L = max|d'| = {lip:.4g}: k2 = {k2:.4g} "
                f"{'>' if k2 > lip else '<='} L, k1^2 = {k1 ** 2:.4g} "
                f"{'>=' if k1 ** 2 >= need else '<'} {need:.4g}")
        if not r["super_twisting_gain_condition"]:
            fail.append(text + ": convergence is not shown by it (it is conservative).")
        elif saturates:
            fail.append(text + ", but it assumes an unsaturated input and the predicted "
                        "transient saturates: convergence is not shown.")
        else:
            hold.append(text + ": s converges in finite time while the input stays "
                        "unsaturated, as predicted.")
    band = (f"While sliding (w = -Delta, Delta = {r['uncertainty_bound']:.4g}) the law asks "
            f"for v in [{r['manifold_control_min']:.4g}, {r['manifold_control_max']:.4g}]")
    if r["switching_fits"]:
        hold.append(f"{band}, inside {limits}.")
    else:
        fail.append(f"{band}, outside {limits}.")
    start = (f"At t = 0 the law asks for v = {r['initial_control']:.4g} (w = 0); along the "
             f"predicted transients (+-Delta and the scenario's d) up to "
             f"{r['peak_transient_control']:.4g} in size")
    if saturates:
        side = {"u_max": "above u_max", "u_min": "below u_min"}.get(
            r["transient_saturation_side"], "outside the limits")
        fail.append(f"{start}, {side} from t = {r['transient_saturation_time']:.3g} s.")
    else:
        hold.append(f"{start}, inside {limits}.")
    windup = windup_sentence(r, problem)
    if windup:
        fail.append(windup)
    fail.append("Reaching time and accuracy band are not bounded for super-twisting: at best "
                "NOT GUARANTEED (run it to measure).")
    return fail, hold
