"""The sentences and the short table of the multi-input feasibility report.

:func:`channels_verdict` turns the fields computed by
:func:`smcde.analysis.channels_feasibility.channels_feasibility_report` into the
classification, the conditions that fail, those that hold and the note on sampling, in
the style of the single-input verdict (:mod:`smcde.analysis.feasibility_text`);
:func:`channels_condition_rows` gives the table ``smcde feasibility`` prints. Every
number is a field of the report or plain arithmetic on the scenario's values.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.channels import RCOND_MIN
from .feasibility_text import FEASIBLE, INFEASIBLE

__all__ = ["channels_verdict", "channels_condition_rows"]


def _range(lo: float, hi: float) -> str:
    return f"[{lo:.4g}, {hi:.4g}]"


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f} %"


def _field(r, name):
    return r[name] if isinstance(r, dict) else getattr(r, name)


def _row(row, name):
    return row[name] if isinstance(row, dict) else getattr(row, name)


def channels_condition_rows(r, problem) -> list[tuple[str, bool, str]]:
    """(condition, holds, its numbers) for every condition of the report: per input the
    need and the law on the bands, B and B_hat, per channel the reaching condition, the
    time to accuracy and the band, then the transient and the held loop. ``r`` is the
    report or its :meth:`~ChannelsFeasibilityReport.to_dict`."""
    t_final = float(problem.t[-1])
    rows = []
    for u in _field(r, "inputs"):
        j = _row(u, "input")
        limits = _range(_row(u, "u_min"), _row(u, "u_max"))
        inside = (_row(u, "required_exceeds_limit_fraction") == 0
                  and _row(u, "actual_exceeds_limit_fraction") == 0)
        rows.append((f"u_{j} needed inside the limits", bool(inside),
                     f"u_{j} in {_range(_row(u, 'required_u_min'), _row(u, 'required_u_max'))}"
                     f", limits {limits}"))
    undefined = _field(r, "undefined_fraction")
    rows.append(("B invertible, f finite on the reference", undefined == 0,
                 f"undefined at {_pct(undefined)} of the samples, min rcond_1(B) = "
                 f"{_field(r, 'rcond_b_reference'):.3g}"))
    rcond = min(_field(r, "rcond_reference"), _field(r, "rcond_tube")) if _field(
        r, "tube_bounded") else _field(r, "rcond_reference")
    rows.append(("B_hat invertible over the tube", bool(_field(r, "b_hat_invertible")),
                 f"min rcond_1(B_hat) = {rcond:.3g} at t = {_field(r, 'rcond_time'):.4g} s"
                 f" (>= {RCOND_MIN:g} needed)"))
    converged = bool(_field(r, "tube_converged"))
    for c in _field(r, "channels"):
        i = _row(c, "channel")
        rows.append((f"eta_{i} covers d, mismatch and coupling",
                     bool(_row(c, "eta_covers_uncertainty")),
                     f"eta_{i} = {_row(c, 'eta'):.4g}, " + _delta(c, i, converged)))
    for u in _field(r, "inputs"):
        j = _row(u, "input")
        low, high = _row(u, "manifold_control_min"), _row(u, "manifold_control_max")
        rows.append((f"v_{j} fits the limits while sliding", bool(_row(u, "switching_fits")),
                     (f"v_{j} on the bands in {_range(low, high)}"
                      if math.isfinite(low) and math.isfinite(high) else
                      "not computed (no fixed point on Delta)")
                     + f", limits {_range(_row(u, 'u_min'), _row(u, 'u_max'))}"))
    peaks = ", ".join(f"{_row(u, 'peak_transient_control'):.4g}" for u in _field(r, "inputs"))
    rows.append(("the transient stays inside the limits",
                 not _field(r, "transient_saturates") and bool(_field(r, "tube_converged")),
                 f"peak |v_j| {peaks}" if _field(r, "tube_converged") else
                 f"not predicted (no fixed point on Delta), |v_j(0)| {peaks}"))
    for c in _field(r, "channels"):
        i, tta = _row(c, "channel"), _row(c, "predicted_time_to_accuracy")
        rows.append((f"|e_{i}| <= mu_{i} by t_final / 2", bool(_row(c, "reaching_fits")),
                     ("not predicted" if tta is None else f"from t = {tta:.4g} s")
                     + f", t_final / 2 = {t_final / 2:g} s"))
    for c in _field(r, "channels"):
        i, eb = _row(c, "channel"), _row(c, "band_error_bound")
        rows.append((f"sampled band within mu_{i}", bool(_row(c, "sample_time_fits")),
                     ("no bound on the band" if not math.isfinite(eb) else
                      f"band |e_{i}| <= {eb:.4g}") + f", mu_{i} = {_row(c, 'mu'):g}"))
    rows.append(("held loop stable at Ts", bool(_field(r, "sampled_loop_stable")),
                 f"spectral radius {_field(r, 'sampled_loop_radius'):.4g} (< 1 needed)"))
    return rows


def _delta(c, i: int, converged: bool) -> str:
    """The reaching condition's right-hand side: its terms, and whether it is the fixed
    point or a lower bound (the search stops once Delta passes eta)."""
    total = _row(c, "uncertainty_bound")
    if not math.isfinite(total):
        return "no bounded tube"
    terms = (f"{_row(c, 'disturbance_bound'):.4g} + "
             f"{max(_row(c, 'f_mismatch'), _row(c, 'f_mismatch_transient')):.4g} + "
             f"{max(_row(c, 'coupling_reference'), _row(c, 'coupling_term')):.4g}")
    name = f"D + |f - f_hat| + |((B - B_hat) u)_{i}|"
    if converged:
        return f"{name} = {terms} = {total:.4g}"
    return (f"{name} >= {total:.4g} (= {terms} on the tube where the search stopped, "
            "past eta)")


def _need(u) -> list[str]:
    j, lo, hi = u.input, u.u_min, u.u_max
    out = []
    if u.required_exceeds_limit_fraction > 0:
        out.append(f"Exact tracking needs u_{j} in {_range(u.required_u_min, u.required_u_max)}"
                   f" against every |d_i| <= D_i, outside [{lo:g}, {hi:g}] during "
                   f"{_pct(u.required_exceeds_limit_fraction)} of the run (margin "
                   f"{u.required_margin:.4g}).")
    if u.actual_exceeds_limit_fraction > 0:
        out.append(f"With the scenario's own d(t) exact tracking needs u_{j} in "
                   f"{_range(u.required_u_actual_min, u.required_u_actual_max)}, outside "
                   f"[{lo:g}, {hi:g}] during {_pct(u.actual_exceeds_limit_fraction)} of the run.")
    return out


def _demand(u) -> str:
    """The reference's demand v_ref of input j (informational: the band's sentence is the
    condition)."""
    j = u.input
    where = (f"outside the limits during {_pct(u.reference_demand_exceeds_fraction)} of the "
             f"run" if u.reference_demand_exceeds_fraction > 0 else "inside the limits")
    return (f"Along the reference the controller asks v_{j} in "
            f"{_range(u.reference_demand_min, u.reference_demand_max)} (B_hat^-1 w_ref), "
            f"{where}, margin {u.reference_demand_margin:.4g}.")


def _eta(c, converged: bool) -> tuple[bool, str]:
    i = c.channel
    if not math.isfinite(c.uncertainty_bound):
        return False, (f"Channel {i}: with f - f_hat and (B - B_hat) u taken over the states "
                       f"the transient can reach, eta_{i} = {c.eta:g} does not bound a tube "
                       f"(|s_{i}| is not shown to come down, or f, B or B_hat is not finite "
                       "in it), so Delta is unbounded.")
    f_term = max(c.f_mismatch, c.f_mismatch_transient)
    coupling = max(c.coupling_reference, c.coupling_term)
    terms = (f"D_{i} + sup|f_{i} - f_hat_{i}| + sup|((B - B_hat) u)_{i}| = "
             f"{c.disturbance_bound:.4g} + {f_term:.4g} + {coupling:.4g} = "
             f"{c.uncertainty_bound:.4g}")
    spread = f"max row sum of |B B_hat^-1 - I| {c.coupling_row_sum:.4g}"
    if not converged:
        relation = "<" if c.eta < c.uncertainty_bound else "is not shown >="
        return False, (f"Channel {i}: eta_{i} = {c.eta:g} {relation} Delta_{i} >= {terms} "
                       f"({spread}; the fixed point on Delta stopped short: Delta only grows, "
                       "so this is a lower bound).")
    if c.eta_covers_uncertainty:
        return True, f"Channel {i}: eta_{i} = {c.eta:g} >= {terms} ({spread})."
    largest = max((c.disturbance_bound, "the disturbance"), (f_term, "the f mismatch"),
                  (coupling, "the coupling term"))
    return False, (f"Channel {i}: eta_{i} = {c.eta:g} < {terms} ({spread}): s_{i} is not "
                   f"held at 0; the largest term is {largest[1]}, {largest[0]:.4g}.")


def _band(c, switching: str, ts: float) -> tuple[bool, str]:
    i = c.channel
    if not math.isfinite(c.quasi_sliding_band):
        return False, (f"Channel {i}: with Delta_{i} = {c.uncertainty_bound:.4g} the sampled "
                       f"law has no bounded sliding band.")
    ok = c.sample_time_fits
    return ok, (f"Channel {i}: band ({switching} law at Ts = {ts:g} s) |s_{i}| <= "
                f"{c.quasi_sliding_band:.4g}, |e_{i}| <= {c.band_error_bound:.4g} "
                f"{'<=' if ok else '>'} mu_{i} = {c.mu:g}.")


def _reaching(c, saturates: bool, t_final: float) -> tuple[bool, str]:
    i, s0 = c.channel, c.initial_sliding_variable
    if not math.isfinite(c.reaching_time):
        return False, (f"Channel {i}: from s_{i}(0) = {s0:.4g} the worst case is not shown to "
                       "reach the band.")
    text = f"Channel {i}: from s_{i}(0) = {s0:.4g} |s_{i}| reaches its level within " \
           f"{c.reaching_time:.3g} s"
    if saturates:
        return False, (f"{text}, but the predicted transient saturates, so |e_{i}| <= mu_{i} "
                       f"by t_final / 2 = {t_final / 2:g} s is not predicted.")
    if c.predicted_time_to_accuracy is None:
        return False, f"{text}, but |e_{i}| <= mu_{i} is not predicted before t_final."
    relation = "<=" if c.reaching_fits else ">"
    return c.reaching_fits, (f"{text}; |e_{i}| <= mu_{i} predicted from t = "
                             f"{c.predicted_time_to_accuracy:.3g} s {relation} t_final / 2 = "
                             f"{t_final / 2:g} s.")


def _manifold(u) -> tuple[bool, str]:
    j = u.input
    text = (f"On the sampled bands the law asks v_{j} in "
            f"{_range(u.manifold_control_min, u.manifold_control_max)}")
    if not math.isfinite(u.manifold_control_min):
        return False, f"The law's demand on input {j} on the bands is not bounded."
    if u.switching_fits:
        return True, f"{text}, inside [{u.u_min:g}, {u.u_max:g}]."
    return False, (f"{text}, outside [{u.u_min:g}, {u.u_max:g}] by {-u.manifold_headroom:.4g}: "
                   "it saturates even while sliding.")


def channels_verdict(r: dict, problem, undefined_t: np.ndarray) -> str:
    """The classification, then one sentence per condition (failing first), the reference's
    demand per input and the note that the tube's sups are sampled."""
    sc = problem.scenario
    ts, t_final = problem.sample_time, float(problem.t[-1])
    fail, hold, info = [], [], []
    for u in r["inputs"]:
        fail += _need(u)
        info.append(_demand(u))
    if undefined_t.size:
        fail.append(f"B is singular, or f, f_hat or B_hat is not finite, on the reference at "
                    f"{undefined_t.size} samples (first at t = {undefined_t[0]:g} s): the "
                    "need is not defined there.")
    rcond = min(r["rcond_reference"], r["rcond_tube"]) if r["tube_bounded"] else \
        r["rcond_reference"]
    where = "along the reference" if not r["tube_bounded"] or \
        r["rcond_reference"] <= r["rcond_tube"] else "in the sampled tube"
    if r["b_hat_invertible"]:
        over = ("the reference and the sampled tube" if r["tube_bounded"] else
                "the reference (the tube is not bounded, so not sampled)")
        hold.append(f"B_hat is invertible on {over}: min rcond_1 = {rcond:.3g} >= "
                    f"{RCOND_MIN:g} (at t = {r['rcond_time']:.4g} s).")
    else:
        fail.append(f"B_hat(x) is singular or ill-conditioned {where}: rcond_1 = {rcond:.3g} "
                    f"< {RCOND_MIN:g} at t = {r['rcond_time']:.4g} s, so B_hat^-1 is not "
                    "bounded there (the run stops at such a sample) and no channel's "
                    "condition holds for it.")
    found = [_eta(c, r["tube_converged"]) for c in r["channels"]]
    if r["tube_converged"] or not r["tube_bounded"]:
        found += [_manifold(u) for u in r["inputs"]]
    v0 = ", ".join(f"{u.initial_control:.4g}" for u in r["inputs"])
    peaks = ", ".join(f"{u.peak_transient_control:.4g}" for u in r["inputs"])
    along = (f", up to ({peaks}) along the predicted transients" if r["tube_converged"]
             else " (the transients are not predicted)")
    if r["transient_saturates"] and r["transient_saturation_input"] is None:
        found.append((False, f"At t = 0 v = ({v0}) is not defined: B_hat(x(0)) is singular."))
    elif r["transient_saturates"]:
        found.append((False, (
            f"At t = 0 v = ({v0}){along}: input "
            f"{r['transient_saturation_input']} leaves its limits from t = "
            f"{r['transient_saturation_time']:.3g} s; with m > 1 the deficit reaches every "
            "channel it couples to through lambda and no recovery is guaranteed here.")))
    else:
        found.append((r["tube_converged"], f"At t = 0 v = ({v0}){along}: inside the limits."))
    if r["tube_converged"] or not r["tube_bounded"]:
        found += [_reaching(c, r["transient_saturates"], t_final) for c in r["channels"]]
        found += [_band(c, sc.switching, ts) for c in r["channels"]]
    else:
        short = ", ".join(str(c.channel) for c in r["channels"] if c.eta < c.uncertainty_bound)
        found.append((False, (
            "The bands, the law's demand on them, the predicted transients and the times to "
            f"accuracy are not computed: the fixed point on Delta stopped after "
            f"{r['tube_rounds']} round{'s' if r['tube_rounds'] != 1 else ''}"
            + (f", with Delta_i above eta_i on channel(s) {short}." if short else "."))))
    radius = r["sampled_loop_radius"]
    found.append((r["sampled_loop_stable"], (
        f"Held loop of all channels at Ts = {ts:g} s: spectral radius {radius:.4g} "
        f"{'<' if r['sampled_loop_stable'] else '>='} 1"
        + ("." if r["sampled_loop_stable"] else ": the sampled loop is unstable" + (
            f"; use sample_time <= {r['suggested_sample_time']:.3g} s."
            if r["suggested_sample_time"] is not None else ".")))))
    for ok, sentence in found:
        (hold if ok else fail).append(sentence)
    note = (f"The sups over the tube are sampled at {r['tube_points']} points (the box's "
            "centre, faces and corners on each channel's transient grid) and at every sample "
            "of the reference: not bounds.")
    conditions = len(channels_condition_rows(r, problem))
    if r["classification"] == INFEASIBLE:
        head = ("INFEASIBLE: no controller can keep y = y_d within the input limits "
                "(exact tracking needs an input outside them).")
    elif r["classification"] == FEASIBLE:
        head = f"FEASIBLE: exact tracking fits the limits and all {conditions} conditions hold."
    else:
        failed = sum(not ok for _, ok, _ in channels_condition_rows(r, problem))
        where = " where it is defined" if undefined_t.size else ""
        head = (f"NOT GUARANTEED: exact tracking fits the limits{where}, but {failed} of the "
                f"{conditions} conditions {'fail' if failed != 1 else 'fails'}.")
    return " ".join([head, *fail, *hold, *info, note])
