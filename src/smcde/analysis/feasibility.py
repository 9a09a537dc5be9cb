"""Can the input limit track the reference, and do the law's conditions hold? (Sections 2-3)

Necessary condition (decides INFEASIBLE). Exact tracking (y = y_d for all t) needs,
from Eq. 1,

    u_req(t) = (y_d^(n) - f(y_d, ..., y_d^(n-1), t) - d(t)) / b,

so against every |d| <= D it needs [u_req(+D), u_req(-D)] inside [u_min, u_max] at
every t, each side against its own limit. If that fails (or the need with the
scenario's own d(t) leaves the limits) no controller can keep y = y_d. The old test
|b| min(u_max, -u_min) > D ("authority") is neither necessary nor sufficient with
feed-forward or asymmetric limits; it is reported for information only.

Sufficient conditions of the implemented law (all needed for FEASIBLE; see
:mod:`smcde.analysis.feasibility_bounds` for the derivations):

1. sign(b_hat) = sign(b), f finite on the reference, D not exceeded by d(t);
2. eta >= Delta = D + max|f - f_hat| (reference and tube) + |b - b_hat| max|u|;
3. the full v of Eq. 14 on the quasi-sliding band stays inside the limits: the
   feed-forward with f_hat, the switching term, and the band's share of the
   -c_i e^(i), f_hat (first order) and k s terms;
4. the transient: v(0) and v along two comparison transients (d = +-Delta against or
   with the reaching, lambda = 0) are checked against the limits; if the law
   saturates, the tracking error y - y_d = e + lambda_1 recovers through lambda, i.e.
   lambda_1^(n) = b_hat sat(v) - w with w = b_hat v - (A^n)[0, :] lambda: a chain of n
   integrators closed by a saturated linear feedback, globally stable for n <= 2 with
   headroom but with no global guarantee for n >= 3 (Sussmann and Yang, 1991), and
   without the compensator the saturation enters s' itself;
5. the error is predicted within mu (worst-case reaching, then the surface filter)
   by t_final / 2, so at least half of the run is left at the accuracy; the prediction
   holds lambda = 0, so it is made only for a transient that does not saturate (after a
   saturated sample the recovery of y - y_d through lambda has no bounded time here);
6. the sampled law's band is small enough for mu: ||1/c(p)||_1 |s|_band <= mu;
7. the measurement (:mod:`smcde.analysis.feasibility_sensing`);
8. the held linear loop is stable at Ts (:mod:`smcde.analysis.feasibility_sampled`).

Delta of condition 2 bounds |f - f_hat| on the reference and over the tube the
predicted transient can reach (:mod:`smcde.analysis.feasibility_tube`), and conditions 3-6
use that Delta.

The verdict is FEASIBLE, NOT GUARANTEED (the limits allow tracking, a sufficient
condition fails) or INFEASIBLE (a necessary condition fails), then one sentence per
finding with its numbers (:mod:`smcde.analysis.feasibility_text`).
"""

from __future__ import annotations

import math

import numpy as np

from ..model.controller_inputs import first_sample
from ..model.problem import Problem
from ..runtime.arguments import instance
from ..scenario.codes import Compensation, Discretization, Law
from ..scenario.expressions import state_symbols
from .feasibility_bounds import (
    implicit_band,
    implicit_gain_limit,
    quasi_sliding_band,
    surface_filter,
    switching_values,
)
from .feasibility_law import ControllerDemand, compiled, finite_max, on_grid, predicted_transients
from .feasibility_result import FeasibilityReport
from .feasibility_sampled import sampled_loop
from .feasibility_sensing import sensing_fields
from .feasibility_st import predicted_super_twisting, super_twisting_fields
from .feasibility_text import FEASIBLE, INFEASIBLE, NOT_GUARANTEED, SUFFICIENT, verdict_text
from .feasibility_tube import reaching_envelope, transient_mismatch

__all__ = ["FeasibilityReport", "feasibility_report", "FEASIBLE", "NOT_GUARANTEED",
           "INFEASIBLE"]


def feasibility_report(problem: Problem) -> FeasibilityReport:
    """Feasibility of the reference under the input limit, for the controller that runs.

    :func:`smcde.feasibility` takes a scenario as well (it resolves it first).

    Parameters
    ----------
    problem : Problem
        A resolved problem (:func:`smcde.resolve`).

    Returns
    -------
    FeasibilityReport

    References
    ----------
    Eq. 1 (u_req), Theorem 3.1 and Eq. 16 (eta), Eqs. 2, 11 and 14 (the law).

    Examples
    --------
    >>> from smcde import load_scenario, resolve
    >>> rep = feasibility_report(resolve(load_scenario("paper-motor").with_values(
    ...     {"controller.b_hat": 23.0})))
    >>> rep.classification, round(rep.required_u_max, 4)   # (1 + 10) / 23 > 0.43
    ('INFEASIBLE', 0.4783)
    """
    instance("problem", problem, Problem, what="a resolved Problem (smcde.resolve; "
                                              "smcde.feasibility takes a scenario too)")
    plant, ctrl = problem.plant, problem.scenario.controller
    b_hat = problem.controller.b_hat
    t, yd, n = problem.t, problem.yd, plant.order
    mu, t_final = float(problem.scenario.reference.mu), float(problem.t[-1])
    f_true_fn, f_model_fn = compiled(plant.f_true, n), compiled(problem.f_hat, n)
    f_true, f_model = on_grid(f_true_fn, yd[:, :n], t), on_grid(f_model_fn, yd[:, :n], t)
    base, ff_m = yd[:, n] - f_true, yd[:, n] - f_model
    undefined = ~np.isfinite(base) | ~np.isfinite(ff_m)
    max_d = float(np.max(np.abs(problem.d_fine)))
    bound = problem.disturbance_bound
    lo, hi = plant.u_min, plant.u_max
    need = np.stack([(base - bound) / plant.b, (base + bound) / plant.b])
    actual = (base - problem.disturbance) / plant.b
    with np.errstate(invalid="ignore"):
        above, below = need.max(axis=0) > hi, need.min(axis=0) < lo
        out_actual = (actual < lo) | (actual > hi)
    # condition 2: everything the switching gain has to cover (Eq. 16), on the reference
    # and over the tube the predicted transient can reach (analysis/feasibility_tube.py)
    f_mismatch = finite_max(np.abs(f_true - f_model))
    f_mismatch = 0.0 if math.isnan(f_mismatch) else f_mismatch
    b_term = abs(plant.b - b_hat) * max(hi, -lo)
    filt = surface_filter(ctrl.c)
    e0 = plant.x0 - yd[0, :n]
    _, s0, v0, _, _ = first_sample(problem)  # the controller's own first sample
    st = ctrl.law_code == Law.SUPER_TWISTING

    implicit = Discretization.of(ctrl.discretization) == Discretization.IMPLICIT
    ratio = plant.b / b_hat  # the implicit law's deadbeat correction needs 0 < b/b_hat < 2
    limit = implicit_gain_limit(ctrl.disturbance_estimate, ctrl.disturbance_estimate_gain)

    def band_of(delta: float) -> float:
        if implicit and not st:
            return implicit_band(ctrl.switching, ctrl.eta, ctrl.k, ctrl.boundary_layer, delta,
                                 problem.sample_time, ctrl.c, ratio, limit)
        return quasi_sliding_band(ctrl.switching, ctrl.eta, ctrl.k, ctrl.boundary_layer, delta,
                                  problem.sample_time)

    def envelope_of(delta: float):
        if st:
            return predicted_super_twisting(problem, s0, delta)["envelope"]
        band = band_of(delta)
        if not math.isfinite(band):
            return None
        return reaching_envelope(s0, max(2.0 * band, mu / (2.0 * filt.l1[0])), lambda r: (
            ctrl.eta * switching_values(ctrl.switching, r, ctrl.boundary_layer) + ctrl.k * r
            - delta))

    tube = transient_mismatch(problem, f_true_fn, f_model_fn, filt, e0=e0,
                              base_delta=bound + b_term, reference_mismatch=f_mismatch,
                              envelope_of=envelope_of)
    tube_bounded = math.isfinite(tube.delta)
    delta = tube.delta if tube_bounded else bound + f_mismatch + b_term
    # conditions 6 and 3: the sampled band and the full law on it
    s_band = band_of(delta)
    e_band = float(filt.l1[0] * s_band)
    v_min = v_max = band_share = float("nan")
    law = None
    if math.isfinite(s_band) and not st:
        law = ControllerDemand(problem, s_band)
        _, v_eq = law.demand(yd[:, :n], t, yd, reaching=False)  # the law at e = 0
        v_lo, v_hi = law.envelope(v_eq, yd[:, :n], t)
        v_min, v_max = -finite_max(-v_lo), finite_max(v_hi)
        band_share = finite_max(law.band_terms(yd[:, :n], t)) / abs(b_hat)
    headroom = min(hi - v_max, v_min - lo)
    # conditions 4 and 5: the start, the transients, the reaching time
    target = max(2.0 * s_band, mu / (2.0 * filt.l1[0]))
    reach, peak, first_out, settle, side = math.inf, abs(v0), math.inf, math.inf, None
    if law is not None and math.isfinite(v0):
        reach, peak, first_out, settle, side = predicted_transients(problem, law, s0, e0,
                                                                    delta, target, e_band)
    if not lo <= v0 <= hi:
        side = "u_max" if v0 > hi else "u_min"
    starts_outside = not lo <= v0 <= hi
    saturates = bool(starts_outside or first_out < math.inf)
    # while the input saturates the state leaves the tube by lambda: only a mismatch that
    # does not depend on the state is still bounded there
    state_free = not (set(state_symbols(n)) & (plant.f_true - problem.f_hat).free_symbols)
    loop = sampled_loop(problem)
    with np.errstate(invalid="ignore"):  # the largest D the limits allow with feed-forward
        room = abs(plant.b) * np.minimum(hi - base / plant.b, base / plant.b - lo)
    r = dict(
        disturbance_bound=bound,
        disturbance_bound_source=problem.disturbance_bound_source,
        max_abs_disturbance=max_d,
        disturbance_bound_understated=bool(max_d > bound * (1 + 1e-9) + 1e-300),
        authority=plant.authority,
        authority_exceeds_disturbance=bool(plant.authority > bound),
        peak_required_u=finite_max(np.abs(need)),
        required_exceeds_limit_fraction=float(np.mean(above | below)),
        peak_required_u_actual=finite_max(np.abs(actual)),
        actual_exceeds_limit_fraction=float(np.mean(out_actual)),
        undefined_fraction=float(np.mean(undefined)),
        eta_covers_disturbance=bool(ctrl.eta >= bound),
        sign_matches=bool(np.sign(b_hat) == np.sign(plant.b)),
        eta_covers_mismatch=bool(ctrl.eta >= bound + b_term),
        switching_demand=ctrl.eta / abs(b_hat),
        peak_nominal_control=max(abs(v_min), abs(v_max)),
        switching_fits=bool(v_max <= hi and v_min >= lo),
        feasible=False,
        verdict="",
        required_u_min=-finite_max(-need.min(axis=0)),
        required_u_max=finite_max(need.max(axis=0)),
        required_above_u_max_fraction=float(np.mean(above)),
        required_below_u_min_fraction=float(np.mean(below)),
        f_mismatch=f_mismatch,
        b_mismatch_term=b_term,
        uncertainty_bound=delta,
        eta_covers_uncertainty=bool(tube_bounded and ctrl.eta >= delta),
        manifold_control_min=v_min,
        manifold_control_max=v_max,
        band_control_terms=band_share,
        manifold_headroom=headroom,
        initial_sliding_variable=s0,
        initial_control=float(v0),
        peak_transient_control=float(max(peak, abs(v0))),
        transient_saturation_time=(0.0 if starts_outside else
                                   first_out if first_out < math.inf else None),
        transient_saturates=saturates,
        compensator=ctrl.compensation_code != Compensation.NONE,
        saturation_recovery_guaranteed=bool(not saturates or (
            ctrl.compensation_code == Compensation.PAPER and n <= 2 and headroom > 0
            and state_free)),
        reaching_time=float(reach),
        # the comparison transients hold lambda = 0: once v saturates, y - y_d carries
        # lambda_1 (or the saturation enters s'), whose recovery time is not bounded here
        predicted_time_to_accuracy=settle if math.isfinite(settle) and not saturates else None,
        reaching_fits=bool(not saturates and settle <= t_final / 2),
        quasi_sliding_band=float(s_band),
        band_error_bound=e_band,
        sample_time_fits=bool(e_band <= mu),
        classification="",
        transient_saturation_side=side if saturates else None,
        f_mismatch_transient=float(tube.mismatch),
        transient_tube_radius=tube.radius,
        transient_tube_bounded=tube_bounded,
        mismatch_depends_on_state=not state_free,
        sampled_loop_radius=loop.radius,
        c1_sample_time=loop.c1_sample_time,
        sampled_loop_stable=loop.stable,
        suggested_sample_time=loop.suggested_sample_time,
        suggested_c=loop.suggested_c,
        disturbance_bound_limit=max(float(np.nanmin(room)), 0.0) if room.size else math.nan,
        required_u_actual_min=-finite_max(-actual),
        required_u_actual_max=finite_max(actual),
        predicted_saturated_fraction=None,
        windup_risk=False,
    )
    r.update(sensing_fields(problem, float(filt.l1[0]), float(s_band)))
    r["sensing_fits"] = bool(r["sensing_exact"] or (
        r["sensing_s_error_bounded"] and r["sensed_band_error_bound"] is not None
        and r["sensed_band_error_bound"] <= mu))
    if ctrl.law_code == Law.SUPER_TWISTING:  # its own conditions (analysis/feasibility_st.py)
        r.update(super_twisting_fields(problem, delta, s0, v0,
                                       exact_model=f_mismatch == 0 and b_term == 0
                                       and tube.mismatch == 0,
                                       predicted=predicted_super_twisting(problem, s0, delta)))
        r["windup_risk"] = bool(r["transient_saturates"]
                                and ctrl.compensation_code != Compensation.CLAMPING)
    necessary = not (np.any(above | below) or np.any(out_actual))
    sufficient = (not undefined.any() and not r["disturbance_bound_understated"]
                  and all(r[key] for key in SUFFICIENT))
    r["classification"] = (INFEASIBLE if not necessary else
                           FEASIBLE if sufficient else NOT_GUARANTEED)
    r["feasible"] = r["classification"] == FEASIBLE
    r["verdict"] = verdict_text(r, problem, t[undefined], target)
    return FeasibilityReport(**r)
