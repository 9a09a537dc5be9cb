"""Figures of the studies of a multi-input scenario: the Monte-Carlo histograms and the
tuning before/after, per channel."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.channels_simulate import run_channels_problem
from ..model.channels import resolve_channels
from ..studies.channels_tune import ChannelsTuneResult
from ..studies.montecarlo import ChannelsMonteCarloResult
from .plots import drawn, new_figure, plain, save_figure

__all__ = ["write_channels_montecarlo_figures", "write_channels_before_after"]

#: The metrics drawn, one row each, one column per channel.
_ROWS = (("max_abs_tracking_error_second_half", "max |y_i - y_d_i|, second half"),
         ("saturated_fraction", "share of samples v_i beyond its limits"))


def write_channels_montecarlo_figures(result: ChannelsMonteCarloResult, out_dir: str | Path
                                      ) -> list[Path]:
    """``histograms.png``: per channel (columns), the histograms of the second-half error
    (with mu_i) and of the saturated fraction over the variants that did not stop; the
    path if drawn (a figure that fails is a warning, :func:`smcde.reports.plots.drawn`)."""
    out = Path(out_dir)
    return drawn(out / "histograms.png",
                 lambda path: save_figure(_histograms(result), path))


def _histograms(result: ChannelsMonteCarloResult):
    batch = result.batch
    sc = batch.scenario
    ok = ~np.asarray(batch.worst["diverged"], dtype=bool)
    fig = new_figure(len(_ROWS), height=2.8)
    axes = np.atleast_2d(fig.subplots(len(_ROWS), sc.outputs, squeeze=False))
    for r, (name, label) in enumerate(_ROWS):
        for i in range(sc.outputs):
            ax = axes[r, i]
            values = np.asarray(batch.metrics[name][:, i], dtype=float)[ok]
            values = values[np.isfinite(values)]
            if not values.size or np.ptp(values) == 0:  # one value: no histogram
                ax.text(0.5, 0.5, "no variant" if not values.size else
                        f"constant over the variants:\n{values[0]:.6g}", ha="center",
                        va="center", transform=ax.transAxes, fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
            else:
                ax.hist(values, bins=30, color="C0")
                if r == 0:
                    ax.axvline(sc.mu[i], color="C3", ls="--", label=f"mu_{i + 1}")
                    ax.legend(fontsize=7)
            ax.set_title(f"channel {i + 1}", fontsize=8)
            ax.set_xlabel(label, fontsize=7)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{plain(sc.name)}: {batch.size} variants, success "
                 f"{100 * result.success_rate:.1f} %")
    return fig


def write_channels_before_after(result: ChannelsTuneResult, path: str | Path) -> list[Path]:
    """``before_after.png``: per channel (columns), |y_i - y_d_i| (log scale, with mu_i)
    and u_i of the nominal plant with the untuned and the tuned gains; ``[path]``, or
    ``[]`` and a warning if the figure cannot be drawn."""
    return drawn(Path(path), lambda out: save_figure(_before_after(result), out))


def _before_after(result: ChannelsTuneResult):
    before = run_channels_problem(result.nominal if result.nominal is not None else
                                  resolve_channels(result.original))
    after = run_channels_problem(resolve_channels(result.scenario))
    sc = result.original
    fig = new_figure(2, height=2.8)
    axes = fig.subplots(2, sc.outputs, squeeze=False, sharex=True)
    step = max(1, len(before.t) // 4000)  # a few thousand points per line are enough
    for i in range(sc.outputs):
        floor = 1e-6 * float(sc.mu[i])
        for run, label, color in ((before, "before", "C1"), (after, "after", "C0")):
            err = np.abs(run.tracking_error[::step, i])
            axes[0, i].semilogy(run.t[::step], np.maximum(err, floor), color=color, lw=0.7,
                                label=label)
            axes[1, i].plot(run.t[::step], run.u[::step, i], color=color, lw=0.5,
                            label=label)
        axes[0, i].axhline(sc.mu[i], color="C3", ls="--", lw=0.8, label=f"mu_{i + 1}")
        axes[0, i].set_title(f"channel {i + 1}", fontsize=8)
        axes[0, i].set_ylabel(f"|y_{i + 1} - y_d_{i + 1}|", fontsize=8)
        axes[1, i].set_ylabel(f"u_{i + 1}", fontsize=8)
        axes[1, i].set_xlabel("t (s)", fontsize=8)
        axes[0, i].legend(fontsize=7)
        for ax in axes[:, i]:
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{plain(sc.name)}: cost {result.initial_cost:.4g} -> {result.fun:.4g}")
    return fig
