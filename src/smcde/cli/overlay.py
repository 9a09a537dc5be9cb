"""The ``overlay`` command: a logged run (rig, C harness, FMU) beside the simulation."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..reports.channels_overlay import channels_overlay, write_channels_overlay
from ..reports.outputs import prepare_out_dir
from ..reports.overlay import overlay, write_overlay
from ..runtime.resources import simulation_bytes
from ..scenario.channels import ChannelsScenario
from ..scenario.load import load_scenario
from .options import check_run_memory, default_out

__all__ = ["add_overlay_parser", "overlay_command"]


def add_overlay_parser(sub) -> None:
    """Register ``smcde overlay`` on the subcommand parsers ``sub``."""
    p = sub.add_parser("overlay", help="a logged run (rig, C harness, FMU) beside the "
                                       "simulation, with the differences")
    p.add_argument("scenario", help="a scenario TOML file or a built-in name")
    p.add_argument("--log", type=Path, required=True, metavar="FILE",
                   help="CSV log: t and any of y, u, x_1..x_n, meas_1..meas_m "
                        "(trajectory.csv's names; with many inputs y_i, u_j, x_q)")
    p.add_argument("--replay", action="store_true",
                   help="also feed the log's measurements to the controller and compare u")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: smcde-out/<name>-overlay)")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder")


def overlay_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if not isinstance(scenario, ChannelsScenario):  # a multi-input run checks its own
        check_run_memory(scenario, simulation_bytes(scenario, figures=True))
    out = prepare_out_dir(args.out or default_out(scenario.name, "overlay"), force=args.force)
    if isinstance(scenario, ChannelsScenario):  # columns y_i, u_j, x_q; figures per channel
        result = channels_overlay(scenario, args.log, replay=args.replay)
        written = write_channels_overlay(result, out)
    else:
        result = overlay(scenario, args.log, replay=args.replay)
        written = write_overlay(result, out)
    rows = [("column", "max |log - sim|", "at t", "RMS", "% of range")]
    for d in result.simulation:
        rows.append((d.column, f"{d.max_abs:.4g}", f"{d.t_max:.6g}", f"{d.rms:.4g}",
                     f"{100 * d.relative:.3g}"))
    for d in result.replay:
        rows.append((f"{d.column} (replay)", f"{d.max_abs:.4g}", f"{d.t_max:.6g}",
                     f"{d.rms:.4g}", f"{100 * d.relative:.3g}"))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    print(f"{scenario.name}: log {result.log}, {len(result.t)} samples, t = "
          f"{result.t[0]:g} .. {result.t[-1]:g} {scenario.names.time_unit}"
          + ("" if result.on_grid else " (between the sample times: the simulation "
                                       "interpolated)"))
    for r in rows:
        print("  ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}"
                        for i, (c, w) in enumerate(zip(r, widths))))
    if result.not_compared:
        shown = ", ".join(result.not_compared[:12]) + \
            (f", ... ({len(result.not_compared)})" if len(result.not_compared) > 12 else "")
        print(f"not compared: {shown}")
    print(f"\n{result.verdict}")
    print(f"\nwrote {out}/ ({', '.join(p.name for p in written)})")
    return 0
