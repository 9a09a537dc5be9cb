"""The ``smcde`` command line: parses, calls the API, prints.

Exit status: 0 on success, 2 for invalid input (scenario, expression, data file,
output folder), 1 when a run fails (e.g. diverges). ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .comparison import compare_optimizers
from .errors import DataError, ScenarioError, SmcdeError
from .estimate import estimate
from .feasibility import feasibility
from .files import atomic_write_text
from .metrics import Metrics, compute_metrics
from .outputs import OutputDirError, prepare_out_dir, to_json, write_estimation, write_simulation
from .plots_estimation import write_convergence
from .progress import terminal_progress
from .report import reproduce
from .scenario import builtin_scenarios, load_scenario
from .simulate import simulate

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smcde",
        description="Sliding-mode tracking control with saturated inputs (Ma & Zhang, 2017).")
    parser.add_argument("--version", action="version", version=f"smcde {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="run the closed loop of a scenario")
    sim.add_argument("scenario", help="a scenario TOML file or a built-in name")
    sim.add_argument("--out", type=Path, default=None,
                     help="output folder (default: smcde-out/<scenario name>)")
    sim.add_argument("--force", action="store_true",
                     help="write into a non-empty output folder")

    feas = sub.add_parser("feasibility", help="can the input limit track the reference?")
    feas.add_argument("scenario", help="a scenario TOML file or a built-in name")

    est = sub.add_parser("estimate", help="estimate b and parameters of f (DE, PSO, lstsq)")
    est.add_argument("scenario", help="a scenario TOML file or a built-in name")
    est.add_argument("--data", type=Path, default=None,
                     help="CSV log: t,u,y[,x_2..] (output error) or u,Y (equation error); "
                          "default: run the identification experiment on the true plant")
    est.add_argument("--method", choices=("de", "pso", "lstsq"), default=None,
                     help="default: estimation.method")
    est.add_argument("--out", type=Path, default=None,
                     help="output folder (default: smcde-out/<name>-estimate)")
    est.add_argument("--force", action="store_true", help="write into a non-empty folder")

    cmp_ = sub.add_parser("compare", help="DE against PSO over R seeds (Figure 3)")
    cmp_.add_argument("scenario", help="a scenario TOML file or a built-in name")
    cmp_.add_argument("--repeats", type=int, default=None, help="R (default estimation.repeats)")
    cmp_.add_argument("--out", type=Path, default=None,
                      help="output folder (default: smcde-out/<name>-compare)")
    cmp_.add_argument("--force", action="store_true", help="write into a non-empty folder")

    rep = sub.add_parser("reproduce", help="the paper's Section 4 end to end, with REPORT.md")
    rep.add_argument("--out", type=Path, default=Path("smcde-out/reproduce"),
                     help="output folder (default: smcde-out/reproduce)")
    rep.add_argument("--repeats", type=int, default=None,
                     help="seeds of the DE/PSO comparison (default 30)")
    rep.add_argument("--force", action="store_true", help="write into a non-empty folder")

    sub.add_parser("scenarios", help="list the built-in scenarios")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except (ScenarioError, DataError, OutputDirError) as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SmcdeError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1


def _simulate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    out = prepare_out_dir(args.out or Path("smcde-out") / scenario.name, force=args.force)
    result = simulate(scenario)
    metrics = compute_metrics(result)
    write_simulation(result, metrics, out)
    print(_table(scenario.name, metrics))
    if result.estimation is not None:
        est = result.estimation
        print(f"b_hat = {result.b_hat:.10g} estimated by {est.method.upper()} (true b = "
              f"{scenario.plant.b:g}, J = {est.fun:.3g}, {est.nfev} evaluations)")
    print(f"\nfeasibility: {metrics.feasibility.verdict}")
    print(f"\nwrote {out}/ (trajectory.csv, metrics.json, scenario.toml, figures)")
    return 0


def _feasibility(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    b_hat = None
    if scenario.controller.b_hat == "estimate":
        result = estimate(scenario)
        b_hat = result.x["b"]
        print(f"b_hat = {b_hat:.10g} estimated by {result.method.upper()} "
              f"(controller.b_hat = \"estimate\")")
    report = feasibility(scenario, b_hat=b_hat)
    for key, value in report.to_dict().items():
        if key != "verdict":
            print(f"{key:34s} {value:.6g}" if isinstance(value, float) and
                  not isinstance(value, bool) else f"{key:34s} {value}")
    print(f"\n{report.verdict}")
    return 0


def _estimate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    out = prepare_out_dir(args.out or Path("smcde-out") / f"{scenario.name}-estimate",
                          force=args.force)
    result = estimate(scenario, data=args.data, method=args.method)
    write_estimation(result, out)
    print(f"method   {result.method} ({result.form})")
    print(f"data     {result.data}")
    for name, value in result.x.items():
        truth = result.true_values.get(name)
        print(f"{name:8s} {value:.12g}" + ("" if args.data or truth is None else
                                           f"   (true {truth:g})"))
    print(f"J        {result.fun:.6g}\nnfev     {result.nfev}\nnit      {result.nit}")
    print(f"message  {result.message}")
    if args.data is None and "noise-free" in result.data and "disturbance off" in result.data:
        print("note     clean data (the paper's setting): J -> 0 at the true parameters")
    print(f"\nwrote {out}/ (estimation.json, history.csv, estimation.png)")
    return 0


def _compare(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    out = prepare_out_dir(args.out or Path("smcde-out") / f"{scenario.name}-compare",
                          force=args.force)
    comparison = compare_optimizers(scenario, repeats=args.repeats,
                                    progress=terminal_progress("seeds"))
    write_convergence(comparison, out / "fig3_convergence.png")
    atomic_write_text(out / "comparison.json", to_json(comparison.summary()))
    print(_comparison_table(comparison))
    print(f"\nwrote {out}/ (fig3_convergence.png, comparison.json)")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    out = prepare_out_dir(args.out, force=args.force)
    rep = reproduce(out, repeats=args.repeats, progress=terminal_progress("DE vs PSO seeds"))
    for name, (result, m) in rep.runs.items():
        print(f"{name}: b = {result.scenario.plant.b:g}, b_hat = {result.b_hat:.10g}, "
              f"max |y - y_d| (2nd half) = {m.max_abs_tracking_error_second_half:.3g}, "
              f"time to mu = {m.time_to_accuracy if m.time_to_accuracy is not None else 'never'}"
              f", feasible: {'yes' if m.feasibility.feasible else 'NO'}")
        print(f"  {m.feasibility.headline}")
    print()
    print(_comparison_table(rep.comparison))
    print(f"\nwrote {rep.report}")
    return 0


def _comparison_table(c) -> str:
    s = c.summary()
    rows = [("", "DE", "PSO")]
    for key, label in (("median_generations_to_threshold", "median generations to threshold"),
                       ("median_evaluations_to_threshold", "median evaluations to threshold"),
                       ("reached_fraction", "share reaching the threshold"),
                       ("median_final_J", "median final J"),
                       ("median_max_abs_error", "median max |theta_hat - theta|"),
                       ("median_wall_time", "median wall time [s]")):
        rows.append((label, f"{s['de'][key]:.4g}", f"{s['pso'][key]:.4g}"))
    width = max(len(r[0]) for r in rows)
    head = (f"DE vs PSO, R = {c.repeats} seeds, NP = {c.population}, same initial population "
            f"and {s['de']['evaluations_per_run']:.0f} evaluations each, threshold "
            f"J <= {c.threshold:g}")
    return head + "\n" + "\n".join(f"{a:<{width}}  {b:>12}  {d:>12}" for a, b, d in rows)


def _scenarios(args: argparse.Namespace) -> int:
    for name, description in builtin_scenarios().items():
        print(f"{name:22s} {description}")
    return 0


def _table(name: str, m: Metrics) -> str:
    tta = "never" if m.time_to_accuracy is None else f"{m.time_to_accuracy:.4g} s"
    rows = [
        ("scenario", name),
        ("rms |y - y_d|", f"{m.rms_tracking_error:.4g}"),
        ("max |y - y_d|", f"{m.max_abs_tracking_error:.4g}"),
        ("max |y - y_d|, 2nd half", f"{m.max_abs_tracking_error_second_half:.4g}"),
        (f"time to |y - y_d| <= mu = {m.mu:g}", tta),
        ("saturated fraction", f"{100 * m.saturated_fraction:.1f} %"),
        ("control total variation", f"{m.control_total_variation:.4g}"),
        ("max |lambda_1|", f"{m.max_abs_lambda_1:.4g}"),
        ("feasible", "yes" if m.feasibility.feasible else "NO"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


_COMMANDS = {"simulate": _simulate, "feasibility": _feasibility, "estimate": _estimate,
             "compare": _compare, "reproduce": _reproduce, "scenarios": _scenarios}
