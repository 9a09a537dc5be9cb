"""Figures of a closed-loop run (the paper's Figures 4-7, and the error on a log scale).

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas,
so no global pyplot state is touched, and saved atomically.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..engine.simulate import SimulationResult
from ..errors import FigureWarning, FolderError
from ..files import atomic_write_with
from ..runtime.arguments import instance
from ..runtime.arguments import path as path_arg
from ..scenario.codes import Compensation, Law

__all__ = ["write_figures", "figure_makers", "FIGURES", "DPI", "new_figure", "save_figure",
           "drawn", "draw", "plain", "error_floor", "error_label", "output_label",
           "input_label"]

#: Resolution of every figure written (dots per inch).
DPI = 120

#: File names of the figures :func:`write_figures` writes, and what each shows.
FIGURES = {
    "fig4_control.png": "Figure 4: (a) designed v and applied u with the limits, (b) lambda "
                        "(and xi, w when the compensation or the law has them)",
    "fig5_output.png": "Figure 5: output y against y_d",
    "fig6_speed.png": "Figure 6: x_2 against y_d' (n >= 2)",
    "fig7_3d.png": "Figure 7: 3-D views (t, u, y) and (t, u, x_2)",
    "tracking_error.png": "|y - y_d| on a log scale, with mu",
    "sensing.png": "with a [sensor]: each state (up to 3), true, measured and the "
                   "observer's estimate, and the estimation error |x_hat_i - x_i| on a "
                   "log scale",
}


if TYPE_CHECKING:  # Matplotlib is imported when a figure is drawn, not at start-up
    from matplotlib.figure import Figure


def new_figure(rows: int = 1, height: float = 3.6) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    return atomic_write_with(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))


def drawn(path: Path, write: Callable[[Path], Any]) -> list[Path]:
    """``[path]`` once ``write(path)`` has drawn and saved a figure there; or, if that
    fails (Matplotlib on extreme data, a full disk), ``[]`` and a :class:`FigureWarning`
    naming the figure: a figure never costs the computed run (its data files are written
    first, and the set they belong to is completed)."""
    try:
        write(path)
        return [path]
    except FolderError:  # the folder was swapped mid-run: refused, not a figure's failure
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of a figure is reported, not fatal
        reason = " ".join(str(exc).split())[:200]
        warnings.warn(FigureWarning(f"{path.name} not drawn ({type(exc).__name__}: {reason}); "
                                    "the other files are written"), stacklevel=2)
        return []


def draw(path: Path, make: Callable[..., Figure], *args: Any) -> list[Path]:
    """:func:`drawn` of the figure ``make(*args)``, saved at ``path``."""
    return drawn(path, lambda target: save_figure(make(*args), target))


def plain(text: str) -> str:
    """``text`` shown as written: a ``$`` in a scenario name is not Matplotlib mathtext."""
    return text.replace("$", r"\$")


def _title(result: SimulationResult) -> str:
    return plain(result.scenario.name)


def _chatters(u: np.ndarray, window: int) -> bool:
    """u switches so often that its raw plot is a solid band (the sign law)."""
    return len(u) > window and np.sum(np.abs(np.diff(u))) > 20 * (np.ptp(u) + 1e-300)


def _moving_average(u: np.ndarray, window: int) -> np.ndarray:
    return np.convolve(u, np.ones(window) / window, mode="same")


def _window(result: SimulationResult, seconds: float = 0.02) -> int:
    ts = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 1.0
    return max(1, int(round(seconds / ts)))


def _legend_outside(ax) -> None:
    """Legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)


def figure_control(result: SimulationResult) -> Figure:
    """Figure 4: (a) v and u = sat(v) with the limits; (b) the compensation state.

    A chattering input is drawn as its envelope (the running min and max over 20 ms)
    and its 20 ms moving average, with the raw signal in a zoomed inset.
    """
    p, names = result.scenario.plant, result.scenario.names
    fig = new_figure(2)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    window = _window(result)
    if _chatters(result.u, window):
        from numpy.lib.stride_tricks import sliding_window_view

        padded = np.pad(result.u, (window // 2, window - 1 - window // 2), mode="edge")
        view = sliding_window_view(padded, window)
        ax1.fill_between(result.t, view.min(axis=1), view.max(axis=1), color="C0", alpha=0.25,
                         lw=0, label="u envelope (20 ms)")
        ax1.plot(result.t, _moving_average(result.u, window), lw=0.9, color="C0",
                 label="u, 20 ms mean")
        inset = ax1.inset_axes([0.62, 0.08, 0.33, 0.35])
        middle = len(result.t) // 2
        span = slice(middle, min(len(result.t), middle + 5 * window))
        inset.plot(result.t[span], result.v[span], lw=0.5, color="0.5")
        inset.plot(result.t[span], result.u[span], lw=0.6, color="C0")
        inset.set_title("raw, zoomed", fontsize=6)
        inset.tick_params(labelsize=5)
    else:
        ax1.plot(result.t, result.v, lw=0.6, color="0.6", label="v (designed)")
        ax1.plot(result.t, result.u, lw=0.8, color="C0", label="u = sat(v)")
    for limit in (p.u_min, p.u_max):
        ax1.axhline(limit, color="C3", ls="--", lw=0.8)
    span_u = max(p.u_max, -p.u_min)
    lo = min(p.u_min - 0.5 * span_u, float(np.percentile(result.v, 1)))
    hi = max(p.u_max + 0.5 * span_u, float(np.percentile(result.v, 99)))
    ax1.set_ylim(lo, hi)
    ax1.set_ylabel(names.input_label)
    ax1.set_title(f"(a) control input, {_title(result)}")
    _legend_outside(ax1)
    ctrl = result.scenario.controller
    if ctrl.compensation_code in (Compensation.PAPER, Compensation.DEADZONE):
        for i in range(result.lambda_.shape[1]):
            ax2.plot(result.t, result.lambda_[:, i], lw=0.8, label=f"lambda_{i + 1}")
    if ctrl.compensation_code == Compensation.CHEN_GE_REN:
        ax2.plot(result.t, result.xi, lw=0.8, color="C4", label="xi (on s)")
    if ctrl.law_code == Law.SUPER_TWISTING:
        ax2.plot(result.t, result.w, lw=0.8, color="C2", label="w (super-twisting)")
    if not ax2.lines:  # plain SMC: nothing is compensated
        ax2.plot(result.t, result.lambda_[:, 0], lw=0.8, label="lambda_1 = 0 (none)")
    ax2.set_ylabel("compensation state")
    ax2.set_xlabel(names.time_label)
    ax2.set_title(f"(b) compensation {ctrl.compensation!r}, law {ctrl.law!r}")
    _legend_outside(ax2)
    return fig


def figure_state(result: SimulationResult, index: int) -> Figure:
    """Figures 5 (index 0) and 6 (index 1): x_{index+1} against y_d^(index)."""
    names = result.scenario.names
    fig = new_figure()
    ax = fig.subplots()
    commanded = result.problem.reference.commanded
    if commanded and index == 0:  # what was sent, beside what the filter made of it
        ax.plot(result.t, result.problem.reference.commands, color="0.55", lw=0.8, ls=":",
                label="command r")
    ax.plot(result.t, result.reference[:, index], "C3--", lw=1.0,
            label=("y_d" if index == 0 else f"y_d^({index})")
            + (" (filtered)" if commanded else ""))
    ax.plot(result.t, result.x[:, index], "C0", lw=0.8,
            label="y = x_1" if index == 0 else f"x_{index + 1}")
    ax.set_xlabel(names.time_label)
    ax.set_ylabel(names.state(index))
    what = names.states[index] if names.states else f"x_{index + 1}"
    ax.set_title(("output tracking" if index == 0 else f"{what} tracking")
                 + f", {_title(result)}")
    _legend_outside(ax)
    return fig


def figure_3d(result: SimulationResult) -> Figure:
    """Figure 7: the control input against (a) x_1 and (b) x_2, over time.

    A chattering input (the sign law) would fill the plot with a sheet; it is then
    drawn as its 20 ms moving average, and the axis says so.
    """
    n, names = result.x.shape[1], result.scenario.names
    u = result.u
    window = _window(result)
    chatters = _chatters(u, window)
    if chatters:
        u = _moving_average(u, window)
    fig = new_figure(1, 4.6)
    for j, index in enumerate(range(min(n, 2))):
        ax = fig.add_subplot(1, min(n, 2), j + 1, projection="3d")
        ax.plot(result.t, u, result.reference[:, index], lw=1.0, color="C3", ls="--",
                label="reference")
        ax.plot(result.t, u, result.x[:, index], lw=0.8, color="C0", label="plant")
        ax.set_xlabel(names.time_label, fontsize=8)
        ax.set_ylabel(names.input_label + (" (20 ms mean)" if chatters else ""), fontsize=8)
        ax.set_zlabel(names.state(index), fontsize=8)
        ax.set_box_aspect(None, zoom=0.76)  # room for the z label inside the canvas
        what = names.states[index] if names.states else f"x_{index + 1}"
        ax.set_title(f"({'ab'[j]}) control input and {what}", fontsize=10)
        if j == 0:
            ax.legend(fontsize=8, loc="upper left")
    return fig


def error_floor(result: SimulationResult) -> float:
    """The lower end of the log-scale error axes: 1e-6 mu (below it is round-off)."""
    return 1e-6 * float(result.scenario.reference.mu)


def error_label(names, what: str = "|y - y_d|") -> str:
    """``what`` with the output's unit from ``[names]`` (y is x_1): ``|y - y_d| [rad]``
    (the unit as written: ``[names]`` may hold mathtext, validated when loaded)."""
    unit = names.units[0] if names.units and names.units[0] else ""
    return what + (f" [{unit}]" if unit else "")


def input_label(names, what: str) -> str:
    """``what`` in the input's unit from ``[names]``: ``control_total_variation [V]``."""
    return what + (f" [{names.input_unit}]" if names.input_unit else "")


def output_label(names, what: str) -> str:
    """A signal in the output's units (lambda_1, the compensation state of y)."""
    return error_label(names, what)


def figure_error(result: SimulationResult) -> Figure:
    """|y - y_d| on a log scale with the accuracy mu, floored at :func:`error_floor`."""
    names = result.scenario.names
    fig = new_figure()
    ax = fig.subplots()
    floor = error_floor(result)
    err = np.abs(result.tracking_error)
    ax.semilogy(result.t, np.maximum(err, floor), lw=0.7, label="|y - y_d|")
    ax.axhline(result.scenario.reference.mu, color="C3", ls="--", lw=0.8, label="mu")
    ax.set_ylim(bottom=floor)
    ax.set_xlabel(names.time_label)
    ax.set_ylabel(error_label(names))
    ax.set_title(f"tracking error, {_title(result)}")
    _legend_outside(ax)
    return fig


def figure_sensing(result: SimulationResult) -> Figure:
    """The true states, the measurement and the estimate the law used; the estimation
    error on a log scale (a run with a ``[sensor]``)."""
    names, sensor = result.scenario.names, result.scenario.sensor
    shown = min(result.x.shape[1], 3)
    fig = new_figure(shown + 1, 2.4)
    axes = fig.subplots(shown + 1, 1, sharex=True)
    observer = result.problem.observer.kind
    for i in range(shown):
        ax = axes[i]
        ax.plot(result.t, result.x[:, i], "C0", lw=0.9, label=f"x_{i + 1} (true)")
        if i + 1 in sensor.measured:
            c = sensor.measured.index(i + 1)
            ax.plot(result.t, result.measurement[:, c], "C7", lw=0.5, alpha=0.7,
                    label=f"measured (channel {c + 1})")
        ax.plot(result.t, result.x_hat[:, i], "C1", lw=0.7, ls="--",
                label=f"x_hat_{i + 1} ({observer})")
        ax.set_ylabel(names.state(i))
        _legend_outside(ax)
    floor = error_floor(result)
    ax = axes[shown]
    for i in range(shown):
        ax.semilogy(result.t, np.maximum(np.abs(result.x_hat[:, i] - result.x[:, i]), floor),
                    lw=0.6, label=f"|x_hat_{i + 1} - x_{i + 1}|")
    ax.set_ylim(bottom=floor)
    ax.set_xlabel(names.time_label)
    ax.set_ylabel("estimation error")
    _legend_outside(ax)
    axes[0].set_title(f"measurement and estimate ({observer}), {_title(result)}")
    return fig


def figure_makers(result: SimulationResult) -> dict[str, tuple[Callable[..., Figure], tuple]]:
    """The figures of :data:`FIGURES` that ``result`` has: file name -> (maker, arguments).

    Figure 6 is left out for n = 1 (there is no x_2), ``sensing.png`` without a
    ``[sensor]``. Makers are module-level functions (a worker process can draw them).
    """
    makers = {"fig4_control.png": (figure_control, (result,)),
              "fig5_output.png": (figure_state, (result, 0)),
              "fig6_speed.png": (figure_state, (result, 1)),
              "fig7_3d.png": (figure_3d, (result,)),
              "tracking_error.png": (figure_error, (result,)),
              "sensing.png": (figure_sensing, (result,))}
    if result.x.shape[1] == 1:
        del makers["fig6_speed.png"]
    if result.measurement is None:
        del makers["sensing.png"]
    return makers


def write_figures(result: SimulationResult, out_dir: str | Path, *,
                  drawing: Any = None) -> list[Path]:
    """Write the figures of :data:`FIGURES` into ``out_dir``; returns their paths.

    Figure 6 is skipped for n = 1 (there is no x_2), ``sensing.png`` without a
    ``[sensor]``; a figure that cannot be drawn is a :class:`FigureWarning` and missing
    from the list (:func:`drawn`). ``drawing`` (a :class:`smcde.reports.drawing.Drawing`)
    has the figures it was given drawn ahead; default: drawn here, now.
    """
    instance("result", result, SimulationResult, what="a SimulationResult (smcde.simulate)")
    out = Path(path_arg("out_dir", out_dir))
    write = draw if drawing is None else drawing.write
    return [p for name, (make, args) in figure_makers(result).items()
            for p in write(out / name, make, *args)]
