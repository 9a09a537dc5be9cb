"""Figures of the studies of a multi-input scenario: the Monte-Carlo histograms per channel."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..studies.montecarlo import ChannelsMonteCarloResult
from .plots import drawn, new_figure, plain, save_figure

__all__ = ["write_channels_montecarlo_figures"]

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
