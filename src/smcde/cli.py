"""The ``smcde`` command line: parses, calls the API, prints.

Exit status: 0 on success, 2 for invalid input (scenario, expression, output
folder), 1 when a run fails (e.g. diverges). ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .errors import ScenarioError, SmcdeError
from .feasibility import feasibility
from .metrics import Metrics, compute_metrics
from .outputs import OutputDirError, prepare_out_dir, write_simulation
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

    sub.add_parser("scenarios", help="list the built-in scenarios")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except (ScenarioError, OutputDirError) as exc:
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
    print(f"\nfeasibility: {metrics.feasibility.verdict}")
    print(f"\nwrote {out}/ (trajectory.csv, metrics.json, scenario.toml, figures)")
    return 0


def _feasibility(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    report = feasibility(scenario)
    for key, value in report.to_dict().items():
        if key != "verdict":
            print(f"{key:34s} {value:.6g}" if isinstance(value, float) and
                  not isinstance(value, bool) else f"{key:34s} {value}")
    print(f"\n{report.verdict}")
    return 0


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


_COMMANDS = {"simulate": _simulate, "feasibility": _feasibility, "scenarios": _scenarios}
