"""The text of ``REPORT.md``: every conclusion is a number computed in the same run."""

from __future__ import annotations

import math

from ..engine.metrics import Metrics
from ..engine.simulate import SimulationResult
from ..estimation.comparison import Comparison
from ..scenario.codes import Compensation, Law
from ..scenario.spec import Scenario
from .compensation_report import study_table
from .outputs import comparison_rows, versions
from .plots import FIGURES

__all__ = ["render_report"]

Run = tuple[SimulationResult, Metrics]


def _fmt(value: float | None, spec: str = ".4g") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "never"
    return format(value, spec)


def _seconds(value: float | None) -> str:
    """A time with its unit, or "never" (without one)."""
    text = _fmt(value)
    return text if text == "never" else f"{text} s"


def render_report(scenarios: dict[str, Scenario], runs: dict[str, Run],
                  without: dict[str, Run], horizon, comparison: Comparison,
                  harder: Comparison, study=None) -> str:
    """The text of REPORT.md (see :func:`smcde.reports.reproduce.reproduce`)."""
    names = list(runs)
    lines = ["# Ma & Zhang (2017), Section 4, reproduced by smcde", ""]
    v = versions()
    lines += [f"smcde {v['smcde']}, Python {v['python']}, NumPy {v['numpy']}, SciPy "
              f"{v['scipy']}, SymPy {v['sympy']}.", ""]
    lines += _findings(runs, without, horizon, comparison, harder, names)
    lines += _closed_loop_table(runs, without)
    lines += _better_table(runs, without)
    if study is not None:
        lines += _compensation_section(study)
    lines += _feasibility_section(runs)
    lines += _estimation_section(runs, comparison, harder)
    for name, (result, _) in runs.items():
        lines += [f"## Closed loop: {name}", "", scenarios[name].description, "",
                  f"![{name}: |y - y_d|, u and lambda_1 with and without the Eq. 11 "
                  f"compensator]({name}/compensation.png)", ""]
        for fig, caption in FIGURES.items():
            if (fig != "fig6_speed.png") or result.x.shape[1] > 1:
                lines += [f"![{caption}]({name}/{fig})", ""]
    lines += [f"![paper-motor over {horizon.t_final:g} s with and without Eq. 11]"
              "(paper-motor-long.png)", ""]
    lines += _choices_section(scenarios)
    return "\n".join(lines) + "\n"


def _compare(name: str, paper: Metrics, none: Metrics) -> str:
    a, b = paper.max_abs_tracking_error_second_half, none.max_abs_tracking_error_second_half
    if a > b:
        share = 100 * (a - b) / a
        verdict = (f"the compensator makes it {a / b:.3g} times larger: about {share:.0f} % "
                   "of the error with it is the compensator's own")
    elif a < b:
        verdict = f"the compensator makes it {b / a:.3g} times smaller"
    else:
        verdict = "the same with and without"
    if paper.time_to_accuracy is None and none.time_to_accuracy is None:
        times = "|y - y_d| stays within mu neither with nor without it"
    else:
        times = (f"time to mu {_seconds(paper.time_to_accuracy)} with it, "
                 f"{_seconds(none.time_to_accuracy)} without")
    return (f"- **{name}: Eq. 11 on / off.** max |y - y_d| over the second half = {a:.3g} / "
            f"{b:.3g} (mu = {paper.mu:g}); {verdict}. {times.capitalize()}; "
            f"max |lambda_1| "
            f"with it {paper.max_abs_lambda_1:.3g}.")


def _findings(runs, without, horizon, comparison, harder, names) -> list[str]:
    printed, feasible = names
    pm, fm = runs[printed][1], runs[feasible][1]
    err = horizon.max_error
    first, last = err["paper"][1], err["paper"][-1]
    trend = ("grows" if last > 1.2 * first else "stays bounded" if last > 0.8 * first
             else "shrinks")
    lines = [
        "## What the runs show", "",
        f"- **The printed example cannot track.** {pm.feasibility.headline}",
        f"  Measured: max |y - y_d| over the second half = "
        f"{pm.max_abs_tracking_error_second_half:.3g} against mu = {pm.mu:g}; the input is "
        f"saturated {100 * pm.saturated_fraction:.0f} % of the time. The paper's claim of "
        "high-precision tracking does not hold for its own printed numbers.",
        _compare(printed, pm, without[printed][1]),
        f"- **Over {horizon.t_final:g} s (printed motor).** With the compensator the largest "
        f"|y - y_d| per {horizon.window:g} s window {trend}: {first:.3g} in "
        f"{horizon.window:g}-{2 * horizon.window:g} s, {last:.3g} in the last window, where "
        f"max |lambda_i| reaches {horizon.max_lambda['paper'][-1]:.3g}; without it "
        f"{err['none'][1]:.3g} and {err['none'][-1]:.3g}.",
        f"- **The feasible variant tracks** (u_max = 0.5; verdict "
        f"{fm.feasibility.headline}) Measured: max |y - y_d| "
        f"over the second half = {fm.max_abs_tracking_error_second_half:.3g}, " + (
            "|y - y_d| never stays within mu." if fm.time_to_accuracy is None else
            f"|y - y_d| <= mu from t = {_fmt(fm.time_to_accuracy)} s on."),
        _compare(feasible, fm, without[feasible][1]),
        f"- **Estimation (Figure 3).** {_speed(comparison)}",
        f"- **Estimation, two unknowns with noisy data** (b and tau; J is not quadratic in tau, "
        f"its minimum J* = {harder.threshold / (1 + 1e-6):.6g} found by a local search from the "
        f"true values; the threshold is J* (1 + 1e-6)). {_speed(harder)}",
        "",
    ]
    return lines


def _speed(c: Comparison) -> str:
    s = c.summary()
    de, pso = s["de"]["median_generations_to_threshold"], \
        s["pso"]["median_generations_to_threshold"]
    thr = f"J <= {c.threshold:.6g}"
    if math.isnan(de) and math.isnan(pso):
        text = f"Neither DE nor PSO reached {thr} in the median run."
    elif math.isnan(pso) or (not math.isnan(de) and de < pso):
        factor = "" if math.isnan(pso) else f", {pso / max(de, 1):.1f} times fewer generations"
        text = (f"DE reached {thr} in a median of {_fmt(de)} generations, PSO in "
                f"{_fmt(pso)}: DE was faster in these runs{factor}.")
    elif math.isnan(de) or pso < de:
        text = (f"PSO reached {thr} in a median of {_fmt(pso)} generations, DE in "
                f"{_fmt(de)}: PSO was faster in these runs, against the paper's claim that "
                "DE converges much faster.")
    else:
        text = f"DE and PSO reached {thr} in the same median number of generations ({de:g})."
    if c.lstsq is not None:
        kind = "one unknown" if len(c.names) == 1 else f"{len(c.names)} unknowns"
        exact = ", ".join(f"{k} = {v:.6g}" for k, v in zip(c.names, c.lstsq))
        text += (f" J is quadratic in the parameters here ({kind}; linear least squares "
                 f"gives the exact minimiser, {exact}), so no search is needed and the race "
                 "says little about the optimisers.")
    return text


def _closed_loop_table(runs, without) -> list[str]:
    rows = ["| scenario | Eq. 11 | b | b_hat (DE) | J | verdict | rms error | max error, "
            "2nd half | time to mu | saturated | max abs lambda_1 |", "|---" * 11 + "|"]
    for name in runs:
        for label, (result, m) in (("on", runs[name]), ("off", without[name])):
            est = result.estimation
            rows.append(
                f"| {name} | {label} | {result.scenario.plant.b:g} | {result.b_hat:.10g} | "
                f"{_fmt(est.fun if est else None, '.3g')} | "
                f"{m.feasibility.classification} | {m.rms_tracking_error:.3g} | "
                f"{m.max_abs_tracking_error_second_half:.3g} | {_fmt(m.time_to_accuracy)} | "
                f"{100 * m.saturated_fraction:.1f} % | {m.max_abs_lambda_1:.3g} |")
    return ["## Closed-loop metrics (Figures 4-7), with and without the compensator", "",
            "All else equal: the same plant, gains, sampling and estimate b_hat; \"off\" is "
            "`controller.compensation = \"none\"` (plain sliding-mode control with saturation).",
            "", *rows, ""]


#: Metrics compared with and without the compensator (smaller is better for each).
COMPARED = ("rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
            "max_abs_tracking_error_second_half", "time_to_accuracy", "saturated_fraction",
            "control_total_variation")


def _better(a: float | None, b: float | None) -> str:
    if a is None and b is None:
        return "neither settles"
    if a is None or b is None:
        return "off" if a is None else "on"
    return "on" if a < b else ("off" if b < a else "equal")


def _better_table(runs, without) -> list[str]:
    rows = ["| scenario | metric | Eq. 11 on | off | better |", "|---|---|---|---|---|"]
    for name in runs:
        on, off = runs[name][1], without[name][1]
        for key in COMPARED:
            a, b = getattr(on, key), getattr(off, key)
            rows.append(f"| {name} | {key} | {_fmt(a)} | {_fmt(b)} | {_better(a, b)} |")
    return ["### Which is better, metric by metric (smaller is better; time to mu: "
            "earlier is better, never is worst)", "", *rows, ""]


def _compensation_section(study) -> list[str]:
    best = study.ranked()[0]
    paper = next(v for v in study.variants if (Law.of(v.law), Compensation.of(v.compensation))
                 == (Law.SMC, Compensation.PAPER))
    rank = study.ranked().index(paper) + 1
    return ["## Which law and compensation track best (`smcde compensation`)", "",
            f"{study.scenario.name}, both laws, every compensation, all else equal (the same "
            f"estimate b_hat), ranked by {study.criterion}. Best: **{best.law} / "
            f"{best.compensation}** ({best.criterion:.3g}); the paper's design (smc / paper) "
            f"ranks {rank} of {len(study.variants)} ({paper.criterion:.3g}).", "",
            *study_table(study), "",
            "![|y - y_d|, u and the compensation state of every variant]"
            "(compensation/compensation.png)", ""]


def _feasibility_section(runs) -> list[str]:
    lines = ["## Feasibility verdicts", ""]
    for name, (_, m) in runs.items():
        lines += [f"- **{name}**: {m.feasibility.verdict}"]
    return [*lines, ""]


def _comparison_block(c: Comparison, title: str, figure: str) -> list[str]:
    s = c.summary()
    lines = [f"### {title}", "",
             f"Data: {c.data}. Unknowns: {', '.join(c.names)} (true "
             f"{', '.join(f'{v:g}' for v in c.true_values)}). R = {c.repeats} seeds; for each "
             f"seed DE and PSO start from the same initial population of NP = {c.population} "
             f"and spend the same {s['de']['evaluations_per_run']:.0f} evaluations. Threshold: "
             f"J <= {c.threshold:.6g}.", ""]
    if c.lstsq is not None:
        shown = ", ".join(f"{k} = {v:.12g}" for k, v in zip(c.names, c.lstsq))
        lines += [f"Exact reference (closed-form least squares; J is quadratic in the "
                  f"parameters): {shown}.", ""]
    lines += ["| | DE | PSO |", "|---|---|---|"]
    lines += [f"| {label} | {de} | {pso} |" for label, de, pso in comparison_rows(c)]
    lines += ["", f"![best J per generation, median and interquartile band]({figure})", ""]
    return lines


def _estimation_section(runs, c: Comparison, harder: Comparison) -> list[str]:
    lines = ["## Estimation of b: DE against PSO (Figure 3)", ""]
    lines += _comparison_block(c, "b of the printed motor", "fig3_convergence.png")
    lines += ["## Estimation with two unknowns: DE against PSO", ""]
    lines += _comparison_block(harder, "Two unknowns (b and tau of liu-motor, x2' = -x2 / tau "
                               "+ b u + d), noisy data",
                               "harder-identification/fig3_convergence.png")
    for name, (result, _) in runs.items():
        est = result.estimation
        if est is not None:
            lines.append(f"- {name}: DE (seed {est.settings['seed']}) b_hat = {est.x['b']:.12g}"
                         f" against b = {result.scenario.plant.b:g}, J = {est.fun:.3g}, "
                         f"{est.nfev} evaluations; {'; '.join(est.message.splitlines())}.")
    return [*lines, ""]


def _choices_section(scenarios: dict[str, Scenario]) -> list[str]:
    lines = ["## Unprinted choices and why", ""]
    seen = set()
    for name, sc in scenarios.items():
        for key, why in sc.notes.items():
            if (key, why) in seen:
                continue
            seen.add((key, why))
            lines.append(f"- `{key}` ({name}): {why}")
    return [*lines, ""]
