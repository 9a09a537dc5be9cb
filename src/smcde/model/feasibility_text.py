"""The sentences of the feasibility verdict: one per finding, each with its numbers.

:func:`verdict_text` turns the fields computed by
:func:`smcde.model.feasibility.feasibility` into the classification, then the
findings that fail, then those that hold, then the informational ones. Every number
printed is a field of the report or plain arithmetic on the scenario's values.
"""

from __future__ import annotations

import math

import numpy as np

from .feasibility_bounds import surface_filter
from .feasibility_st import super_twisting_sentences

__all__ = ["verdict_text", "FEASIBLE", "NOT_GUARANTEED", "INFEASIBLE", "SUFFICIENT"]

FEASIBLE, NOT_GUARANTEED, INFEASIBLE = "FEASIBLE", "NOT GUARANTEED", "INFEASIBLE"

#: The report's fields that are sufficient conditions of the implemented law (with f
#: finite on the reference and d(t) within D).
SUFFICIENT = ("sign_matches", "eta_covers_uncertainty", "switching_fits",
              "saturation_recovery_guaranteed", "reaching_fits", "sample_time_fits",
              "sensing_fits")


def _range(lo: float, hi: float) -> str:
    return f"[{lo:.4g}, {hi:.4g}]"


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f} %"


def _need(r: dict, limits: str, lo: float, hi: float) -> tuple[list[str], list[str]]:
    big_d = r["disturbance_bound"]
    if r["required_exceeds_limit_fraction"] == 0:
        return [], [f"Exact tracking against every |d| <= D = {big_d:g} needs u in "
                    f"{_range(r['required_u_min'], r['required_u_max'])}, inside {limits}: "
                    "the necessary condition holds."]
    bad = []
    if r["required_above_u_max_fraction"] > 0:
        bad.append(f"Exact tracking against every |d| <= D = {big_d:g} needs u up to "
                   f"{r['required_u_max']:.4g}, above u_max = {hi:g}, during "
                   f"{_pct(r['required_above_u_max_fraction'])} of the run.")
    if r["required_below_u_min_fraction"] > 0:
        bad.append(f"Exact tracking against every |d| <= D = {big_d:g} needs u down to "
                   f"{r['required_u_min']:.4g}, below u_min = {lo:g}, during "
                   f"{_pct(r['required_below_u_min_fraction'])} of the run.")
    return bad, []


def _eta(r: dict, eta: float) -> tuple[bool, str]:
    terms = (f"D + max|f - f_hat| + |b - b_hat| max|u| = {r['disturbance_bound']:g} + "
             f"{r['f_mismatch']:.4g} + {r['b_mismatch_term']:.4g} = "
             f"{r['uncertainty_bound']:.4g}")
    if r["eta_covers_uncertainty"]:
        return True, (f"eta = {eta:g} >= {terms} (Theorem 3.1 with Eq. 16, f - f_hat along "
                      "the reference).")
    return False, (f"eta = {eta:g} < {terms}: the switching gain does not cover the "
                   "uncertainty (Theorem 3.1 with Eq. 16), so s is not held at 0.")


def _manifold(r: dict, limits: str, b_hat: float, eta: float) -> tuple[bool, str]:
    text = (f"On the quasi-sliding band the full law asks for v in "
            f"{_range(r['manifold_control_min'], r['manifold_control_max'])} (feed-forward "
            f"with f_hat, switching eta/|b_hat| = {eta:g}/{abs(b_hat):g} = "
            f"{r['switching_demand']:.4g}, and up to {r['band_control_terms']:.4g} from the "
            "band's -c_i e^(i), f_hat and k s terms)")
    if r["switching_fits"]:
        return True, f"{text}, inside {limits} (headroom {r['manifold_headroom']:.4g})."
    return False, (f"{text}, outside {limits} by {-r['manifold_headroom']:.4g}: the input "
                   "saturates even while sliding, and lambda is driven by it.")


def _transient(r: dict, limits: str, n: int, lo: float, hi: float
               ) -> tuple[list[str], list[str], list[str]]:
    start = (f"At t = 0 (s(0) = {r['initial_sliding_variable']:.4g}) the law asks for "
             f"v = {r['initial_control']:.4g}")
    if math.isfinite(r["quasi_sliding_band"]):
        start += (", and along the predicted transients (|s| falling at the slowest and "
                  f"fastest rate, lambda = 0) up to {r['peak_transient_control']:.4g} in size")
    info = []
    if n >= 3 and r["compensator"] and not r["transient_saturates"]:
        info.append(f"For n = {n} with the compensator, a saturating transient would recover "
                    "through lambda, a saturated linear system (a chain of n integrators "
                    "under saturated linear feedback) with no global stability guarantee for "
                    "n >= 3; the predicted transient stays inside the limits.")
    if not r["transient_saturates"]:
        return [], [f"{start}, inside {limits}, so lambda stays at 0."], info
    side = r.get("transient_saturation_side")
    where = {"u_max": f"above u_max = {hi:g}", "u_min": f"below u_min = {lo:g}"}.get(
        side, f"outside {limits}")
    start += f", {where} from t = {r['transient_saturation_time']:.3g} s"
    if not r["compensator"]:
        return [f"{start}; without the compensator the saturated input adds b_hat delta_u "
                "to s', so Theorem 3.1's reaching condition is not guaranteed while it "
                "saturates."], [], info
    chain = (f"y - y_d = e + lambda_1 recovers through lambda_1^({n}) = b_hat sat(v) - w, "
             f"a chain of {n} integrator{'s' if n > 1 else ''} under saturated linear "
             "feedback")
    if n >= 3:
        return [f"{start}; the compensator keeps s unaffected, but {chain}: a saturated "
                "linear system with no global stability guarantee for n >= 3 (Sussmann and "
                "Yang, 1991)."], [], info
    if r["manifold_headroom"] > 0:
        return [], [f"{start}; the compensator keeps s unaffected and {chain}, globally "
                    "asymptotically stable for n <= 2 while the sliding demand keeps "
                    f"headroom ({r['manifold_headroom']:.4g} here); the time this recovery "
                    "takes is not part of the predicted time below."], info
    return [f"{start}; the compensator keeps s unaffected and {chain}, but with no headroom "
            f"left on the band ({r['manifold_headroom']:.4g}) that recovery is not "
            "guaranteed."], [], info


def _reaching(r: dict, t_final: float, target: float, mu: float) -> tuple[bool, str]:
    s0 = r["initial_sliding_variable"]
    if not math.isfinite(r["reaching_time"]):
        return False, (f"s(0) = {s0:.4g}, but eta sw(|s|) + k |s| <= Delta = "
                       f"{r['uncertainty_bound']:.4g} somewhere above |s| = {target:.3g}: "
                       "the worst case never reaches the sliding band, so tracking within mu "
                       "is not predicted.")
    if abs(s0) <= target:
        text = f"s(0) = {s0:.4g} is within the reaching level |s| <= {target:.3g} from the start"
    else:
        text = (f"s(0) = {s0:.4g}: in the worst case (d|s|/dt = -(eta sw + k |s| - Delta)) "
                f"|s| comes down to {target:.3g} after {r['reaching_time']:.3g} s")
    tta = r["predicted_time_to_accuracy"]
    if r["band_error_bound"] >= mu:
        return False, f"{text}, but the band alone keeps |e| up to mu or beyond (below)."
    if tta is None:
        return False, (f"{text}, but the predicted error is not within mu before "
                       f"t_final = {t_final:g} s.")
    verdict = "well inside" if r["reaching_fits"] else "too late for"
    return r["reaching_fits"], (f"{text}, and the error is predicted within mu from "
                                f"t = {tta:.3g} s, {verdict} t_final = {t_final:g} s (the "
                                "limit is t_final / 2).")


def _band(r: dict, ctrl, sample_time: float, mu: float, l1: float) -> tuple[bool, str]:
    sb, eb = r["quasi_sliding_band"], r["band_error_bound"]
    gain = sample_time * (ctrl.eta / ctrl.boundary_layer + ctrl.k)
    if ctrl.switching == "sign":
        how = (f"Sampled at Ts = {sample_time:g} s, the sign law keeps |s| <= (eta + Delta) "
               f"Ts / (1 - k Ts) = {sb:.4g}")
        cause = "the sample time is too long for this accuracy"
    elif gain <= 1:
        how = (f"The {ctrl.switching} boundary layer phi = {ctrl.boundary_layer:g} keeps "
               f"|s| <= {sb:.4g} (where eta {ctrl.switching}(s/phi) + k s = Delta)")
        cause = "the boundary layer is too wide for this accuracy"
    else:
        how = (f"At Ts = {sample_time:g} s the {ctrl.switching} layer phi = "
               f"{ctrl.boundary_layer:g} is thinner than one step (Ts (eta/phi + k) = "
               f"{gain:.3g} > 1), so the law chatters like sign with |s| <= {sb:.4g}")
        cause = "the sample time is too long for this accuracy"
    ok = r["sample_time_fits"]
    text = (f"{how}, so |e| <= ||1/c(p)||_1 |s| = {l1:.4g} x {sb:.4g} = {eb:.4g} "
            f"{'<=' if ok else '>'} mu = {mu:g}")
    return ok, text + ("." if ok else f": {cause}.")


def _unbounded(r: dict, ctrl, sample_time: float) -> str:
    return (f"With eta = {ctrl.eta:g}, k = {ctrl.k:g}, Ts = {sample_time:g} s and Delta = "
            f"{r['uncertainty_bound']:.4g} the sampled law has no bounded sliding band, so "
            "none of the three conditions on the demand while sliding, the reaching time and "
            "|e| can hold.")


def _sensing(r: dict, problem, mu: float) -> tuple[bool, str]:
    """The sentence on the measurement (model/feasibility_sensing.py)."""
    kind, sensor = r["sensing_observer"], problem.scenario.sensor
    noise = ", ".join(f"{v:.3g}" for v in r["measurement_noise"])
    what = (f"With [sensor] (measured states {list(sensor.measured)}, sqrt(sigma^2 + q^2/12) "
            f"= {noise}) the law acts on x_hat of observer {kind!r}, not on x")
    if r["sensing_s_error"] is None:
        why = f"a delay of {sensor.delay} samples" if sensor.delay else \
            "an estimation error of a model-based observer"
        return False, (f"{what}; this report does not bound {why}, so the conditions above "
                       "hold for the exact state only (a run measures the estimation error: "
                       "metrics.json, sensing).")
    part = "" if r["sensing_s_error_bounded"] else \
        " (the noise at 3 standard deviations: 99.7 % of the samples, not a bound)"
    relation = "<=" if r["sensed_band_error_bound"] <= mu else ">"
    return r["sensing_fits"], (
        f"{what}: from the sensor alone |sum c_i (x_hat_i - x_i)| <= "
        f"{r['sensing_s_error']:.4g}"
        f"{part}, so |e| <= ||1/c(p)||_1 (band + that) = {r['sensed_band_error_bound']:.4g} "
        f"{relation} mu = {mu:g}.")


def verdict_text(r: dict, problem, undefined_t: np.ndarray, target: float) -> str:
    """The classification, then one sentence per finding (failing first)."""
    plant, ctrl = problem.plant, problem.scenario.controller
    b_hat, n = problem.controller.b_hat, plant.order
    lo, hi = plant.u_min, plant.u_max
    limits = f"[{lo:g}, {hi:g}]"
    mu, t_final = float(problem.scenario.reference.mu), float(problem.t[-1])
    fail, hold = _need(r, limits, lo, hi)
    info: list[str] = []
    if r["actual_exceeds_limit_fraction"] > 0:
        fail.append(f"With the scenario's own d(t), exact tracking needs |u| up to "
                    f"{r['peak_required_u_actual']:.4g} and leaves {limits} during "
                    f"{_pct(r['actual_exceeds_limit_fraction'])} of the run: there y = y_d is "
                    "impossible for any controller.")
    if r["disturbance_bound_understated"]:
        fail.append(f"The scenario's d(t) reaches {r['max_abs_disturbance']:.4g} > "
                    f"disturbance_bound D = {r['disturbance_bound']:g}: the stated bound is "
                    "too small.")
    if undefined_t.size:
        fail.append(f"f(y_d, t) is not finite at {undefined_t.size} samples (first at "
                    f"t = {undefined_t[0]:g} s): feasibility cannot be assessed there.")
    if not r["sign_matches"]:
        fail.append(f"b_hat = {b_hat:g} has the opposite sign of b = {plant.b:g}: the law "
                    "pushes the error the wrong way.")
    if not r["sensing_exact"]:
        ok, sentence = _sensing(r, problem, mu)
        (hold if ok else fail).append(sentence)
    if r.get("law") == "super-twisting":
        bad, good = super_twisting_sentences(r, problem, limits)
        return _assemble(r, plant, limits, fail + bad, hold + good, info, undefined_t)
    found = [_eta(r, ctrl.eta)]
    bounded = math.isfinite(r["quasi_sliding_band"])
    if bounded:
        found.append(_manifold(r, limits, b_hat, ctrl.eta))
    for ok, sentence in found:
        (hold if ok else fail).append(sentence)
    bad, good, notes = _transient(r, limits, n, lo, hi)
    fail, hold, info = fail + bad, hold + good, info + notes
    if bounded:
        for ok, sentence in (_reaching(r, t_final, target, mu),
                             _band(r, ctrl, problem.sample_time, mu,
                                   float(surface_filter(ctrl.c).l1[0]))):
            (hold if ok else fail).append(sentence)
    else:
        fail.append(_unbounded(r, ctrl, problem.sample_time))
    return _assemble(r, plant, limits, fail, hold, info, undefined_t)


def _assemble(r: dict, plant, limits: str, fail: list[str], hold: list[str], info: list[str],
              undefined_t: np.ndarray) -> str:
    lo, hi = plant.u_min, plant.u_max
    relation = ">" if r["authority_exceeds_disturbance"] else "<="
    info.append(f"Informational: |b| min(u_max, -u_min) = {abs(plant.b):g} x "
                f"{min(hi, -lo):g} = {r['authority']:.4g} {relation} D = "
                f"{r['disturbance_bound']:g}; that test ignores the feed-forward and "
                "asymmetric limits, the worst-case need decides.")
    need = _range(r["required_u_min"], r["required_u_max"])
    if r["classification"] == INFEASIBLE:
        if r["required_exceeds_limit_fraction"] > 0:
            head = (f"INFEASIBLE: no controller can keep y = y_d against every |d| <= D, "
                    f"since exact tracking needs u in {need}, outside {limits}.")
        else:
            head = (f"INFEASIBLE: no controller can keep y = y_d against the scenario's own "
                    f"d(t), since exact tracking then needs |u| up to "
                    f"{r['peak_required_u_actual']:.4g}, outside {limits}.")
    elif r["classification"] == FEASIBLE:
        head = (f"FEASIBLE: exact tracking needs u in {need}, inside {limits}, and every "
                "sufficient condition of the implemented law holds.")
    else:
        count = (sum(not r[key] for key in SUFFICIENT) + bool(undefined_t.size)
                 + bool(r["disturbance_bound_understated"]))
        head = (f"NOT GUARANTEED: exact tracking needs u in {need}, inside {limits}, but "
                f"{count} sufficient condition{'s' if count != 1 else ''} of the implemented "
                f"law {'fail' if count != 1 else 'fails'}.")
    return " ".join([head, *fail, *hold, *info])
