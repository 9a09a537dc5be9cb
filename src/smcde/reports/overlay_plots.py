"""The overlay figures: a logged run against the simulation (and the replay), and the
differences, one panel per compared column, labelled from ``[names]``."""

from __future__ import annotations

from ..scenario.spec import Scenario
from .plots import new_figure, plain

__all__ = ["figure_overlay"]


def _label(scenario: Scenario, name: str) -> str:
    """The axis label of a compared column, from ``[names]``."""
    names = scenario.names
    if name == "u":
        return names.input_label
    if name == "y":
        return "y = " + names.state(0)
    if name.startswith("meas_"):
        j = int(name.split("_")[1])
        return f"{name}: " + names.state(scenario.sensor.measured[j - 1] - 1)
    return names.state(int(name.split("_")[1]) - 1)


def figure_overlay(result, difference: bool = False):  # result: reports.overlay.Overlay
    """The log against the simulation (and the replay), one panel per column; with
    ``difference``, log - simulation (and log - replay) instead."""
    names = [d.column for d in result.simulation]
    fig = new_figure(rows=len(names), height=2.4)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    sc = result.scenario
    for ax, name in zip(axes, names):
        logged, simulated = result.logged[name], result.simulated[name]
        replayed = (result.replayed or {}).get(name)
        if difference:
            ax.plot(result.t, logged - simulated, lw=0.9, label="log - simulation")
            if replayed is not None:
                ax.plot(result.t, logged - replayed, lw=0.9, ls="--", label="log - replay")
            ax.axhline(0.0, color="0.6", lw=0.6)
        else:
            ax.plot(result.t, simulated, lw=1.2, label="simulation")
            ax.plot(result.t, logged, lw=0.9, ls="--", label="log")
            if replayed is not None:
                ax.plot(result.t, replayed, lw=0.9, ls=":", label="replay")
        ax.set_ylabel(_label(sc, name), fontsize=8)  # [names] as written (mathtext checked)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel(sc.names.time_label)
    what = "difference, " if difference else ""
    axes[0].set_title(plain(f"{sc.name}: {what}log {result.log} against the simulation"),
                      fontsize=9)
    return fig
