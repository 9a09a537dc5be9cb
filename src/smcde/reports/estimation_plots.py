"""Figures of estimation runs: convergence of J (the paper's Figure 3), and the fit of
one estimate (measured against model output, residuals, J per generation)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..estimation.comparison import Comparison
from ..estimation.estimate import EstimationResult
from .plots import new_figure, save_figure

__all__ = ["figure_estimation", "figure_convergence", "write_convergence", "write_history",
           "J_FLOOR", "SIGNALS", "signal_unit"]

if TYPE_CHECKING:  # Matplotlib is imported when a figure is drawn
    from matplotlib.figure import Figure

    from ..scenario.names import NamesSpec

#: J values below this (J = 0 exactly on clean data) are drawn at this level.
J_FLOOR = 1e-32


def write_convergence(comparison: Comparison, path: str | Path) -> Path:
    """Write :func:`figure_convergence` (``fig3_convergence.png``)."""
    return save_figure(figure_convergence(comparison), Path(path))


def figure_convergence(comparison: Comparison) -> Figure:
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
    return fig


#: Labels of the measured and the model signal, by criterion form.
SIGNALS = {"output-error": ("y (logged)", "y_hat (model simulated under the logged u)"),
           "equation-error": ("x_n' or Y (measured)", "f + b u (model)")}


def write_history(result: EstimationResult, path: str | Path, names: NamesSpec | None = None
                  ) -> Path:
    """Write :func:`figure_estimation` of one estimate (``estimation.png``)."""
    return save_figure(figure_estimation(result, names), Path(path))


def signal_unit(form: str, names: NamesSpec | None, order: int | None) -> str:
    """The unit of the fitted signal, `` [rad]``, from ``[names]`` (empty when unknown).

    Output error fits y = x_1 (its unit); equation error fits x_n' (x_n's unit per time
    unit).

    >>> from smcde.scenario.names import NamesSpec
    >>> names = NamesSpec(units=("m", "m/s"))
    >>> signal_unit("output-error", names, 2), signal_unit("equation-error", names, 2)
    (' [m]', ' [m/s/s]')
    """
    if names is None or not names.units:
        return ""
    if form == "output-error":
        return f" [{names.units[0]}]" if names.units[0] else ""
    if order and len(names.units) >= order and names.units[order - 1]:
        return f" [{names.units[order - 1]}/{names.time_unit}]"
    return ""


def figure_estimation(result: EstimationResult, names: NamesSpec | None = None) -> Figure:
    """The fit of one estimate: (a) measured y and the model's y_hat against t, (b) the
    residuals y - y_hat, (c) best J (Eq. 10) per generation, log scale.

    Parameters
    ----------
    result : EstimationResult
        (a) and (b) are left out for a result without the fit samples (``result.t``
        empty); generations whose best J is +inf are not drawn.
    names : NamesSpec, optional
        The scenario's ``[names]``: the axes carry its units (:func:`signal_unit`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    with_fit = len(result.t) > 0
    fig = new_figure(3 if with_fit else 1, height=2.6 if with_fit else 3.6)
    axes = fig.subplots(3 if with_fit else 1, 1, squeeze=False)[:, 0]
    shown = ", ".join(_value(result, k) for k in result.x)
    if with_fit:
        measured_label, model_label = SIGNALS.get(result.form, ("measured", "model"))
        ax_fit, ax_res = axes[0], axes[1]
        ax_fit.plot(result.t, result.measured, lw=1.4, color="0.55", label=measured_label)
        ax_fit.plot(result.t, result.predicted, lw=0.9, color="C0", ls="--",
                    label=model_label)
        unit = signal_unit(result.form, names,
                           len(names.units) if names is not None and names.units else None)
        ax_fit.set_ylabel("output" + unit)
        fit = result.fit
        ax_fit.set_title(f"(a) {result.method.upper()} ({result.form}): {shown}; "
                         f"r2 = {fit.get('r2', float('nan')):.4g}", fontsize=9)
        ax_fit.legend(loc="best", fontsize=8)
        ax_res.sharex(ax_fit)
        ax_res.plot(result.t, result.measured - result.predicted, lw=0.7, color="C3")
        ax_res.axhline(0.0, color="0.4", lw=0.6)
        ax_res.set_ylabel("residual" + unit)
        ax_res.set_xlabel(names.time_label if names is not None else "t [s]")
        ax_res.set_title(f"(b) residual: measured - model; rmse = "
                         f"{fit.get('rmse', float('nan')):.3g}, nrmse = "
                         f"{fit.get('nrmse', float('nan')):.3g}", fontsize=9)
    ax = axes[-1]
    history = np.asarray(result.history, dtype=float)
    finite = np.isfinite(history)
    if len(history) < 3:  # least squares: one solve, no generations to plot
        ax.axis("off")
        ax.text(0.5, 0.5, f"{result.method.upper()}: one solve, J = {result.fun:.4g} "
                f"({result.nfev} evaluations); no generations to plot",
                ha="center", va="center", transform=ax.transAxes, fontsize=9)
        return fig
    ax.semilogy(np.arange(len(history))[finite], np.maximum(history[finite], J_FLOOR), lw=1.0)
    ax.set_xlabel("generation")
    ax.set_ylabel(f"best J; 0 at {J_FLOOR:g}")
    ax.set_title(("(c) " if with_fit else "") + "best J (Eq. 10) per generation"
                 + ("" if with_fit else f": {result.method.upper()} ({result.form}), {shown}"),
                 fontsize=9)
    return fig


def _value(result: EstimationResult, name: str) -> str:
    """``b = 133 +- 0.4`` (estimate +- standard error) when the uncertainty is known."""
    stderr = result.uncertainty.get(name, {}).get("stderr")
    value = f"{name} = {result.x[name]:.6g}"
    return value if stderr is None or not np.isfinite(stderr) else f"{value} +- {stderr:.2g}"
