"""The ``montecarlo`` and ``tune`` commands: long runs with partial results and clusters."""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path

import numpy as np

from ..errors import FolderError, Interrupted, ScenarioError
from ..files import atomic_write_text, atomic_writer, output_set
from ..files.held import via_dir
from ..reports.channels_study_plots import (
    write_channels_before_after,
    write_channels_montecarlo_figures,
)
from ..reports.outputs import prepare_out_dir, to_json, versions
from ..reports.study_plots import write_before_after, write_montecarlo_figures
from ..runtime.checkpoint import remove_partial
from ..runtime.cluster import cluster_client
from ..runtime.resources import batch_bytes, tune_bytes
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.load import load_scenario
from ..studies.channels_sampling import parse_channels_vary
from ..studies.montecarlo import montecarlo
from ..studies.sampling import check_distinct, parse_vary
from ..studies.tune import tune
from .options import check_run_memory, default_out
from .progress import shown, terminal_progress

__all__ = ["montecarlo_command", "tune_command"]


@contextlib.contextmanager
def _keep_partial(partial: Path, what: str):
    """Turn an interrupt into Interrupted with the folder of the partial results."""
    try:
        yield
    except KeyboardInterrupt:
        try:  # counted in the folder the run wrote into (never through a swapped name)
            count = sum(name.endswith(".npz") for name in os.listdir(via_dir(partial)))
        except (OSError, FolderError):
            count = 0
        raise Interrupted(f"{count} completed {what} kept in {shown(partial)}; run the same "
                          "command with --resume to continue") from None


@contextlib.contextmanager
def _where(args: argparse.Namespace):
    """None (this machine), or a Dask client for --scheduler / --workers."""
    if args.scheduler is None and args.workers is None:
        yield None
        return
    with cluster_client(args.scheduler, args.workers) as client:
        yield client


def _montecarlo_channels(args: argparse.Namespace, scenario: ChannelsScenario) -> int:
    """``smcde montecarlo`` of a multi-input scenario: its parameters drawn, the summary
    per channel and the worst over the channels."""
    if not args.vary:
        raise ScenarioError("--vary: give at least one, e.g. --vary m2=uniform(1.0,1.6) "
                            "(a parameter of [plant.params])")
    _no_dask(args, scenario, "montecarlo")
    if args.resume:
        refuse_many_inputs(scenario, "smcde montecarlo --resume")
    dists = [parse_channels_vary(v, scenario, source="--vary") for v in args.vary]
    check_distinct(dists, "--vary")
    out = prepare_out_dir(args.out or default_out(scenario.name, "montecarlo"),
                          force=args.force)
    result = montecarlo(scenario, dists, args.samples, rng=args.seed, workers=args.threads,
                        progress=terminal_progress("variants"))
    with output_set(out):
        atomic_write_text(out / "scenario.toml", result.batch.scenario.to_toml())
        result.write_csv(out / "variants.csv")
        atomic_write_text(out / "summary.json", to_json({**result.summary(),
                                                         "versions": versions()}))
        figures = "".join(f"{path.name}, " for path in
                          write_channels_montecarlo_figures(result, out))
    batch, total = result.batch, result.batch.size
    worst = batch.worst
    print(f"{shown(scenario.name)}: {total} variants ({', '.join(map(str, dists))}), "
          f"seed {args.seed}, {scenario.outputs} channels")
    for entry in result.summary()["correlations"]:
        print(f"correlation of {', '.join(entry['keys'])}: requested "
              f"{_matrix(entry['requested'])}, drawn ({entry['samples']} samples) "
              f"{_matrix(entry['sample'])}")
    mu = ", ".join(f"{v:g}" for v in scenario.mu)
    print(f"success rate (every |y_i - y_d_i| <= mu_i = {mu} over the second half): "
          f"{100 * result.success_rate:.1f} %; stopped: {int(np.sum(worst['diverged']))} "
          f"(singular B_hat: {int(np.sum(worst['singular']))})")
    stopped = np.asarray(worst["diverged"], dtype=bool)
    q = result.quantiles()
    print(f"quantiles over the variants with a value (of {total}; stopped ones excluded):")
    width = len(str(total))
    for name in ("max_abs_tracking_error_second_half", "rms_tracking_error",
                 "time_to_accuracy", "saturated_fraction", "control_total_variation"):
        print(f"  {name}")
        rows = [(f"channel {i + 1}", batch.metrics[name][:, i], q["channels"][i][name])
                for i in range(scenario.outputs)]
        rows.append(("worst", worst[name], q["worst"][name]))
        for label, values, row in rows:
            covered = int(np.sum(~stopped & np.isfinite(np.asarray(values, dtype=float))))
            why = f", {total - int(np.sum(stopped)) - covered} never within mu" \
                if name == "time_to_accuracy" and covered < total - np.sum(stopped) else ""
            text = "  ".join(f"{k} {v:.4g}" for k, v in row.items()) if row else "none"
            print(f"    {label:10s} {covered:>{width}d} of {total}{why}: {text}")
    print(f"\nwrote {shown(out)}/ (variants.csv, summary.json, {figures}scenario.toml)")
    return 0


def montecarlo_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):
        return _montecarlo_channels(args, scenario)
    if not args.vary:
        raise ScenarioError("--vary: give at least one, e.g. --vary b=uniform(15,30)")
    dists = [parse_vary(v, source="--vary", scenario=scenario) for v in args.vary]
    check_distinct(dists, "--vary")
    check_run_memory(scenario, batch_bytes(scenario, args.samples))
    out = prepare_out_dir(args.out or default_out(scenario.name, "montecarlo"),
                          force=args.force or args.resume)
    partial = out / "partial"
    with _keep_partial(partial, "chunks of variants"), _where(args) as client:
        result = montecarlo(scenario, dists, args.samples, rng=args.seed,
                            workers=args.threads, scheduler=client,
                            progress=terminal_progress("variants"),
                            checkpoint_dir=partial, resume=args.resume)
    with output_set(out):  # one set: a signal leaves the old files or the new ones
        atomic_write_text(out / "scenario.toml", result.batch.scenario.to_toml())
        result.write_csv(out / "variants.csv")
        atomic_write_text(out / "summary.json", to_json({**result.summary(),
                                                         "versions": versions()}))
        figures = "".join(f"{path.name}, " for path in write_montecarlo_figures(result, out))
    q = result.quantiles()
    print(f"{shown(scenario.name)}: {result.batch.size} variants ({', '.join(map(str, dists))}), "
          f"seed {args.seed}")
    for target, text in result.batch.scenario.montecarlo.derived.items():
        print(f"derived per variant ([montecarlo.derived]): {target} = {shown(text)}")
    for entry in result.correlations():
        print(f"correlation of {', '.join(entry['keys'])}: requested "
              f"{_matrix(entry['requested'])}, drawn ({entry['samples']} samples) "
              f"{_matrix(entry['sample'])}")
    diverged = int(result.batch.metrics["diverged"].sum())
    print(f"success rate (|y - y_d| <= mu = {scenario.reference.mu:g} over the second half): "
          f"{100 * result.success_rate:.1f} %; diverged: {diverged}")
    covered, total = result.quantile_variants(), result.batch.size
    never = int(np.sum(~result.batch.metrics["diverged"]
                       & np.isnan(result.batch.metrics["time_to_accuracy"])))
    print(f"quantiles over the variants with a value (of {total}; diverged ones excluded):")
    for name in ("max_abs_tracking_error_second_half", "rms_tracking_error",
                 "time_to_accuracy", "saturated_fraction", "control_total_variation"):
        row = q[name]
        why = f", {never} never within mu" if name == "time_to_accuracy" and never else ""
        values = "  ".join(f"{k} {v:.4g}" for k, v in row.items()) if row else "none"
        print(f"  {name:36s} {covered[name]:>{len(str(total))}d} of {total}{why}: {values}")
    _remove(partial)
    print(f"\nwrote {shown(out)}/ (variants.csv, summary.json, {figures}scenario.toml)")
    return 0


def _no_dask(args: argparse.Namespace, scenario: ChannelsScenario, command: str) -> None:
    """--scheduler and --workers (Dask) are not built for multi-input scenarios."""
    for flag, value in (("--scheduler", args.scheduler), ("--workers", args.workers)):
        if value is not None:
            refuse_many_inputs(scenario, f"smcde {command} {flag}")


def _tune_channels(args: argparse.Namespace, scenario: ChannelsScenario) -> int:
    """``smcde tune`` of a multi-input scenario: the gains of every channel."""
    _no_dask(args, scenario, "tune")
    out = prepare_out_dir(args.out or default_out(scenario.name, "tune"),
                          force=args.force or args.resume)
    partial = out / "partial"
    with _keep_partial(partial, "generation state"):
        result = tune(scenario, workers=args.threads,
                      progress=terminal_progress("generations"), checkpoint_dir=partial,
                      resume=args.resume)
    with output_set(out):
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
        atomic_write_text(out / "tuned.toml", result.scenario.to_toml())
        atomic_write_text(out / "tune.json", to_json({**result.to_dict(),
                                                      "versions": versions()}))
        _write_history(out / "tune_history.csv", result.history)
        figures = "".join(f"{p.name}, " for p in
                          write_channels_before_after(result, out / "before_after.png"))
    plants = result.second_half.shape[0]
    print(f"{shown(scenario.name)}: cost {result.initial_cost:.6g} -> {result.fun:.6g} after "
          f"{result.nit} generations: {result.nfev} gain vectors, {result.runs} closed-loop "
          f"runs ({plants} plant(s) per gain vector); cost: {result.over_channels} over the "
          f"{scenario.outputs} channels")
    worst = "nominal plant" if plants == 1 else f"worst of {plants} plants"
    print(f"max |y_i - y_d_i| over the second half ({worst}), untuned -> tuned"
          + (" (the untuned gains kept)" if result.kept_untuned else "") + ":")
    before, after = result.initial_second_half.max(axis=0), result.second_half.max(axis=0)
    for i in range(scenario.outputs):
        print(f"  channel {i + 1}: {before[i]:.4g} -> {after[i]:.4g} (mu = "
              f"{scenario.mu[i]:g})")
    for name, value in result.x.items():
        print(f"  {name:16s} {_written(getattr(scenario, name))} -> {_written(value)}")
    print(f"message  {result.message}")
    _remove(partial)
    print(f"\nwrote {shown(out)}/ (tuned.toml, tune.json, tune_history.csv, {figures}"
          "scenario.toml)")
    return 0


def _written(value) -> str:
    """A gain as the scenario writes it (tuples as lists), numbers to 6 digits."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_written(v) for v in value) + "]"
    return f"{value:.6g}"


def _write_history(path: Path, history) -> None:
    with atomic_writer(path) as handle:
        handle.write("generation,best_cost\n")
        for g, value in enumerate(history):
            handle.write(f"{g},{value:.17g}\n")


def tune_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if isinstance(scenario, ChannelsScenario):
        return _tune_channels(args, scenario)
    check_run_memory(scenario, tune_bytes(scenario))
    out = prepare_out_dir(args.out or default_out(scenario.name, "tune"),
                          force=args.force or args.resume)
    partial = out / "partial"
    with _keep_partial(partial, "generation state"), _where(args) as client:
        result = tune(scenario, workers=args.threads, scheduler=client,
                      progress=terminal_progress("generations"), checkpoint_dir=partial,
                      resume=args.resume)
    with output_set(out):
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
        atomic_write_text(out / "tuned.toml", result.scenario.to_toml())
        atomic_write_text(out / "tune.json", to_json({**result.to_dict(),
                                                      "versions": versions()}))
        _write_history(out / "tune_history.csv", result.history)
        write_before_after(result, out / "before_after.png")
    plants, seeds = len(result.second_half), scenario.tune.noise_seeds
    where = f"{plants} plant(s)" + (f" x {seeds} noise seeds" if seeds > 1 else "") + \
        " per gain vector"  # the whole study's, a resumed one's too
    print(f"{shown(scenario.name)}: cost {result.initial_cost:.6g} -> {result.fun:.6g} after "
          f"{result.nit} generations: {result.nfev} gain vectors, {result.runs} closed-loop "
          f"runs ({where})")
    sensor = scenario.sensor
    if sensor.present and (any(sensor.noise_std) or sensor.outlier_probability):
        streams = result.noise_streams
        statistic = "mean" if scenario.tune.noise_quantile is None else \
            f"{scenario.tune.noise_quantile:g} quantile"
        print(f"noise: every gain vector ran on the same sensor noise stream(s) "
              f"{streams[0]}" + (f"..{streams[-1]} (cost: their {statistic})"
                                 if len(streams) > 1 else ""))
    worst = "nominal plant" if plants == 1 else f"worst of {plants} plants"
    print(f"max |y - y_d| over the second half ({worst}): "
          f"{max(result.initial_second_half):.4g} untuned -> {max(result.second_half):.4g}"
          + (" (the untuned gains kept)" if result.kept_untuned else ""))
    for name, value in result.x.items():
        before = getattr(scenario.controller, name)
        print(f"  {name:16s} {before} -> {value}")
    print(f"message  {result.message}")
    _remove(partial)
    print(f"\nwrote {shown(out)}/ (tuned.toml, tune.json, tune_history.csv, before_after.png, "
          "scenario.toml)")
    return 0


def _matrix(rows: list | None) -> str:
    """A correlation matrix on one line, 3 decimals (None: undefined, shown as nan)."""
    if rows is None:
        return "none (one sample)"
    return "[" + "; ".join(" ".join("nan" if v is None else f"{v:.3f}" for v in row)
                           for row in rows) + "]"


def _remove(partial: Path) -> None:
    """The final outputs hold everything: the partial results can go (smcde's files only)."""
    remove_partial(partial)
