"""The ``smcde`` command line: parses, calls the API, prints.

Exit status: 0 on success, 2 for invalid input (scenario, expression, data file,
output folder), 1 when a run fails (e.g. diverges). ``--debug`` shows the traceback.
``smcde feasibility`` exits by its verdict: 0 FEASIBLE, 3 NOT GUARANTEED, 4 INFEASIBLE.
``smcde estimate`` exits 4 when the estimate cannot be trusted (``determined = false``
in estimation.json: the parameters not determined, residuals that are not white or
follow the input, a badly conditioned log, r2 < 0, an estimate at a bound; the
warnings say why); its files are written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .. import __version__
from ..analysis.feasibility import feasibility_report
from ..engine.metrics import Metrics, compute_metrics
from ..engine.simulate import run_problem
from ..errors import (
    ArgumentError,
    DataError,
    Finding,
    Interrupted,
    OutputDirError,
    OutputError,
    ResumeError,
    ScenarioError,
    SmcdeError,
)
from ..estimation.comparison import compare_optimizers
from ..estimation.estimate import estimate as smcde_estimate
from ..estimation.pipeline import resolve
from ..estimation.saved import read_estimate, with_estimate
from ..files import atomic_write_text, output_set
from ..reports.outputs import (
    comparison_rows,
    prepare_out_dir,
    write_comparison,
    write_estimation,
    write_simulation,
)
from ..reports.reproduce import reproduce
from ..runtime.arguments import sequence
from ..runtime.cluster import max_local_workers
from ..runtime.resources import (
    check_memory,
    comparison_bytes,
    estimation_bytes,
    memory_limit,
    simulation_bytes,
)
from ..runtime.threads import restore_handlers
from ..runtime.timing import time_limit
from ..scenario.channels import ChannelsScenario
from ..scenario.load import load_scenario, many_inputs_outputs
from .compensation import add_compensation_parser, compensation_command
from .export import add_export_parser, export_command
from .feasibility import VERDICT_STATUS, channels_feasibility_command, feasibility_lines
from .options import (
    UNEXPECTED,
    OneLineParser,
    add_max_memory,
    at_least,
    check_run_memory,
    default_out,
    unexpected,
)
from .overlay import add_overlay_parser, overlay_command
from .progress import (
    close_bars,
    note,
    printable_output,
    shown,
    silence_stdout,
    terminal_progress,
    terminate_as_interrupt,
)
from .simulate import (
    LARGE_CSV,
    LONG_RUN,
    add_scenarios_parser,
    add_simulate_parser,
    scenarios_command,
    simulate_channels,
)
from .studies import montecarlo_command, tune_command

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="smcde",
        description="Sliding-mode tracking control with saturated inputs (Ma & Zhang, 2017).")
    parser.add_argument("--version", action="version", version=f"smcde {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    add_simulate_parser(sub)

    feas = sub.add_parser("feasibility", help="can the input limit track the reference?")
    feas.add_argument("scenario", help="a scenario TOML file or a built-in name")
    feas.add_argument("--details", action="store_true",
                      help="every field of the report and every sentence of the verdict")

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
    cmp_.add_argument("--repeats", type=at_least(1), default=None,
                      help="R >= 1 (default estimation.repeats)")
    cmp_.add_argument("--out", type=Path, default=None,
                      help="output folder (default: smcde-out/<name>-compare)")
    cmp_.add_argument("--force", action="store_true", help="write into a non-empty folder")

    rep = sub.add_parser("reproduce", help="the paper's Section 4 end to end, with REPORT.md")
    rep.add_argument("--out", type=Path, default=Path("smcde-out/reproduce"),
                     help="output folder (default: smcde-out/reproduce)")
    rep.add_argument("--repeats", type=at_least(1), default=None,
                     help="seeds of the DE/PSO comparison, >= 1 (default 30)")
    rep.add_argument("--no-figures", action="store_true",
                     help="write the data, summary.json and REPORT.md but draw no figure")
    rep.add_argument("--force", action="store_true", help="write into a non-empty folder")

    mc = sub.add_parser("montecarlo", help="robustness over sampled plants and gains")
    mc.add_argument("scenario", help="a scenario TOML file or a built-in name")
    mc.add_argument("--samples", type=at_least(1), required=True,
                    help="number of variants N >= 1")
    mc.add_argument("--vary", action="append", default=[], metavar="KEY=DIST(a,b)",
                    help="e.g. b=uniform(15,30), u_max=normal(0.43,0.02); repeatable")
    mc.add_argument("--seed", type=at_least(0), default=0, help="sampling seed >= 0 (default 0)")
    _add_common(mc, "montecarlo")
    _add_resume(mc)

    tn = sub.add_parser("tune", help="tune controller gains by DE ([tune] of the scenario)")
    tn.add_argument("scenario", help="a scenario TOML file or a built-in name")
    _add_common(tn, "tune")
    _add_resume(tn)

    add_compensation_parser(sub)
    add_overlay_parser(sub)
    for name, command in sub.choices.items():  # every command that runs simulations
        if name not in ("scenarios",):
            add_max_memory(command)
    add_export_parser(sub)  # after: its target subcommand has its own --max-memory
    add_scenarios_parser(sub)
    return parser


def _add_resume(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from the partial results in --out")


def _add_common(p: argparse.ArgumentParser, suffix: str) -> None:
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: smcde-out/<name>-{suffix})")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder")
    p.add_argument("--threads", type=at_least(1), default=None,
                   help="threads on this machine, >= 1 (default: all cores)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask distributed scheduler, e.g. tcp://host:8786")
    where.add_argument("--workers", type=at_least(1, max_local_workers,
                                                  " (4 per core of this machine)"),
                       default=None,
                       help="run on an in-process Dask LocalCluster with N >= 1 workers")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (argparse's too: it never raises).

    Whatever it prints has its control characters escaped (a scenario named with
    terminal escape sequences is shown, not obeyed)."""
    with printable_output():
        try:
            sequence("argv", argv, str, what="str", none=True)
        except ArgumentError as exc:
            print(f"error: {shown(exc)}", file=sys.stderr)
            return 2
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, exit 2), --help or --version (0)
        return exc.code if isinstance(exc.code, int) else 2
    previous = terminate_as_interrupt()
    try:
        with memory_limit(getattr(args, "max_memory", None)), \
                time_limit(getattr(args, "max_time", None), announce=note):
            _single_input_only(args)
            status = _COMMANDS[args.command](args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:  # `smcde ... | head`: the reader has all it wants
        silence_stdout()
        return 0
    except Interrupted as exc:
        print(f"interrupted: {shown(exc)}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except SmcdeError as exc:
        if args.debug:
            raise
        message, status = _explain(exc)
        print(f"error: {shown(message)}", file=sys.stderr)
        return status
    except UNEXPECTED as exc:  # bad input that reached a library or the system unchecked
        if args.debug:
            raise
        message, status = unexpected(exc)
        print(f"error: {shown(message)}", file=sys.stderr)
        return status
    finally:
        close_bars()  # a bar still drawn (an error, an interrupt) goes with the command
        restore_handlers(previous)


#: The commands built for multi-input scenarios (the others refuse them in one line).
_MANY_INPUTS = ("simulate", "estimate", "feasibility", "tune", "compensation", "montecarlo",
                "export", "overlay")


def _single_input_only(args: argparse.Namespace) -> None:
    """Refuse a multi-input scenario in a command that is not built for one yet."""
    source = getattr(args, "scenario", None)
    if args.command in _MANY_INPUTS or not isinstance(source, str):
        return
    outputs = many_inputs_outputs(source)
    if outputs:
        raise ScenarioError(Finding("plant.outputs", (
            f"= {outputs}: smcde {args.command} does not take multi-input scenarios yet "
            f"(built for m > 1: smcde {', smcde '.join(_MANY_INPUTS)}; see "
            "docs/many-inputs.md)")))


def _explain(exc: SmcdeError) -> tuple[str, int]:
    """The message (in terms of the command line's flags) and the exit status of an error."""
    if isinstance(exc, ResumeError):
        return f"{exc}; run without --resume to start afresh", 2
    if isinstance(exc, OutputDirError):
        what = {"not a folder": "exists and is not a folder",
                "not writable": f"cannot be created or written to ({exc.detail})"}.get(
            exc.reason, "folder is not empty; pass --force to overwrite its files, or choose "
                        "another folder")
        return f"--out {exc.path}: {what}", 2
    return str(exc), 2 if isinstance(exc, (ScenarioError, DataError, OutputError)) else 1


def _simulate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):
        return simulate_channels(args, scenario)
    if args.force_estimation and args.estimation is None:
        raise ScenarioError("--force-estimation applies an --estimation FILE; none was given")
    if args.estimation is not None:
        scenario = with_estimate(scenario, read_estimate(args.estimation, scenario,
                                                         force=args.force_estimation))
    check_run_memory(scenario, simulation_bytes(scenario, figures=True))
    out = prepare_out_dir(args.out or default_out(scenario.name), force=args.force)
    problem = resolve(scenario)
    check_memory(simulation_bytes(problem, figures=True))  # substeps = "auto" known now
    steps = (len(problem.t) - 1) * problem.substeps
    if steps > LONG_RUN and sys.stderr.isatty():  # one compiled call: no bar, a line first
        print(f"simulating {len(problem.t)} samples x {problem.substeps} RK4 steps ...",
              file=sys.stderr, flush=True)
    result = run_problem(problem)
    metrics = compute_metrics(result)
    every = None if args.no_trajectory else args.log_every
    if every is not None and result.csv_bytes(every) > LARGE_CSV:
        print(f"warning: trajectory.csv will be about {result.csv_bytes(every) / 2**30:.1f} "
              f"GiB ({-(-len(result.t) // every)} rows); --log-every K or --no-trajectory "
              "writes less", file=sys.stderr)
    figures = sum(p.suffix == ".png" for p in write_simulation(result, metrics, out,
                                                              trajectory_every=every))
    print(_table(scenario.name, metrics))
    if result.estimation is not None:
        est = result.estimation
        print(f"b_hat = {result.b_hat:.10g} estimated by {est.method.upper()} (true b = "
              f"{scenario.plant.b:g}, J = {est.fun:.3g}, {est.nfev} evaluations)")
    elif args.estimation is not None:
        print(f"b_hat = {result.b_hat:.10g} from {shown(args.estimation)}")
    print(f"\nfeasibility: {metrics.feasibility.verdict}")
    csv = "" if every is None else ("trajectory.csv, " if every == 1 else
                                    f"trajectory.csv (every {every}th sample), ")
    print(f"\nwrote {shown(out)}/ ({csv}metrics.json, scenario.toml, {figures} figures)")
    return 0


def _feasibility(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):
        return channels_feasibility_command(scenario, details=args.details)
    check_run_memory(scenario, simulation_bytes(scenario))
    problem = resolve(scenario)
    est = problem.controller.estimation
    if est is not None:
        print(f"b_hat = {problem.controller.b_hat:.10g} estimated by {est.method.upper()} "
              f"(controller.b_hat = \"estimate\")")
    report = feasibility_report(problem)
    print("\n".join(feasibility_lines(report, problem, details=args.details)))
    return VERDICT_STATUS[report.classification]


def _estimate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):
        return _estimate_channels(args, scenario)
    if args.data is None:  # a log is measured once read (smcde.estimate checks it)
        check_run_memory(scenario, estimation_bytes(scenario))
    out = prepare_out_dir(args.out or default_out(scenario.name, "estimate"),
                          force=args.force)
    result = smcde_estimate(scenario, data=args.data, method=args.method,
                            progress=terminal_progress("generations"))
    with output_set(out):  # one set: a signal leaves the old files or the new ones
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
        write_estimation(result, out, scenario=scenario)
    print(f"method   {result.method} ({result.form})")
    print(f"data     {shown(result.data)}")
    for name, value in result.x.items():
        truth, (lo, hi) = result.true_values.get(name), result.uncertainty[name]["ci95"]
        print(f"{name:8s} {value:.12g}   ci95 {lo:.6g} .. {hi:.6g}"
              + ("" if args.data or truth is None else f"   (true {truth:g})"))
    for name, entry in result.fixed.items():  # what the model took as known, from where
        print(f"{name:8s} {entry['value']:.12g}   fixed, from {entry['source']}")
    print(f"J        {result.fun:.6g}\nnfev     {result.nfev}\nnit      {result.nit}")
    print("fit      " + ", ".join(f"{k} = {v:.4g}" for k, v in result.fit.items()))
    first, *warnings = result.message.splitlines()  # the WARNING: lines follow the first
    print(f"message  {first}")
    if args.data is None and "noise-free" in result.data and "disturbance off" in result.data:
        print("note     clean data (the paper's setting): J -> 0 at the true parameters")
    if not result.determined:
        print("result   NOT DETERMINED: this estimate cannot be trusted "
              f"({len(warnings)} warning(s) below, {result.diagnostics.get('nfev', 0)} "
              "evaluations spent searching for other minima); exit status 4")
    print(f"\nwrote {shown(out)}/ (estimation.json, history.csv, estimation.png)")
    print("\n".join(warnings), file=sys.stderr, end="\n" if warnings else "")
    return 0 if result.determined else 4


def _estimate_channels(args: argparse.Namespace, scenario: ChannelsScenario) -> int:
    """``smcde estimate`` of a multi-input scenario: estimation.json and history.csv."""
    out = prepare_out_dir(args.out or default_out(scenario.name, "estimate"),
                          force=args.force)
    result = smcde_estimate(scenario, data=args.data, method=args.method,
                            progress=terminal_progress("generations"))
    with output_set(out):
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
        write_estimation(result, out, figures=False)
    print(f"method   {result.method} ({result.form}, {scenario.outputs} channels, each "
          "divided by its data's std)")
    print(f"data     {shown(result.data)}")
    for name, value in result.x.items():
        truth, (lo, hi) = result.true_values.get(name), result.uncertainty[name]["ci95"]
        print(f"{name:8s} {value:.12g}   ci95 {lo:.6g} .. {hi:.6g}"
              + ("" if truth is None else f"   (true {truth:g})"))
    for name, entry in result.fixed.items():
        print(f"{name:8s} {entry['value']:.12g}   fixed, from {entry['source']}")
    print(f"J        {result.fun:.6g}\nnfev     {result.nfev}\nnit      {result.nit}")
    for i, fit in enumerate(result.fit, start=1):
        print(f"fit y_{i}  " + ", ".join(f"{k} = {v:.4g}" for k, v in fit.items()))
    first, *warnings = result.message.splitlines()
    print(f"message  {first}")
    if not result.determined:
        print(f"result   NOT DETERMINED ({len(warnings)} warning(s) below); exit status 4")
    print(f"\nwrote {shown(out)}/ (estimation.json, history.csv; no figure for many inputs)")
    print("\n".join(warnings), file=sys.stderr, end="\n" if warnings else "")
    return 0 if result.determined else 4


def _compare(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    check_run_memory(scenario, comparison_bytes(scenario, args.repeats))
    out = prepare_out_dir(args.out or default_out(scenario.name, "compare"),
                          force=args.force)
    comparison = compare_optimizers(scenario, repeats=args.repeats,
                                    progress=terminal_progress("seeds"))
    with output_set(out):
        write_comparison(comparison, out, seed=scenario.estimation.seed)
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
    print(_comparison_table(comparison))
    print(f"\nwrote {shown(out)}/ (fig3_convergence.png, comparison.json)")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    out = prepare_out_dir(args.out, force=args.force)
    written = reproduce(out, repeats=args.repeats, figures=not args.no_figures,
                        progress=terminal_progress("DE vs PSO seeds"), workers=None)
    rep = written.results
    for name, (result, m) in rep.runs.items():
        print(f"{shown(name)}: b = {result.scenario.plant.b:g}, b_hat = {result.b_hat:.10g}, "
              f"max |y - y_d| (2nd half) = {m.max_abs_tracking_error_second_half:.3g}, "
              f"time to mu = {m.time_to_accuracy if m.time_to_accuracy is not None else 'never'}"
              f", verdict: {m.feasibility.classification}")
        print(f"  {m.feasibility.headline}")
        off = rep.without[name][1]
        print(f"  without the Eq. 11 compensator: max |y - y_d| (2nd half) = "
              f"{off.max_abs_tracking_error_second_half:.3g}, time to mu = "
              f"{off.time_to_accuracy if off.time_to_accuracy is not None else 'never'}")
    print()
    print(_comparison_table(rep.comparison))
    print()
    print("two unknowns (b, tau of liu-motor), noisy data:")
    print(_comparison_table(rep.harder))
    print(f"\nwrote {shown(written.report)} and {shown(written.summary)}")
    return 0


def _comparison_table(c) -> str:
    rows = [("", "DE", "PSO"), *comparison_rows(c)]
    width = max(len(r[0]) for r in rows)
    s = c.summary()
    head = (f"DE vs PSO, R = {c.repeats} seeds, NP = {c.population}, same initial population "
            f"and {s['de']['evaluations_per_run']:.0f} evaluations each, threshold "
            f"J <= {c.threshold:g}")
    return head + "\n" + "\n".join(f"{a:<{width}}  {b:>12}  {d:>12}" for a, b, d in rows)


def _table(name: str, m: Metrics) -> str:
    tta = "never" if m.time_to_accuracy is None else f"{m.time_to_accuracy:.4g} s"
    rows = [
        ("scenario", shown(name)),
        ("rms |y - y_d|", f"{m.rms_tracking_error:.4g}"),
        ("max |y - y_d|", f"{m.max_abs_tracking_error:.4g}"),
        ("max |y - y_d|, 2nd half", f"{m.max_abs_tracking_error_second_half:.4g}"),
        (f"time to |y - y_d| <= mu = {m.mu:g}", tta),
        ("saturated fraction", f"{100 * m.saturated_fraction:.1f} %"),
        ("control total variation", f"{m.control_total_variation:.4g}"),
        ("max |lambda_1|", f"{m.max_abs_lambda_1:.4g}"),
        ("verdict", m.feasibility.classification),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


_COMMANDS = {"simulate": _simulate, "feasibility": _feasibility, "estimate": _estimate,
             "compare": _compare, "reproduce": _reproduce, "montecarlo": montecarlo_command,
             "tune": tune_command, "compensation": compensation_command,
             "export": export_command, "overlay": overlay_command,
             "scenarios": scenarios_command}
