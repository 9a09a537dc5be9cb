"""Feasibility conditions of the super-twisting law (``controller.law = "super-twisting"``).

The necessary condition on the limits (u_req inside [u_min, u_max]) does not depend
on the law and is computed by :func:`smcde.model.feasibility.feasibility`. For the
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
- v(0) of the law (w_0 = 0) inside the limits.

Reaching time and the sampled band are not predicted for super-twisting, so the
report never calls a super-twisting run FEASIBLE; it is NOT GUARANTEED at best,
and the verdict says so.
"""

from __future__ import annotations

import math

import numpy as np

from .feasibility_law import finite_max
from .problem import Problem

__all__ = ["super_twisting_fields", "super_twisting_sentences"]


def super_twisting_fields(problem: Problem, ff_model: np.ndarray, delta: float, s0: float,
                          v0: float, exact_model: bool) -> dict:
    """The report's fields for the super-twisting law (overriding the Eq. 14 ones).

    ``s0`` and ``v0`` are s and v of the controller's first sample (w = 0).
    """
    plant = problem.plant
    gains, b_hat = problem.controller.gains, problem.controller.b_hat
    k1, k2 = gains["k1"], gains["k2"]
    lo, hi = plant.u_min, plant.u_max
    step = problem.sample_time / problem.substeps / 2
    rate = float(np.max(np.abs(np.diff(problem.d_fine)))) / step \
        if problem.d_fine.size > 1 else 0.0
    lip = rate if exact_model else math.nan
    gain_ok = bool(exact_model and k2 > lip and k1 ** 2 >= 4 * lip * (k2 + lip) / (k2 - lip))
    with np.errstate(invalid="ignore"):
        v_lo = (ff_model - delta * np.sign(b_hat)) / b_hat
        v_hi = (ff_model + delta * np.sign(b_hat)) / b_hat
    v_min = -finite_max(-np.minimum(v_lo, v_hi))
    v_max = finite_max(np.maximum(v_lo, v_hi))
    starts_outside = not lo <= v0 <= hi
    return dict(
        law="super-twisting", super_twisting_rate_bound=lip,
        super_twisting_gain_condition=gain_ok, eta_covers_uncertainty=gain_ok,
        manifold_control_min=v_min, manifold_control_max=v_max, band_control_terms=0.0,
        manifold_headroom=min(hi - v_max, v_min - lo), switching_demand=0.0,
        peak_nominal_control=max(abs(v_min), abs(v_max)),
        switching_fits=bool(v_max <= hi and v_min >= lo),
        initial_sliding_variable=s0, initial_control=float(v0),
        peak_transient_control=abs(float(v0)),
        transient_saturation_time=0.0 if starts_outside else None,
        transient_saturates=starts_outside,
        saturation_recovery_guaranteed=not starts_outside,
        reaching_time=math.inf, predicted_time_to_accuracy=None, reaching_fits=False,
        quasi_sliding_band=math.nan, band_error_bound=math.nan, sample_time_fits=False)


def super_twisting_sentences(r: dict, problem: Problem, limits: str
                             ) -> tuple[list[str], list[str]]:
    """(failing, holding) sentences of the super-twisting conditions, with their numbers."""
    g = problem.controller.gains
    k1, k2, lip = g["k1"], g["k2"], r["super_twisting_rate_bound"]
    fail, hold = [], []
    if math.isnan(lip):
        fail.append(f"Super-twisting with k1 = {k1:.4g}, k2 = {k2:.4g}: the model is not "
                    f"exact (max|f - f_hat| = {r['f_mismatch']:.4g}, |b - b_hat| max|u| = "
                    f"{r['b_mismatch_term']:.4g}), so the bound L on the perturbation's "
                    "derivative is unknown and Levant's gain condition is not shown.")
    else:
        need = 4 * lip * (k2 + lip) / (k2 - lip) if k2 > lip else math.inf
        text = (f"Levant's condition with L = max|d'| = {lip:.4g}: k2 = {k2:.4g} "
                f"{'>' if k2 > lip else '<='} L and k1^2 = {k1 ** 2:.4g} "
                f"{'>=' if k1 ** 2 >= need else '<'} 4 L (k2 + L) / (k2 - L) = {need:.4g}")
        (hold if r["super_twisting_gain_condition"] else fail).append(
            text + (": finite-time convergence of s is guaranteed." if
                    r["super_twisting_gain_condition"] else
                    ": convergence is not guaranteed by it (the condition is conservative)."))
    band = (f"While sliding, w takes up Delta = {r['uncertainty_bound']:.4g} and the law asks "
            f"for v in [{r['manifold_control_min']:.4g}, {r['manifold_control_max']:.4g}]")
    if r["switching_fits"]:
        hold.append(f"{band}, inside {limits}.")
    else:
        fail.append(f"{band}, outside {limits}: the input saturates even while sliding.")
    start = f"At t = 0 the law asks for v = {r['initial_control']:.4g} (w = 0)"
    (fail if r["transient_saturates"] else hold).append(
        f"{start}, {'outside' if r['transient_saturates'] else 'inside'} {limits}.")
    fail.append("The reaching time and the sampled accuracy band are predicted for law "
                "\"smc\" only: for super-twisting they are not shown, so the verdict is at "
                "best NOT GUARANTEED (run the scenario, or `smcde compensation`, to measure).")
    return fail, hold
