"""Figures of the studies: Monte-Carlo histograms and worst cases, tuning before/after."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.simulate import run_problem
from ..estimation.pipeline import resolve
from ..studies.montecarlo import MonteCarloResult
from ..studies.tune import TuneResult
from .plots import drawn, error_label, input_label, new_figure, plain, save_figure

__all__ = ["write_montecarlo_figures", "write_before_after"]


def write_montecarlo_figures(result: MonteCarloResult, out_dir: str | Path) -> list[Path]:
    """``histograms.png`` of key metrics and ``worst_cases.png``: the paths of those drawn
    (a figure that fails is a warning, :func:`smcde.reports.plots.drawn`)."""
    out = Path(out_dir)
    return [*drawn(out / "histograms.png",
                   lambda path: save_figure(_histograms_figure(result), path)),
            *drawn(out / "worst_cases.png",
                   lambda path: save_figure(_worst_cases_figure(result), path))]


def _histograms_figure(result: MonteCarloResult):
    m = result.batch.metrics
    ok = ~m["diverged"]
    fig = new_figure(2)
    axes = fig.subplots(2, 2).ravel()
    for ax, name in zip(axes, ("max_abs_tracking_error_second_half", "rms_tracking_error",
                               "saturated_fraction", "control_total_variation")):
        values = np.asarray(m[name], dtype=float)[ok]
        values = values[np.isfinite(values)]
        if values.size and np.ptp(values) == 0:  # a histogram of one value says nothing
            ax.text(0.5, 0.5, f"constant over the variants:\n{values[0]:.6g}",
                    ha="center", va="center", transform=ax.transAxes, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(name, fontsize=9)
            continue
        ax.hist(values, bins=40, color="C0")
        names = result.batch.scenario.names
        ax.set_xlabel(error_label(names, name) if "tracking_error" in name else
                      input_label(names, name) if name == "control_total_variation" else
                      name + " (share of samples)", fontsize=8)
        if name == "max_abs_tracking_error_second_half":
            ax.axvline(result.batch.scenario.reference.mu, color="C3", ls="--", label="mu")
            ax.legend(fontsize=8)
        ax.set_title(name, fontsize=9)
    fig.suptitle(f"{plain(result.batch.scenario.name)}: {result.batch.size} variants, success "
                 f"{100 * result.success_rate:.1f} %")
    return fig

def _worst_cases_figure(result: MonteCarloResult):
    b, m = result.batch, result.batch.metrics
    scalar = [k for k, v in b.variants.items() if v.ndim == 1]
    err = np.asarray(m["max_abs_tracking_error_second_half"], dtype=float)
    err = np.where(m["diverged"] | ~np.isfinite(err), np.nanmax(err[np.isfinite(err)],
                                                                 initial=1.0), err)
    fig = new_figure()
    ax = fig.subplots()
    xs = b.variants[scalar[0]] if scalar else np.arange(b.size)
    ys = b.variants[scalar[1]] if len(scalar) > 1 else err
    points = ax.scatter(xs, ys, c=np.log10(np.maximum(err, 1e-16)), s=6, cmap="viridis")
    worst = np.argsort(err)[-10:]
    ax.scatter(xs[worst], ys[worst], facecolors="none", edgecolors="C3", s=40,
               label="10 worst")
    ax.set_xlabel(scalar[0] if scalar else "variant")
    names = b.scenario.names
    ax.set_ylabel(scalar[1] if len(scalar) > 1 else
                  error_label(names, "max |y - y_d|, second half"))
    fig.colorbar(points, ax=ax, label=error_label(names, "log10 max |y - y_d|, second half"))
    ax.legend(fontsize=8)
    return fig


def write_before_after(result: TuneResult, path: str | Path) -> list[Path]:
    """Tracking error and control of the nominal plant before and after tuning: ``[path]``,
    or ``[]`` and a warning if the figure cannot be drawn."""
    return drawn(Path(path), lambda out: save_figure(_before_after_figure(result), out))


def _before_after_figure(result: TuneResult):
    # the tune's own nominal problem: its estimate b_hat is not estimated again
    before = run_problem(result.nominal) if result.nominal is not None else \
        run_problem(resolve(result.original))
    after = run_problem(result.tuned_problem())
    fig = new_figure(2)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    step = max(1, len(before.t) // 4000)  # a few thousand points per line are enough
    floor = 1e-6 * float(result.original.reference.mu)
    for r, label, color in ((before, "before", "C1"), (after, "after", "C0")):
        ax1.semilogy(r.t[::step], np.maximum(np.abs(r.tracking_error[::step]), floor),
                     color=color, lw=0.7, label=label)
        ax2.plot(r.t[::step], r.u[::step], color=color, lw=0.5, label=label)
    ax1.axhline(result.original.reference.mu, color="C3", ls="--", lw=0.8, label="mu")
    names = result.original.names
    ax1.set_ylabel(error_label(names))
    ax1.set_title(f"{plain(result.original.name)}: cost {result.initial_cost:.4g} -> "
                  f"{result.fun:.4g}")
    ax1.legend(fontsize=8)
    ax2.set_ylabel(names.input_label)
    ax2.set_xlabel(names.time_label)
    ax2.legend(fontsize=8)
    return fig
