"""The sentences of the feasibility verdict: one short sentence per condition, with its numbers.

:func:`verdict_text` turns the fields computed by
:func:`smcde.analysis.feasibility.feasibility_report` into the classification, then the
conditions that fail, then those that hold, then one informational sentence. Every
number printed is a field of the report or plain arithmetic on the scenario's values.
"""

from __future__ import annotations

import math

import numpy as np

from ..scenario.codes import Discretization, DisturbanceEstimate, Law, Switching
from .feasibility_bounds import implicit_gain_limit, surface_filter
from .feasibility_sensing import LINEAR_OBSERVERS
from .feasibility_st import super_twisting_sentences

__all__ = ["verdict_text", "command_sentence", "FEASIBLE", "NOT_GUARANTEED", "INFEASIBLE",
           "SUFFICIENT"]

FEASIBLE, NOT_GUARANTEED, INFEASIBLE = "FEASIBLE", "NOT GUARANTEED", "INFEASIBLE"

#: The report's fields that are sufficient conditions of the implemented law (with f
#: finite on the reference and d(t) within D).
SUFFICIENT = ("sign_matches", "eta_covers_uncertainty", "switching_fits",
              "saturation_recovery_guaranteed", "reaching_fits", "sample_time_fits",
              "sensing_fits", "sampled_loop_stable")


def _range(lo: float, hi: float) -> str:
    return f"[{lo:.4g}, {hi:.4g}]"


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f} %"


def _need(r: dict, lo: float, hi: float) -> list[str]:
    big_d, bad = r["disturbance_bound"], []
    if r["required_above_u_max_fraction"] > 0:
        bad.append(f"Against every |d| <= D = {big_d:g}, exact tracking needs u up to "
                   f"{r['required_u_max']:.4g} > u_max = {hi:g} during "
                   f"{_pct(r['required_above_u_max_fraction'])} of the run.")
    if r["required_below_u_min_fraction"] > 0:
        bad.append(f"Against every |d| <= D = {big_d:g}, exact tracking needs u down to "
                   f"{r['required_u_min']:.4g} < u_min = {lo:g} during "
                   f"{_pct(r['required_below_u_min_fraction'])} of the run.")
    if bad and r["actual_exceeds_limit_fraction"] == 0 and \
            r["max_abs_disturbance"] < r["disturbance_bound"]:
        bad.append(f"It is the stated D that fails: the scenario's own d(t) peaks at "
                   f"{r['max_abs_disturbance']:.4g} and needs u in "
                   f"{_range(r['required_u_actual_min'], r['required_u_actual_max'])}, inside "
                   f"the limits, which allow D up to {r['disturbance_bound_limit']:.4g}.")
    return bad


def _eta(r: dict, eta: float) -> tuple[bool, str]:
    ref, tube = r["f_mismatch"], r["f_mismatch_transient"]
    if not r["transient_tube_bounded"]:
        return False, (f"With |f - f_hat| taken over the states the transient can reach "
                       f"({ref:.4g} on the reference), eta = {eta:g} does not bound a tube: "
                       "|s| is not shown to come down, so Delta is unbounded.")
    where = (f", |f - f_hat| {tube:.4g} over the reachable tube, {ref:.4g} on the reference"
             if tube > ref else "")
    terms = (f"D + max|f - f_hat| + |b - b_hat| max|u| = {r['disturbance_bound']:g} + "
             f"{max(ref, tube):.4g} + {r['b_mismatch_term']:.4g} = {r['uncertainty_bound']:.4g}")
    if r["eta_covers_uncertainty"]:
        return True, f"eta = {eta:g} >= {terms} (Theorem 3.1{where})."
    return False, f"eta = {eta:g} < {terms}{where}: s is not held at 0."


def _manifold(r: dict, limits: str) -> tuple[bool, str]:
    text = (f"On the sampled band the full law asks for v in "
            f"{_range(r['manifold_control_min'], r['manifold_control_max'])} (switching "
            f"{r['switching_demand']:.4g}, band terms {r['band_control_terms']:.4g})")
    if r["switching_fits"]:
        return True, f"{text}, inside {limits}."
    return False, (f"{text}, outside {limits} by {-r['manifold_headroom']:.4g}: it saturates "
                   "even while sliding.")


def _transient(r: dict, limits: str, n: int, lo: float, hi: float) -> tuple[bool, str]:
    start = (f"At t = 0 (s(0) = {r['initial_sliding_variable']:.4g}) v = "
             f"{r['initial_control']:.4g}, up to {r['peak_transient_control']:.4g} along the "
             "predicted transients")
    if not r["transient_saturates"]:
        return True, f"{start}: inside {limits}."
    where = {"u_max": f"above u_max = {hi:g}", "u_min": f"below u_min = {lo:g}"}.get(
        r.get("transient_saturation_side"), f"outside {limits}")
    start += f", {where} from t = {r['transient_saturation_time']:.3g} s"
    if not r["compensator"]:
        return False, (f"{start}; without the compensator that enters s', so reaching is "
                       "not guaranteed.")
    if n >= 3:
        return False, (f"{start}; y - y_d recovers through lambda, a chain of {n} integrators "
                       "under saturated feedback: no global stability guarantee for n >= 3.")
    if r["manifold_headroom"] <= 0:
        return False, f"{start}; with no headroom on the band the recovery is not guaranteed."
    if r["mismatch_depends_on_state"]:
        return False, (f"{start}; lambda then moves the state off the tube, where the "
                       "state-dependent f - f_hat is not bounded.")
    if r["saturation_recovery_guaranteed"]:
        return True, (f"{start}; the compensator keeps s unaffected and y - y_d recovers "
                      f"through lambda (n <= 2, headroom {r['manifold_headroom']:.4g}; its "
                      "time is not predicted).")
    return False, f"{start}; the recovery through lambda is not guaranteed for this compensator."


def _reaching(r: dict, t_final: float, target: float, mu: float) -> tuple[bool, str]:
    s0 = r["initial_sliding_variable"]
    if not math.isfinite(r["reaching_time"]):
        return False, (f"From s(0) = {s0:.4g} the worst case does not reach |s| = {target:.3g} "
                       f"(eta sw + k |s| <= Delta = {r['uncertainty_bound']:.4g}).")
    text = (f"|s| <= {target:.3g} from the start" if abs(s0) <= target else
            f"|s| reaches {target:.3g} within {r['reaching_time']:.3g} s")
    tta = r["predicted_time_to_accuracy"]
    if r["band_error_bound"] >= mu:
        return False, f"{text}, but the band alone keeps |e| >= mu."
    if r["transient_saturates"]:  # the comparison transients hold only while v is inside
        peak = r["peak_transient_control"]
        return False, (f"{text}, but v saturates from t = {r['transient_saturation_time']:.3g} s "
                       "and y - y_d then recovers in a time not bounded here: |e| <= mu by "
                       f"t_final / 2 = {t_final / 2:g} s is not predicted (limits of "
                       f"+-{peak:.4g} avoid it, a smaller |s(0)| = {abs(s0):.4g} lowers v, "
                       "a longer t_final may do, unchecked).")
    if tta is None:
        return False, f"{text}, but |e| <= mu is not predicted before t_final = {t_final:g} s."
    relation = "<=" if r["reaching_fits"] else ">"
    return r["reaching_fits"], (f"{text}; |e| <= mu predicted from t = {tta:.3g} s "
                                f"{relation} t_final / 2 = {t_final / 2:g} s.")


def _band(r: dict, ctrl, sample_time: float, mu: float, l1: float, widened: str = ""
          ) -> tuple[bool, str]:
    sb, eb = r["quasi_sliding_band"], r["band_error_bound"]
    gain = sample_time * (ctrl.eta / ctrl.boundary_layer + ctrl.k)
    if Discretization.of(ctrl.discretization) == Discretization.IMPLICIT:
        law = ("implicit sign law" if ctrl.switching_code == Switching.SIGN else
               f"implicit {ctrl.switching} layer phi = {ctrl.boundary_layer:g}")
        estimated = (DisturbanceEstimate.of(ctrl.disturbance_estimate)
                     != DisturbanceEstimate.NONE)
        mismatch = ("twice the mismatch bound (the one-sample estimate's worst case; its "
                    "runs usually lie far inside)" if estimated else "the mismatch bound")
        how = (f"{law} at Ts = {sample_time:g} s, once slid: g times {mismatch}, "
               "g the one-step prediction's input gain")
        cause = "Ts too long"  # an unbounded band is _unbounded's sentence
    elif ctrl.switching_code == Switching.SIGN:
        how, cause = f"sign law at Ts = {sample_time:g} s", "Ts too long"
    elif gain <= 1:
        how, cause = f"{ctrl.switching} layer phi = {ctrl.boundary_layer:g}", "layer too wide"
    else:
        how, cause = (f"{ctrl.switching} layer thinner than a step at Ts = {sample_time:g} s "
                      f"(Ts (eta/phi + k) = {gain:.3g})"), "Ts too long"
    ok = r["sample_time_fits"]
    note = ("" if not widened else
            f" (phi was widened for the sensor's noise, {widened}, and the law adds the "
            "Kalman filter's d_hat: the band it must hold is then set by d - d_hat, which "
            "this report does not bound, not by D)")
    return ok, (f"Band ({how}): |s| <= {sb:.4g}, |e| <= {l1:.4g} x {sb:.4g} = {eb:.4g} "
                f"{'<=' if ok else '>'} mu = {mu:g}{'' if ok else ': ' + cause}{note}.")


def _widened(problem) -> str:
    """The noise rule's text when it set phi and d_hat is in the law, else ''."""
    obs = problem.observer
    rule = obs.gain_sources.get("boundary_layer", "") if obs is not None else ""
    if not (obs is not None and obs.feedforward and "sigma_s" in rule):
        return ""
    return rule.split(": ", 1)[-1].split(" the Kalman")[0]


def _unbounded(r: dict, ctrl, sample_time: float, gain_ratio: float) -> str:
    head = (f"With eta = {ctrl.eta:g}, k = {ctrl.k:g}, Ts = {sample_time:g} s and Delta = "
            f"{r['uncertainty_bound']:.4g} the sampled law has no bounded sliding band")
    if Discretization.of(ctrl.discretization) != Discretization.IMPLICIT:
        return head + "."
    limit = implicit_gain_limit(ctrl.disturbance_estimate, ctrl.disturbance_estimate_gain)
    bound = "2" if limit == 2.0 else f"4 / (2 + alpha) = {limit:.4g}, with the estimate"
    delta = r["uncertainty_bound"]
    estimated = DisturbanceEstimate.of(ctrl.disturbance_estimate) != DisturbanceEstimate.NONE
    seen = (f"2 Delta = {2 * delta:.4g} (the one-sample estimate's worst case)" if estimated
            else f"Delta = {delta:.4g}")
    why = (f"b / b_hat = {gain_ratio:.4g} is outside (0, {bound})"
           if not 0 < gain_ratio < limit else f"{seen} >= eta = {ctrl.eta:g}")
    return (f"{head}: {why}, so the implicit law's deadbeat correction is not bounded "
            "(docs: the implicit law, Section 7).")


def _sampled(r: dict, sample_time: float) -> tuple[bool, str]:
    head = (f"Held loop at Ts = {sample_time:g} s (c_1 Ts = {r['c1_sample_time']:.3g}): "
            f"spectral radius {r['sampled_loop_radius']:.4g}")
    if r["sampled_loop_stable"]:
        return True, f"{head} < 1."
    fix = ""
    if r["suggested_sample_time"] is not None:
        c = ", ".join(f"{v:.4g}" for v in r["suggested_c"])
        fix = (f"; use sample_time <= {r['suggested_sample_time']:.3g} s or "
               f"controller.c = [{c}]")
    return False, f"{head} >= 1: the sampled loop is unstable{fix}."


def _sensing(r: dict, problem, mu: float) -> tuple[bool, str]:
    """The sentence on the measurement (analysis/feasibility_sensing.py)."""
    kind, sensor = r["sensing_observer"], problem.scenario.sensor
    noise = ", ".join(f"{v:.3g}" for v in r["measurement_noise"])
    what = (f"With [sensor] (measured {list(sensor.measured)}, sqrt(sigma^2 + q^2/12) "
            f"= {noise}) the law acts on x_hat of observer {kind!r}")
    if r["sensing_s_error"] is None:
        why = f"a delay of {sensor.delay} samples" if sensor.delay else (
            f"outliers (probability {sensor.outlier_probability:g}, std "
            f"{sensor.outlier_std:g})" if sensor.outlier_probability and problem.observer.code
            in LINEAR_OBSERVERS else
            "an estimation error of a model-based observer")
        return False, (f"{what}; this report does not bound {why}, so the conditions above "
                       "hold for the exact state only (metrics.json, sensing, measures it).")
    part = "" if r["sensing_s_error_bounded"] else " (noise at 3 sigma: 99.7 %, not a bound)"
    relation = "<=" if r["sensed_band_error_bound"] <= mu else ">"
    return r["sensing_fits"], (
        f"{what}: |sum c_i (x_hat_i - x_i)| <= {r['sensing_s_error']:.4g}{part}, so |e| <= "
        f"{r['sensed_band_error_bound']:.4g} {relation} mu = {mu:g}.")


def _common(r: dict, problem, limits: str, undefined_t: np.ndarray
            ) -> tuple[list[str], list[str]]:
    """Sentences shared by both laws: the need, d(t), f on the reference, sign, sensing."""
    plant, mu = problem.plant, float(problem.scenario.reference.mu)
    fail, hold = _need(r, plant.u_min, plant.u_max), []
    if r["actual_exceeds_limit_fraction"] > 0:
        fail.append(f"With the scenario's own d(t) exact tracking needs |u| up to "
                    f"{r['peak_required_u_actual']:.4g}, outside {limits} during "
                    f"{_pct(r['actual_exceeds_limit_fraction'])} of the run.")
    if r["disturbance_bound_understated"]:
        fail.append(f"The scenario's d(t) reaches {r['max_abs_disturbance']:.4g} > "
                    f"disturbance_bound D = {r['disturbance_bound']:g}: the bound is too small.")
    if undefined_t.size:
        fail.append(f"f(y_d, t) is not finite at {undefined_t.size} samples (first at "
                    f"t = {undefined_t[0]:g} s).")
    if not r["sign_matches"]:
        fail.append(f"b_hat = {problem.controller.b_hat:g} has the opposite sign of b = "
                    f"{plant.b:g}.")
    if not r["sensing_exact"]:
        ok, sentence = _sensing(r, problem, mu)
        (hold if ok else fail).append(sentence)
    return fail, hold


def command_sentence(problem) -> str:
    """With ``reference.source = "command"``: what the analysis took as y_d (the reference
    filter's output of the run's command) and what it therefore assumes of a command sent
    at run time (its range and the reference's derivatives, measured on this run)."""
    ref = problem.reference
    if not ref.commanded:
        return ""
    spec, n = problem.scenario.reference, problem.order
    limits = "".join([f", rate limit {spec.rate_limit:g}" if spec.rate_limit else "",
                      f", acceleration limit {spec.accel_limit:g}" if spec.accel_limit else ""])
    good = ref.commands[(ref.commands >= ref.filter.low) & (ref.commands <= ref.filter.high)]
    span = _range(float(good.min()), float(good.max())) if good.size else "none"
    peaks = ", ".join(f"|y_d^({i})| <= {float(np.max(np.abs(problem.yd[:, i]))):.4g}"
                      for i in range(1, n + 1))
    faults = (f"; {ref.faults} command samples were faults and held" if ref.faults else "")
    return (f"Reference: y_d is the reference filter's output (order {n + 1}, every pole at "
            f"-{spec.filter_bandwidth:g} rad/s{limits}) of reference.command on the run's "
            f"grid, the commands within {span}, so {peaks}{faults}; these conditions hold "
            "for a command sent at run time only while it stays within that range and the "
            "filtered reference within those bounds.")


def verdict_text(r: dict, problem, undefined_t: np.ndarray, target: float) -> str:
    """The classification, then one sentence per condition (failing first); with a
    command, what the analysis assumed of it last (:func:`command_sentence`)."""
    text = _verdict(r, problem, undefined_t, target)
    extra = command_sentence(problem)
    return f"{text} {extra}" if extra else text


def _verdict(r: dict, problem, undefined_t: np.ndarray, target: float) -> str:
    plant, ctrl = problem.plant, problem.scenario.controller
    n, lo, hi = plant.order, plant.u_min, plant.u_max
    limits = f"[{lo:g}, {hi:g}]"
    mu, t_final = float(problem.scenario.reference.mu), float(problem.t[-1])
    fail, hold = _common(r, problem, limits, undefined_t)
    sampled = _sampled(r, problem.sample_time)
    if problem.scenario.controller.law_code == Law.SUPER_TWISTING:
        bad, good = super_twisting_sentences(r, problem, limits)
        (good if sampled[0] else bad).append(sampled[1])
        return _assemble(r, plant, limits, fail + bad, hold + good, undefined_t)
    found = [_eta(r, ctrl.eta)]
    if math.isfinite(r["quasi_sliding_band"]):
        found += [_manifold(r, limits), _transient(r, limits, n, lo, hi),
                  _reaching(r, t_final, target, mu),
                  _band(r, ctrl, problem.sample_time, mu, float(surface_filter(ctrl.c).l1[0]),
                        _widened(problem))]
    else:
        found += [_transient(r, limits, n, lo, hi), (False, _unbounded(
            r, ctrl, problem.sample_time, plant.b / problem.controller.b_hat))]
    for ok, sentence in [*found, sampled]:
        (hold if ok else fail).append(sentence)
    return _assemble(r, plant, limits, fail, hold, undefined_t)


def _assemble(r: dict, plant, limits: str, fail: list[str], hold: list[str],
              undefined_t: np.ndarray) -> str:
    relation = ">" if r["authority_exceeds_disturbance"] else "<="
    info = (f"Informational: |b| min(u_max, -u_min) = {r['authority']:.4g} {relation} D = "
            f"{r['disturbance_bound']:g} (not a condition).")
    if not plant.u_min < 0 < plant.u_max:
        info = (f"Informational: the limits [{plant.u_min:g}, {plant.u_max:g}] do not hold "
                "u = 0, so the actuator cannot push both ways from rest (authority 0 <= D = "
                f"{r['disturbance_bound']:g}); what counts is the required input inside the "
                "limits (not a condition).")
    need = _range(r["required_u_min"], r["required_u_max"])
    if r["classification"] == INFEASIBLE:
        if r["required_exceeds_limit_fraction"] > 0:
            head = (f"INFEASIBLE: no controller can keep y = y_d against every |d| <= D: "
                    f"exact tracking needs u in {need}, outside {limits}.")
        else:
            head = (f"INFEASIBLE: no controller can keep y = y_d against the scenario's own "
                    f"d(t): exact tracking needs |u| up to {r['peak_required_u_actual']:.4g}, "
                    f"outside {limits}.")
    elif r["classification"] == FEASIBLE:
        head = (f"FEASIBLE: exact tracking needs u in {need}, inside {limits}, and all "
                f"{len(hold)} conditions below hold.")
    else:
        count = (sum(not r[key] for key in SUFFICIENT) + bool(undefined_t.size)
                 + bool(r["disturbance_bound_understated"]))
        head = (f"NOT GUARANTEED: exact tracking needs u in {need}, inside {limits}, but "
                f"{count} sufficient condition{'s' if count != 1 else ''} of the law "
                f"{'fail' if count != 1 else 'fails'}.")
    return " ".join([head, *fail, *hold, info])
