"""The ``export`` command: the scenario's controller for the user's own loop.

``smcde export c SCENARIO --out DIR`` writes ``smcde_controller.h`` and
``smcde_controller.c`` (:func:`smcde.export.c_code.export_c`), then compiles them and
replays the first samples of the simulated run through them when a C compiler is
found (:func:`smcde.export.c_check.replay_check`), and says what it found;
``smcde export fmu SCENARIO --out DIR`` writes ``DIR/<name>.fmu``, an FMI 2.0
Co-Simulation FMU of the same controller (:func:`smcde.export.fmu.write_fmu`). The
targets are subcommands.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..estimation.pipeline import resolve
from ..export.c_channels_check import channels_replay_check
from ..export.c_check import replay_check
from ..export.c_code import HEADER_NAME, SOURCE_NAME, export_c
from ..export.fmu import write_fmu
from ..model.channels import ChannelsProblem, resolve_channels
from ..reports.outputs import prepare_out_dir
from ..scenario.channels import ChannelsScenario
from ..scenario.load import load_scenario
from .options import add_max_memory, at_least, check_run_memory, default_out
from .progress import shown

__all__ = ["add_export_parser", "export_command"]


def add_export_parser(sub) -> None:
    """Register ``smcde export <target>`` on the subcommand parsers ``sub``."""
    p = sub.add_parser("export", help="the scenario's controller for your own loop (C code)")
    targets = p.add_subparsers(dest="target", required=True, metavar="TARGET")
    c = _target(targets, "c", "C99 source of the controller (smcde_controller.h/.c), for a "
                              "microcontroller")
    c.add_argument("--check-samples", type=at_least(1), default=2000, metavar="N",
                   help="replay the first N samples of the simulated run through the "
                        "compiled files (default 2000)")
    c.add_argument("--no-check", action="store_true",
                   help="do not compile and replay the files (e.g. no host compiler)")
    f = _target(targets, "fmu", "FMI 2.0 Co-Simulation FMU of the controller (<name>.fmu), "
                                "for Simulink, OpenModelica, FMPy")
    f.add_argument("--no-binary", action="store_true",
                   help="sources only: do not compile the binary for this platform")


def _target(targets, name: str, help: str) -> argparse.ArgumentParser:
    """An export target's parser with the options every target has."""
    p = targets.add_parser(name, help=help)
    p.add_argument("scenario", help="a scenario TOML file or a built-in name")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: smcde-out/<scenario name>-{name})")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder")
    add_max_memory(p)  # b_hat = "estimate" runs the estimation first
    return p


def export_command(args: argparse.Namespace) -> int:
    """``smcde export TARGET``: the command of the target."""
    return {"c": _export_c, "fmu": _export_fmu}[args.target](args)


def _resolved(args: argparse.Namespace, suffix: str, what: str):
    """The scenario resolved (estimating b_hat if it says "estimate"), its out folder."""
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):  # u as an array of m inputs
        out = prepare_out_dir(args.out or default_out(scenario.name, suffix), force=args.force)
        problem = resolve_channels(scenario)
        print(f"{shown(scenario.name)}: m = {scenario.outputs} inputs, orders "
              f"{', '.join(map(str, scenario.order))} (N = {scenario.states} states), Ts = "
              f"{problem.sample_time:g} s, law = {scenario.law}, compensation = "
              f"{scenario.compensation}, switching = {scenario.switching}")
        return problem, out
    check_run_memory(scenario)  # the estimation, when b_hat = "estimate"
    out = prepare_out_dir(args.out or default_out(scenario.name, suffix), force=args.force)
    problem = resolve(scenario)
    est = problem.controller.estimation
    if est is not None:
        print(f"b_hat = {problem.controller.b_hat:.10g} estimated by {est.method.upper()} "
              f"(controller.b_hat = \"estimate\"), baked into {what}")
    cs = problem.scenario.controller
    print(f"{shown(scenario.name)}: n = {problem.order}, Ts = {problem.sample_time:g} s, "
          f"law = {cs.law}, compensation = {cs.compensation}, switching = {cs.switching}")
    return problem, out


def _export_c(args: argparse.Namespace) -> int:
    """Resolve the scenario, write the C files."""
    problem, out = _resolved(args, "c", "the C code")
    export_c(problem, out)
    print(f"\nwrote {shown(out)}/ ({HEADER_NAME}, {SOURCE_NAME})")
    if args.no_check:
        print("replay: not checked (--no-check)")
        return 0
    check = (channels_replay_check if isinstance(problem, ChannelsProblem) else replay_check)(
        problem, out, samples=args.check_samples)
    print(f"replay: {check.message}")
    # exit 1 when the files failed the check (not compiled, not run through, u differs)
    return 1 if check.failed else 0


def _export_fmu(args: argparse.Namespace) -> int:
    """Resolve the scenario, write ``<name>.fmu``; say whether it has a binary."""
    problem, out = _resolved(args, "fmu", "the FMU")
    fmu = write_fmu(problem, out, compiler=False if args.no_binary else None)
    if isinstance(problem, ChannelsProblem):
        m = problem.outputs
        print(f"inputs: {', '.join(fmu.inputs)}; outputs: u_1..u_{m}, faults; no tunable "
              f"parameters; default step {fmu.sample_time:g} s")
    else:
        print(f"inputs: {', '.join(fmu.inputs)}; output: u, faults; tunable parameters: "
              f"{', '.join(fmu.parameters)}; default step {fmu.sample_time:g} s")
    if fmu.binary is not None:
        print(f"binary {shown(fmu.binary)} compiled with {fmu.compiler}")
    elif args.no_binary:
        print("sources only (--no-binary): the importer compiles sources/smcde_fmu.c")
    else:
        print("no C compiler (gcc, cc or clang) on PATH: a source-only FMU, the importer "
              "compiles sources/smcde_fmu.c")
    ts = f"{fmu.sample_time:g} s"
    print(f"timing: doStep from t_k over Ts = {ts} reads the inputs set before it; u after "
          f"the step is u_k, held by the plant over [t_k, t_k + {ts}) (simulate's u at t_k)")
    print(f"\nwrote {shown(fmu.path)}")
    return 0
