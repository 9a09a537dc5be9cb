"""``smcde feasibility``: a short table of the law's conditions and the verdict's first
sentence; every sentence and every field of the report with ``--details``. A
multi-input scenario gets the report per channel and per input
(:func:`channels_feasibility_command`)."""

from __future__ import annotations

import math

from ..analysis.channels_feasibility import channels_feasibility_report
from ..analysis.channels_feasibility_text import channels_condition_rows
from ..analysis.feasibility_text import SUFFICIENT
from ..model.channels import resolve_channels
from ..scenario.codes import Law

__all__ = ["condition_rows", "feasibility_lines", "channels_feasibility_lines",
           "channels_feasibility_command", "VERDICT_STATUS"]

#: exit status of ``smcde feasibility`` per classification
VERDICT_STATUS = {"FEASIBLE": 0, "NOT GUARANTEED": 3, "INFEASIBLE": 4}


def _super_twisting(r: dict) -> bool:
    """The report's law is super-twisting (its field holds the scenario's word)."""
    return Law.of(r.get("law", Law.SMC.name.lower())) == Law.SUPER_TWISTING


def _absent(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _number(value, spec: str = ".4g") -> str:
    return "none" if _absent(value) else format(value, spec)


def condition_rows(report: dict, problem) -> list[tuple[str, bool, str]]:
    """(condition, holds, its numbers) for what exact tracking needs of the actuator, the
    stated disturbance bound and each sufficient condition of the law
    (:data:`smcde.analysis.feasibility_text.SUFFICIENT`), all from the report's fields."""
    r, plant, ctrl = report, problem.plant, problem.scenario.controller
    mu = float(problem.scenario.reference.mu)
    limits = f"[{plant.u_min:g}, {plant.u_max:g}]"
    numbers = {
        "sign_matches": f"b_hat = {problem.controller.b_hat:.4g}, b = {plant.b:.4g}",
        "eta_covers_uncertainty": (
            f"k1 = {ctrl.k1:.4g}, k2 = {ctrl.k2:.4g}" if _super_twisting(r)
            else f"eta = {ctrl.eta:.4g}") + f", D + mismatch = "
                                            f"{_number(r['uncertainty_bound'])}",
        "switching_fits": f"v on the band in [{_number(r['manifold_control_min'])}, "
                          f"{_number(r['manifold_control_max'])}], limits {limits}",
        "saturation_recovery_guaranteed": f"peak v of the transient "
                                          f"{_number(r['peak_transient_control'])}",
        "reaching_fits": ("|e| <= mu not predicted" if _absent(
            r["predicted_time_to_accuracy"]) else
            f"|e| <= mu from t = {r['predicted_time_to_accuracy']:.4g} s")
        + f", t_final / 2 = {float(problem.t[-1]) / 2:g} s",
        "sample_time_fits": ("no bound on the band" if _number(r["band_error_bound"]) ==
                             "none" or not math.isfinite(r["band_error_bound"]) else
                             f"band |e| <= {r['band_error_bound']:.4g}") + f", mu = {mu:g}",
        "sensing_fits": "exact sensor" if r["sensing_exact"] else
                        f"sensed band |e| <= {_number(r['sensed_band_error_bound'])}, "
                        f"mu = {mu:g}",
        "sampled_loop_stable": f"spectral radius {_number(r['sampled_loop_radius'])} "
                               "(< 1 needed)",
    }
    labels = {
        "sign_matches": "sign of b_hat is that of b",
        "eta_covers_uncertainty": ("the gains" if _super_twisting(r) else "eta")
        + " cover D and the model mismatch",
        "switching_fits": "the law fits the limits while sliding",
        "saturation_recovery_guaranteed": "recovery from saturation",
        "reaching_fits": "|e| <= mu by t_final / 2",
        "sample_time_fits": "sampled band within mu",
        "sensing_fits": "sensing keeps the band within mu",
        "sampled_loop_stable": "held loop stable at Ts",
    }
    inside = r["required_exceeds_limit_fraction"] == 0 and \
        r["actual_exceeds_limit_fraction"] == 0
    rows = [("u needed inside the limits", bool(inside),
             f"u in [{_number(r['required_u_min'])}, {_number(r['required_u_max'])}], "
             f"limits {limits}"),
            ("d(t) within the stated D", not r["disturbance_bound_understated"],
             f"max |d| = {_number(r['max_abs_disturbance'])}, D = "
             f"{_number(r['disturbance_bound'])}")]
    rows += [(labels[key], bool(r[key]), numbers[key]) for key in SUFFICIENT]
    return rows


def feasibility_lines(report, problem, *, details: bool) -> list[str]:
    """What ``smcde feasibility`` prints: the table and the first sentence of the verdict;
    with ``details``, every field and every sentence (one per line) instead."""
    data = report.to_dict()
    if details:
        lines = []
        for key, value in data.items():
            if key != "verdict":
                lines.append(f"{key:34s} {value:.6g}" if isinstance(value, float) and
                             not isinstance(value, bool) else f"{key:34s} {value}")
        sentences = report.verdict.replace(". ", ".\n").splitlines()
        return [*lines, "", *sentences]
    rows = condition_rows(data, problem)
    width = max(len(name) for name, _, _ in rows)
    lines = [f"{'condition':<{width}}  holds  numbers"]
    lines += [f"{name:<{width}}  {'yes' if ok else 'NO':5s}  {text}" for name, ok, text in rows]
    sentences = report.verdict.count(". ") + 1
    return [*lines, "", report.headline,
            f"({sum(not ok for _, ok, _ in rows)} of {len(rows)} conditions fail; the "
            f"{sentences} sentences of the verdict and all {len(data) - 1} fields: --details)"]


def _table(rows: list[tuple[str, bool, str]]) -> list[str]:
    width = max(len(name) for name, _, _ in rows)
    lines = [f"{'condition':<{width}}  holds  numbers"]
    lines += [f"{name:<{width}}  {'yes' if ok else 'NO':5s}  {text}" for name, ok, text in rows]
    return lines


def _flat(value) -> str:
    if isinstance(value, float) and not isinstance(value, bool):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(_flat(v) for v in value) + ")"
    return str(value)


def channels_feasibility_lines(report, problem, *, details: bool) -> list[str]:
    """What ``smcde feasibility`` prints for a multi-input scenario: the table of
    conditions (per input and per channel) and the verdict's first sentence; with
    ``details``, every field (the rows as ``channel_i.NAME`` and ``input_j.NAME``) and
    every sentence, one per line."""
    data = report.to_dict()
    if details:
        lines = []
        for key, value in data.items():
            if key in ("channels", "inputs"):
                word = key[:-1]
                for row in value:
                    index = row[word]
                    lines += [f"{f'{word}_{index}.{name}':34s} {_flat(v)}"
                              for name, v in row.items() if name != word]
            elif key != "verdict":
                lines.append(f"{key:34s} {_flat(value)}")
        return [*lines, "", *report.verdict.replace(". ", ".\n").splitlines()]
    rows = channels_condition_rows(report, problem)
    sentences = report.verdict.count(". ") + 1
    return [*_table(rows), "", report.headline,
            f"({sum(not ok for _, ok, _ in rows)} of {len(rows)} conditions fail; the "
            f"{sentences} sentences of the verdict and every field: --details)"]


def channels_feasibility_command(scenario, *, details: bool) -> int:
    """``smcde feasibility`` of a multi-input scenario: prints the report, returns the exit
    status of its verdict (:data:`VERDICT_STATUS`)."""
    problem = resolve_channels(scenario)
    report = channels_feasibility_report(problem)
    print("\n".join(channels_feasibility_lines(report, problem, details=details)))
    return VERDICT_STATUS[report.classification]
