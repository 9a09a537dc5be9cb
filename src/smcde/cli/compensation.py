"""The ``compensation`` command: every law x compensation on one scenario, ranked."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ScenarioError
from ..files import output_set
from ..reports.compensation_report import study_table, write_compensation_study
from ..reports.outputs import prepare_out_dir
from ..runtime.resources import batch_bytes, simulation_bytes
from ..scenario.controller_schema import COMPENSATIONS, DISCRETIZATIONS, LAWS
from ..scenario.load import load_scenario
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
