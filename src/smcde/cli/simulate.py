"""The options of ``simulate`` (run in :mod:`smcde.cli.main`) and the ``scenarios`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..engine.channels_simulate import channels_metrics, run_channels_problem
from ..errors import ScenarioError
from ..model.channels import resolve_channels
from ..reports.channels_outputs import write_channels_simulation
from ..reports.outputs import prepare_out_dir
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.load import builtin_scenarios, builtin_text
from .options import at_least, default_out
from .progress import shown

__all__ = ["add_simulate_parser", "add_scenarios_parser", "scenarios_command",
           "simulate_channels", "LARGE_CSV", "LONG_RUN"]

#: trajectory.csv above this many bytes is announced with its size before it is written.
LARGE_CSV = 1 << 30
#: RK4 steps above which ``simulate`` announces the run on a terminal (a few seconds).
LONG_RUN = 5_000_000


def add_simulate_parser(sub) -> None:
    """Register ``smcde simulate``."""
    sim = sub.add_parser("simulate", help="run the closed loop of a scenario")
    sim.add_argument("scenario", help="a scenario TOML file or a built-in name")
    sim.add_argument("--out", type=Path, default=None,
                     help="output folder (default: smcde-out/<scenario name>)")
    sim.add_argument("--force", action="store_true",
                     help="write into a non-empty output folder")
    sim.add_argument("--estimation", type=Path, default=None, metavar="FILE",
                     help="take b_hat and the f-hat parameters from an estimation.json of "
                          "smcde estimate (the same run as writing them into the scenario)")
    sim.add_argument("--force-estimation", action="store_true",
                     help="apply an --estimation file made for another scenario (its "
                          "name, plant or controller table differ) or recording none")
    sim.add_argument("--log-every", type=at_least(1), default=1, metavar="K",
                     help="write every K-th sample to trajectory.csv, K >= 1 (default 1)")
    sim.add_argument("--no-trajectory", action="store_true",
                     help="do not write trajectory.csv (metrics and figures only)")


def add_scenarios_parser(sub) -> None:
    """Register ``smcde scenarios``."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios, or print one")
    p.add_argument("--show", metavar="NAME", default=None,
                   help="print the TOML of a built-in scenario (a template to copy)")


def scenarios_command(args: argparse.Namespace) -> int:
    """``smcde scenarios [--show NAME]``."""
    names = builtin_scenarios()
    if args.show is not None:
        if args.show not in names:
            raise ScenarioError(f"--show {args.show!r}: not a built-in scenario; built-in: "
                                f"{', '.join(names)}")
        sys.stdout.write(builtin_text(args.show))
        return 0
    for name, description in names.items():
        print(f"{name:22s} {description}")
    return 0


def simulate_channels(args: argparse.Namespace, scenario: ChannelsScenario) -> int:
    """``smcde simulate`` of a multi-input scenario: the run, a table per channel (named
    and in units from ``[names]``), and ``scenario.toml``, ``trajectory.csv``,
    ``metrics.json`` and the figures per channel and per input."""
    if args.estimation is not None or args.force_estimation:
        refuse_many_inputs(scenario, "smcde simulate --estimation")
    out = prepare_out_dir(args.out or default_out(scenario.name), force=args.force)
    result = run_channels_problem(resolve_channels(scenario))
    metrics = channels_metrics(result)
    every = None if args.no_trajectory else args.log_every
    written = write_channels_simulation(result, metrics, out, trajectory_every=every)
    figures = sum(p.suffix == ".png" for p in written)
    names = scenario.names
    print(f"scenario  {shown(scenario.name)} ({scenario.outputs} inputs, orders "
          f"{list(scenario.order)})")
    rows = [("", *(f"channel {i + 1}" for i in range(scenario.outputs)), "worst")]
    if names.states or names.inputs:
        rows.append(("output / input", *(
            shown(f"{names.states[i][0] if names.states else f'y_{i + 1}'} / "
                  f"{names.inputs[i] if names.inputs else f'u_{i + 1}'}")
            for i in range(scenario.outputs)), ""))
    units = [(names.output_unit(i), names.input_unit(i)) for i in range(scenario.outputs)]
    if any(a or b for a, b in units):  # the worst mixes units: it is shown without one
        rows.append(("units (y / u)", *(shown(f"{a or '-'} / {b or '-'}") for a, b in units),
                     ""))
    both = [*metrics.channels, metrics.worst]
    for label, key, form in (("rms |y - y_d|", "rms_tracking_error", ".4g"),
                             ("max |y - y_d|", "max_abs_tracking_error", ".4g"),
                             ("max |y - y_d|, 2nd half", "max_abs_tracking_error_second_half",
                              ".4g"),
                             (f"time to mu [{names.time_unit}]", "time_to_accuracy", ".4g"),
                             ("saturated fraction", "saturated_fraction", ".1%"),
                             ("control total variation", "control_total_variation", ".4g"),
                             ("max |lambda_1|", "max_abs_lambda_1", ".4g")):
        values = [getattr(m, key) for m in both]
        rows.append((label, *("never" if v is None else format(v, form) for v in values)))
    width = max(len(r[0]) for r in rows)
    for row in rows:
        print(f"{row[0]:<{width}}  " + "  ".join(f"{v:>12}" for v in row[1:]))
    csv = "" if every is None else ("trajectory.csv, " if every == 1 else
                                    f"trajectory.csv (every {every}th sample), ")
    print(f"\nwrote {shown(out)}/ ({csv}metrics.json, scenario.toml, {figures} figures)")
    return 0
