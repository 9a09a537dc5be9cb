"""``smcde reproduce``: the paper's Section 4 end to end, and ``REPORT.md``.

Runs the Section 4 motor as printed (``paper-motor``) and its nearest feasible
variant (``paper-motor-feasible``): the DE-versus-PSO comparison of Figure 3 on
the printed scenario's identification experiment, a DE estimate of b for each
scenario, the closed loop with that estimate, Figures 3-7, and a report that
says what the runs show, including where they contradict the paper.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..engine.metrics import Metrics, compute_metrics
from ..engine.simulate import SimulationResult, run_problem
from ..estimation.comparison import Comparison, compare_optimizers
from ..estimation.pipeline import resolve_scenario
from ..files import atomic_write_text
from ..scenario.load import load_scenario
from ..scenario.spec import Scenario
from .outputs import comparison_rows, versions, write_comparison, write_simulation
from .plots import FIGURES

__all__ = ["reproduce", "Reproduction", "SCENARIOS"]

#: The scenarios ``smcde reproduce`` runs: the paper as printed, then the feasible variant.
SCENARIOS = ("paper-motor", "paper-motor-feasible")


@dataclass(frozen=True)
class Reproduction:
    """Everything ``smcde reproduce`` computed.

    Attributes
    ----------
    runs : dict of str to (SimulationResult, Metrics)
        Per scenario name.
    comparison : Comparison
        DE against PSO on the printed scenario's experiment.
    report : Path
        The written ``REPORT.md``.
    """

    runs: dict[str, tuple[SimulationResult, Metrics]]
    comparison: Comparison
    report: Path


def reproduce(out_dir: str | Path, *, repeats: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> Reproduction:
    """Run Section 4 as printed and its feasible variant; write figures and REPORT.md.

    Parameters
    ----------
    out_dir : path
        Output folder (created); one sub-folder per scenario.
    repeats : int, optional
        Seeds R of the DE/PSO comparison; default ``estimation.repeats`` (30).
    progress : callable, optional
        ``progress(done, total)`` after each comparison seed.
    """
    out = Path(out_dir)
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    comparison = compare_optimizers(scenarios["paper-motor"], repeats=repeats,
                                    progress=progress)
    write_comparison(comparison, out, seed=scenarios["paper-motor"].estimation.seed)
    runs = {}
    for name, scenario in scenarios.items():
        result = run_problem(resolve_scenario(scenario))
        metrics = compute_metrics(result)
        write_simulation(result, metrics, out / name)
        runs[name] = (result, metrics)
    text = render_report(scenarios, runs, comparison)
    report = atomic_write_text(out / "REPORT.md", text)
    return Reproduction(runs=runs, comparison=comparison, report=report)


def _fmt(value: float | None, spec: str = ".4g") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "never"
    return format(value, spec)


def render_report(scenarios: dict[str, Scenario],
                  runs: dict[str, tuple[SimulationResult, Metrics]],
                  comparison: Comparison) -> str:
    """The text of REPORT.md."""
    printed, feasible = (runs[n] for n in SCENARIOS)
    lines = ["# Ma & Zhang (2017), Section 4, reproduced by smcde", ""]
    v = versions()
    lines += [f"smcde {v['smcde']}, Python {v['python']}, NumPy {v['numpy']}, SciPy "
              f"{v['scipy']}, SymPy {v['sympy']}.", ""]
    lines += _verdict_section(printed, feasible, comparison)
    lines += _closed_loop_table(runs)
    lines += _feasibility_section(runs)
    lines += _estimation_section(runs, comparison)
    for name, (result, _) in runs.items():
        lines += [f"## Closed loop: {name}", "", scenarios[name].description, ""]
        for fig, caption in FIGURES.items():
            if (fig != "fig6_speed.png") or result.x.shape[1] > 1:
                lines += [f"![{caption}]({name}/{fig})", ""]
    lines += _choices_section(scenarios)
    return "\n".join(lines) + "\n"


def _verdict_section(printed, feasible, comparison: Comparison) -> list[str]:
    (_, pm), (_, fm) = printed, feasible
    s = comparison.summary()
    de, pso = s["de"]["median_generations_to_threshold"], \
        s["pso"]["median_generations_to_threshold"]
    thr = f"J <= {comparison.threshold:g}"
    if math.isnan(de) and math.isnan(pso):
        speed = f"Neither DE nor PSO reached {thr} in the median run."
    elif math.isnan(pso) or (not math.isnan(de) and de < pso):
        factor = "" if math.isnan(pso) else f", {pso / max(de, 1):.1f} times fewer generations"
        speed = (f"DE reached {thr} in a median of {_fmt(de)} generations, PSO in "
                 f"{_fmt(pso)}: DE is faster here{factor}, as the paper says.")
    elif math.isnan(de) or pso < de:
        speed = (f"PSO reached {thr} in a median of {_fmt(pso)} generations, DE in "
                 f"{_fmt(de)}: here PSO is faster, contrary to the paper's claim that DE "
                 "converges much faster.")
    else:
        speed = f"DE and PSO reached {thr} in the same median number of generations ({de:g})."
    return [
        "## What the runs show", "",
        f"- **The printed example cannot track.** {pm.feasibility.headline}",
        f"  Measured: max |y - y_d| over the second half = "
        f"{pm.max_abs_tracking_error_second_half:.3g} against mu = {pm.mu:g}; the input is "
        f"saturated {100 * pm.saturated_fraction:.0f} % of the time. The paper's claim of "
        "high-precision tracking does not hold for its own printed numbers.",
        f"- **The feasible variant tracks.** With u_max = 0.5: max |y - y_d| over the second "
        f"half = {fm.max_abs_tracking_error_second_half:.3g}, |y - y_d| <= mu from "
        f"t = {_fmt(fm.time_to_accuracy)} s on.",
        f"- **Estimation.** {speed}",
        "",
    ]


def _closed_loop_table(runs) -> list[str]:
    rows = ["| scenario | b | b_hat (DE) | J | feasible | rms error | max error, 2nd half | "
            "time to mu | saturated | max abs lambda_1 |", "|---" * 10 + "|"]
    for name, (result, m) in runs.items():
        est = result.estimation
        rows.append(
            f"| {name} | {result.scenario.plant.b:g} | {result.b_hat:.10g} | "
            f"{_fmt(est.fun if est else None, '.3g')} | "
            f"{'yes' if m.feasibility.feasible else 'NO'} | {m.rms_tracking_error:.3g} | "
            f"{m.max_abs_tracking_error_second_half:.3g} | {_fmt(m.time_to_accuracy)} | "
            f"{100 * m.saturated_fraction:.1f} % | {m.max_abs_lambda_1:.3g} |")
    return ["## Closed-loop metrics (Figures 4-7)", "", *rows, ""]


def _feasibility_section(runs) -> list[str]:
    lines = ["## Feasibility verdicts", ""]
    for name, (_, m) in runs.items():
        f = m.feasibility
        lines += [f"- **{name}**: {f.verdict} (authority |b| u_max = {f.authority:.4g}, "
                  f"D = {f.disturbance_bound:g}, peak required |u| = {f.peak_required_u:.4g}, "
                  f"switching demand eta/|b_hat| = {f.switching_demand:.4g})"]
    return [*lines, ""]


def _estimation_section(runs, c: Comparison) -> list[str]:
    s = c.summary()
    lines = ["## Estimation of b: DE against PSO (Figure 3)", "",
             f"Data: {c.data}. R = {c.repeats} seeds; for each seed DE and PSO start from the "
             f"same initial population of NP = {c.population} and spend the same "
             f"{s['de']['evaluations_per_run']:.0f} evaluations. Threshold: "
             f"J <= {c.threshold:g}.", ""]
    if c.lstsq is not None:
        shown = ", ".join(f"{k} = {v:.12g}" for k, v in zip(c.names, c.lstsq))
        lines += [f"Exact reference (closed-form least squares, J is linear in b): {shown}; "
                  f"true: " + ", ".join(f"{k} = {v:g}" for k, v in zip(c.names,
                                                                     c.true_values)), ""]
    lines += ["| | DE | PSO |", "|---|---|---|"]
    lines += [f"| {label} | {de} | {pso} |" for label, de, pso in comparison_rows(c)]
    lines += ["", "![Figure 3: best J per generation, median and interquartile band]"
              "(fig3_convergence.png)", ""]
    for name, (result, _) in runs.items():
        est = result.estimation
        if est is not None:
            lines.append(f"- {name}: DE (seed {est.settings['seed']}) b_hat = {est.x['b']:.12g}"
                         f" against b = {result.scenario.plant.b:g}, J = {est.fun:.3g}, "
                         f"{est.nfev} evaluations; {est.message}.")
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
