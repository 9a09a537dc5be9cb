"""The ``compensation`` command: every law x compensation on one scenario, ranked."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ScenarioError
from ..files import atomic_write_text, output_set
from ..reports.compensation_report import study_table, write_compensation_study
from ..reports.outputs import prepare_out_dir, to_json, versions
from ..runtime.resources import batch_bytes, simulation_bytes
from ..scenario.channels import ChannelsScenario
from ..scenario.controller_schema import COMPENSATIONS, DISCRETIZATIONS, LAWS
from ..scenario.load import load_scenario
from ..studies.channels_sampling import parse_channels_vary
from ..studies.compensation import compare_compensation
from ..studies.sampling import check_distinct, parse_vary
from .options import at_least, check_run_memory, default_out
from .progress import shown, terminal_progress

__all__ = ["add_compensation_parser", "compensation_command"]


def add_compensation_parser(sub) -> None:
    """Register ``smcde compensation`` on the subcommand parsers ``sub``."""
    p = sub.add_parser("compensation",
                       help="compare input-saturation compensators (and laws) on a scenario")
    p.add_argument("scenario", help="a scenario TOML file or a built-in name")
    p.add_argument("--laws", default=None, metavar="LAW[,LAW]",
                   help="laws to compare: smc, super-twisting or both, comma-separated "
                        "(default: the scenario's controller.law)")
    p.add_argument("--discretizations", default=None, metavar="DISC[,DISC]",
                   help="controller.discretization values to compare: explicit, implicit "
                        "or both, comma-separated (default: the scenario's own)")
    p.add_argument("--samples", type=at_least(1), default=None,
                   help="also run N >= 1 sampled plants per variant (needs --vary)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=DIST(a,b)",
                   help="e.g. b=uniform(15,30); repeatable; with --samples")
    p.add_argument("--seed", type=at_least(0), default=0, help="sampling seed >= 0 (default 0)")
    p.add_argument("--threads", type=at_least(1), default=None,
                   help="threads on this machine, >= 1 (default: all cores)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: smcde-out/<name>-compensation)")
    p.add_argument("--force", action="store_true", help="write into a non-empty folder")


def _laws(text: str | None) -> list[str] | None:
    if text is None:
        return None
    laws = [part.strip() for part in text.split(",") if part.strip()]
    bad = [law for law in laws if law not in LAWS]
    if not laws or bad:
        raise ScenarioError(f"--laws = {text!r}: expected {', '.join(LAWS)} or both, "
                            "comma-separated")
    return list(dict.fromkeys(laws))


def _discretizations(text: str | None) -> list[str] | None:
    if text is None:
        return None
    discs = [part.strip() for part in text.split(",") if part.strip()]
    bad = [d for d in discs if d not in DISCRETIZATIONS]
    if not discs or bad:
        raise ScenarioError(f"--discretizations = {text!r}: expected "
                            f"{', '.join(DISCRETIZATIONS)} or both, comma-separated")
    return list(dict.fromkeys(discs))


def compensation_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    laws = _laws(args.laws)
    discretizations = _discretizations(args.discretizations)
    if bool(args.samples) != bool(args.vary):
        raise ScenarioError("--samples and --vary go together: e.g. --samples 200 "
                            "--vary b=uniform(15,30)")
    if isinstance(scenario, ChannelsScenario):
        return _channels_command(args, scenario, laws, discretizations)
    dists = [parse_vary(v, source="--vary", scenario=scenario) for v in args.vary]
    check_distinct(dists, "--vary")
    variants = sum(len(COMPENSATIONS[law]) for law in (laws or [scenario.controller.law])) \
        * len(discretizations or [scenario.controller.discretization])
    # every variant's trajectory is kept for the figures; a sampled study adds a batch
    check_run_memory(scenario, simulation_bytes(scenario, figures=True, runs=variants))
    if args.samples:
        check_run_memory(scenario, batch_bytes(scenario, args.samples))
    out = prepare_out_dir(args.out or default_out(scenario.name, "compensation"),
                          force=args.force)
    study = compare_compensation(scenario, laws=laws, discretizations=discretizations,
                                 distributions=dists,
                                 samples=args.samples or 0, rng=args.seed,
                                 workers=args.threads, progress=terminal_progress("variants"))
    with output_set(out):  # one set: a signal leaves the old files or the new ones
        written = write_compensation_study(study, out)
    print(f"{shown(scenario.name)}: {len(study.variants)} variants, ranked by {study.criterion} "
          f"(|y - y_d| over t >= t_final / 2; mu = {scenario.reference.mu:g})"
          + (f"; {study.samples} sampled plants each ({', '.join(map(str, dists))}, "
             f"seed {args.seed})" if study.samples else ""))
    for line in study_table(study):
        print(line)
    best = study.ranked()[0]
    print(f"best: {best.label} "
          f"({study.criterion} = {best.metrics[study.criterion]:.4g})"
          if not best.diverged else "best: none (every variant diverged)")
    print(f"\nwrote {shown(out)}/ ({', '.join(shown(p.name) for p in written)})")
    return 0


def _channels_command(args: argparse.Namespace, scenario: ChannelsScenario,
                      laws: list[str] | None, discretizations: list[str] | None) -> int:
    """``smcde compensation`` of a multi-input scenario: "none" and "paper" per channel,
    ``compensation.json`` (figures are not built for many inputs)."""
    dists = [parse_channels_vary(v, scenario, source="--vary") for v in args.vary]
    check_distinct(dists, "--vary")
    out = prepare_out_dir(args.out or default_out(scenario.name, "compensation"),
                          force=args.force)
    study = compare_compensation(scenario, laws=laws, discretizations=discretizations,
                                 distributions=dists, samples=args.samples or 0,
                                 rng=args.seed, workers=args.threads,
                                 progress=terminal_progress("variants"))
    with output_set(out):
        path = atomic_write_text(out / "compensation.json", to_json(
            {**study.to_dict(), "versions": versions()}))
    print(f"{shown(scenario.name)}: {len(study.variants)} variants "
          f"({', '.join(v.compensation for v in study.variants)}; "
          f"{', '.join(study.not_built)} not built for many inputs), ranked by the worst "
          f"channel's {study.criterion} (|y_i - y_d_i| over t >= t_final / 2)"
          + (f"; {study.samples} sampled plants each ({', '.join(map(str, dists))}, "
             f"seed {args.seed})" if study.samples else ""))
    for line in channels_table(study):
        print(line)
    best = study.ranked()[0]
    print(f"best: {best.label} (worst channel's {study.criterion} = {best.criterion:.4g})"
          if not best.diverged else "best: none (every variant stopped)")
    print(f"\nwrote {shown(out)}/ ({shown(path.name)})")
    return 0


def channels_table(study) -> list[str]:
    """Markdown table of a multi-input study: one row per variant and channel, best
    variant first."""
    def fmt(v, spec=".4g"):
        return "-" if v is None else format(v, spec)
    sampled = study.samples > 0
    head = ["rank", "variant", "channel", "second half", "mu", "rms", "time_to_accuracy",
            "TV(u_j)", "saturated", "stopped"]
    if sampled:
        head += ["success (sampled)", "q50 worst", "q95 worst"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for rank, v in enumerate(study.ranked(), start=1):
        for i, c in enumerate(v.channels, start=1):
            row = [str(rank), v.label, str(i), fmt(c["max_abs_tracking_error_second_half"]),
                   f"{c['mu']:g}", fmt(c["rms_tracking_error"]), fmt(c["time_to_accuracy"]),
                   fmt(c["control_total_variation"]),
                   "-" if c["saturated_fraction"] is None else
                   f"{100 * c['saturated_fraction']:.1f} %",
                   ("singular B_hat" if v.singular else "yes") if v.diverged else "no"]
            if sampled:
                s = v.sampled if i == 1 else {}
                row += [f"{100 * s['success_rate']:.1f} %" if s else "",
                        fmt(s.get("q50")) if s else "", fmt(s.get("q95")) if s else ""]
            lines.append("| " + " | ".join(row) + " |")
    return lines
