"""The options of ``simulate`` (run in :mod:`smcde.cli.main`) and the ``scenarios`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ScenarioError
from ..scenario.load import builtin_scenarios, builtin_text
from .options import at_least

__all__ = ["add_simulate_parser", "add_scenarios_parser", "scenarios_command", "LARGE_CSV",
           "LONG_RUN"]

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
