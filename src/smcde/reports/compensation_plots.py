"""Overlay of runs that differ in one choice (e.g. the Eq. 11 compensator on and off)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.simulate import SimulationResult
from .plots import error_label, new_figure, output_label, plain, save_figure

__all__ = ["write_overlay", "figure_overlay"]

#: Below this |y - y_d| the log-scale axis is clipped (round-off, not tracking).
ERROR_FLOOR = 1e-9


def write_overlay(runs: dict[str, SimulationResult], path: str | Path, *, title: str) -> Path:
    """Write :func:`figure_overlay` of ``runs`` at ``path``."""
    return save_figure(figure_overlay(runs, title), Path(path))


def figure_overlay(runs: dict[str, SimulationResult], title: str):
    """|y - y_d| (log scale, with mu), u, and lambda_1 of each run, on shared time axes.

    Parameters
    ----------
    runs : dict of label to SimulationResult
        Runs of the same plant and reference (e.g. ``{"Eq. 11 on": ..., "off": ...}``).
    path : path
    title : str
    """
    fig = new_figure(3, height=2.6)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    mu = next(iter(runs.values())).scenario.reference.mu
    for i, (label, r) in enumerate(runs.items()):
        color = f"C{i}"
        ax1.semilogy(r.t, np.maximum(np.abs(r.tracking_error), ERROR_FLOOR), lw=0.6,
                     color=color, label=label)
        ax2.plot(r.t, r.u, lw=0.4, color=color, label=label, alpha=0.8)
        ax3.plot(r.t, r.lambda_[:, 0], lw=0.8, color=color, label=label)
    ax1.axhline(mu, color="C3", ls="--", lw=0.8, label="mu")
    names = next(iter(runs.values())).scenario.names
    ax1.set_ylabel(error_label(names))
    ax1.set_title(plain(title), fontsize=10)
    ax1.legend(loc="lower left", fontsize=7, ncol=3)
    ax2.set_ylabel(names.input_label)
    ax3.set_ylabel(output_label(names, "lambda_1"))
    ax3.set_xlabel(names.time_label)
    return fig
