"""Figures of estimation runs: convergence of J (the paper's Figure 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..estimation.comparison import Comparison
from ..estimation.estimate import EstimationResult
from .plots import new_figure, save_figure

__all__ = ["write_convergence", "write_history", "J_FLOOR"]

#: J values below this (J = 0 exactly on clean data) are drawn at this level.
J_FLOOR = 1e-32


def write_convergence(comparison: Comparison, path: str | Path) -> Path:
    """Figure 3: median and interquartile band of best J per generation, (a) DE, (b) PSO."""
    fig = new_figure(2)
    axes = fig.subplots(2, 1, sharex=True, sharey=True)
    generations = np.arange(comparison.histories["de"].shape[1])
    for ax, method, label, color in zip(axes, ("de", "pso"), ("(a) DE", "(b) PSO"),
                                        ("C0", "C1")):
        q1, med, q3 = np.maximum(comparison.quantiles(method), J_FLOOR)
        ax.fill_between(generations, q1, q3, color=color, alpha=0.25, lw=0,
                        label="interquartile band")
        ax.semilogy(generations, med, color=color, lw=1.2, label="median")
        ax.axhline(comparison.threshold, color="0.4", ls=":", lw=0.8,
                   label=f"J = {comparison.threshold:g}")
        ax.set_ylabel(f"best J (Eq. 10); 0 at {J_FLOOR:g}")
        ax.set_title(f"{label}: best J per generation over {comparison.repeats} seeds")
        ax.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("generation")
    return save_figure(fig, Path(path))


def write_history(result: EstimationResult, path: str | Path) -> Path:
    """Best J per generation of one estimation run, log scale."""
    fig = new_figure()
    ax = fig.subplots()
    ax.semilogy(np.arange(len(result.history)), np.maximum(result.history, J_FLOOR),
                marker="." if len(result.history) < 3 else None, lw=1.0)
    ax.set_xlabel("generation")
    ax.set_ylabel(f"best J (Eq. 10); 0 at {J_FLOOR:g}")
    shown = ", ".join(f"{k} = {v:.6g}" for k, v in result.x.items())
    ax.set_title(f"{result.method.upper()} ({result.form}): {shown}")
    return save_figure(fig, Path(path))
