"""Figures of a closed-loop run (the paper's Figures 4-7, and the error on a log scale).

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas,
so no global pyplot state is touched, and saved atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..engine.simulate import SimulationResult
from ..files import atomic_write_with

__all__ = ["write_figures", "FIGURES", "new_figure", "save_figure", "plain"]

#: File names of the figures :func:`write_figures` writes, and what each shows.
FIGURES = {
    "fig4_control.png": "Figure 4: (a) designed v and applied u with the limits, (b) lambda "
                        "(and xi, w when the compensation or the law has them)",
    "fig5_output.png": "Figure 5: output y against y_d",
    "fig6_speed.png": "Figure 6: x_2 against y_d' (n >= 2)",
    "fig7_3d.png": "Figure 7: 3-D views (t, u, y) and (t, u, x_2)",
    "tracking_error.png": "|y - y_d| on a log scale, with mu",
}


def new_figure(rows: int = 1, height: float = 3.6) -> Figure:
    fig = Figure(figsize=(7.5, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    return atomic_write_with(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))


def plain(text: str) -> str:
    """``text`` shown as written: a ``$`` in a scenario name is not Matplotlib mathtext."""
    return text.replace("$", r"\$")


def _title(result: SimulationResult) -> str:
    return plain(result.scenario.name)


def figure_control(result: SimulationResult) -> Figure:
    """Figure 4: (a) v and u = sat(v) with the limits; (b) the compensation lambda."""
    p = result.scenario.plant
    fig = new_figure(2)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(result.t, result.v, lw=0.6, color="0.6", label="v (designed)")
    ax1.plot(result.t, result.u, lw=0.8, color="C0", label="u = sat(v)")
    for limit in (p.u_min, p.u_max):
        ax1.axhline(limit, color="C3", ls="--", lw=0.8)
    span = max(p.u_max, -p.u_min)
    lo = min(p.u_min - 0.5 * span, float(np.percentile(result.v, 1)))
    hi = max(p.u_max + 0.5 * span, float(np.percentile(result.v, 99)))
    ax1.set_ylim(lo, hi)
    ax1.set_ylabel("control")
    ax1.set_title(f"(a) control input, {_title(result)}")
    ax1.legend(loc="upper right", fontsize=8)
    ctrl = result.scenario.controller
    if ctrl.compensation in ("paper", "deadzone"):
        for i in range(result.lambda_.shape[1]):
            ax2.plot(result.t, result.lambda_[:, i], lw=0.8, label=f"lambda_{i + 1}")
    if ctrl.compensation == "chen-ge-ren":
        ax2.plot(result.t, result.xi, lw=0.8, color="C4", label="xi (on s)")
    if ctrl.law == "super-twisting":
        ax2.plot(result.t, result.w, lw=0.8, color="C2", label="w (super-twisting)")
    if not ax2.lines:  # plain SMC: nothing is compensated
        ax2.plot(result.t, result.lambda_[:, 0], lw=0.8, label="lambda_1 = 0 (none)")
    ax2.set_ylabel("compensation state")
    ax2.set_xlabel("t [s]")
    ax2.set_title(f"(b) compensation {ctrl.compensation!r}, law {ctrl.law!r}")
    ax2.legend(loc="upper right", fontsize=8)
    return fig


def figure_state(result: SimulationResult, index: int) -> Figure:
    """Figures 5 (index 0) and 6 (index 1): x_{index+1} against y_d^(index)."""
    fig = new_figure()
    ax = fig.subplots()
    ax.plot(result.t, result.reference[:, index], "C3--", lw=1.0,
            label="y_d" if index == 0 else f"y_d^({index})")
    ax.plot(result.t, result.x[:, index], "C0", lw=0.8,
            label="y = x_1" if index == 0 else f"x_{index + 1}")
    ax.set_xlabel("t [s]")
    ax.set_title(("output tracking" if index == 0 else "speed tracking") + f", {_title(result)}")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def figure_3d(result: SimulationResult) -> Figure:
    """Figure 7: the control input against (a) the angle and (b) the speed, over time.

    A chattering input (the sign law) would fill the plot with a sheet; it is then
    drawn as its 20 ms moving average, and the title says so.
    """
    n = result.x.shape[1]
    u = result.u
    ts = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 1.0
    window = max(1, int(round(0.02 / ts)))
    chatters = len(u) > window and np.sum(np.abs(np.diff(u))) > 20 * (np.ptp(u) + 1e-300)
    if chatters:
        u = np.convolve(u, np.ones(window) / window, mode="same")
    fig = new_figure(1, 4.2)
    for j, index in enumerate(range(min(n, 2))):
        ax = fig.add_subplot(1, min(n, 2), j + 1, projection="3d")
        ax.plot(result.t, u, result.reference[:, index], lw=1.0, color="C3", ls="--",
                label="reference")
        ax.plot(result.t, u, result.x[:, index], lw=0.8, color="C0", label="plant")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("u (20 ms mean)" if chatters else "u")
        ax.set_zlabel("x_1" if index == 0 else "x_2")
        ax.set_title(f"({'ab'[j]}) control input and {'angle' if index == 0 else 'speed'}",
                     fontsize=10)
        if j == 0:
            ax.legend(fontsize=8, loc="upper left")
    return fig


def figure_error(result: SimulationResult) -> Figure:
    """|y - y_d| on a log scale with the accuracy mu."""
    fig = new_figure()
    ax = fig.subplots()
    err = np.abs(result.tracking_error)
    ax.semilogy(result.t, np.maximum(err, 1e-16), lw=0.7, label="|y - y_d|")
    ax.axhline(result.scenario.reference.mu, color="C3", ls="--", lw=0.8, label="mu")
    ax.set_xlabel("t [s]")
    ax.set_title(f"tracking error, {_title(result)}")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def write_figures(result: SimulationResult, out_dir: str | Path) -> list[Path]:
    """Write the figures of :data:`FIGURES` into ``out_dir``; returns their paths.

    Figure 6 is skipped for n = 1 (there is no x_2).
    """
    out = Path(out_dir)
    makers = {
        "fig4_control.png": figure_control,
        "fig5_output.png": lambda r: figure_state(r, 0),
        "fig6_speed.png": (lambda r: figure_state(r, 1)) if result.x.shape[1] > 1 else None,
        "fig7_3d.png": figure_3d,
        "tracking_error.png": figure_error,
    }
    return [save_figure(make(result), out / name) for name, make in makers.items() if make]
