"""Figures of a multi-input run: one per channel (y_i against y_d_i, the errors, s_i and
the Eq. 11 states lambda_i) and one per input (v_j and u_j = sat_j(v_j) with its limits),
labelled from ``[names]`` (:mod:`smcde.scenario.channels_names`).

Drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas (no pyplot state),
as the single-input figures are (:mod:`smcde.reports.plots`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.channels_simulate import ChannelsResult
from ..runtime.arguments import instance
from ..runtime.arguments import path as path_arg
from .plots import _chatters, _moving_average, draw, new_figure, plain

__all__ = ["CHANNELS_FIGURES", "channels_figure_makers", "write_channels_figures",
           "figure_channel", "figure_input"]

#: The figures :func:`write_channels_figures` writes (i a channel, j an input, 1-based).
CHANNELS_FIGURES = {
    "channel_{i}.png": "channel i: (a) y_i against y_d_i, (b) |y_i - y_d_i| on a log scale "
                       "with mu_i, and the compensated error |e_i|, (c) the sliding variable "
                       "s_i (Eq. 2), (d) the Eq. 11 states lambda_i_1..lambda_i_n_i",
    "input_{j}.png": "input j: the designed v_j and the applied u_j = sat_j(v_j) with its "
                     "limits u_min_j, u_max_j",
}


def _window(result: ChannelsResult, seconds: float = 0.02) -> int:
    ts = float(result.problem.sample_time)
    return max(1, int(round(seconds / ts)))


def _legend(ax) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)


def figure_channel(result: ChannelsResult, i: int):
    """Channel i (0-based): y_i and y_d_i; |y_i - y_d_i| and |e_i| on a log scale with
    mu_i (floored at 1e-6 mu_i); s_i (Eq. 2); lambda_i_1..lambda_i_n_i (Eq. 11)."""
    sc = result.scenario
    names, o, n = sc.names, sc.offsets[i], sc.order[i]
    t = result.t
    fig = new_figure(4, 2.3)
    ax_y, ax_e, ax_s, ax_l = fig.subplots(4, 1, sharex=True)
    ax_y.plot(t, result.y_d[:, i], "C3--", lw=1.0, label=f"y_d_{i + 1}")
    ax_y.plot(t, result.x[:, o], "C0", lw=0.8, label=f"y_{i + 1}")
    ax_y.set_ylabel(names.output_label(i), fontsize=8)
    _legend(ax_y)
    mu = float(sc.mu[i])
    floor = 1e-6 * mu
    ax_e.semilogy(t, np.maximum(np.abs(result.x[:, o] - result.y_d[:, i]), floor), lw=0.7,
                  label=f"|y_{i + 1} - y_d_{i + 1}|")
    ax_e.semilogy(t, np.maximum(np.abs(result.e[:, i]), floor), lw=0.6, ls=":",
                  label=f"|e_{i + 1}| (compensated)")
    ax_e.axhline(mu, color="C3", ls="--", lw=0.8, label=f"mu_{i + 1}")
    ax_e.set_ylim(bottom=floor)
    ax_e.set_ylabel(names.output_label(i, "error"), fontsize=8)
    _legend(ax_e)
    ax_s.plot(t, result.s[:, i], lw=0.7, color="C2", label=f"s_{i + 1}")
    ax_s.axhline(0.0, color="0.6", lw=0.6)
    ax_s.set_ylabel(f"s_{i + 1}", fontsize=8)
    _legend(ax_s)
    for q in range(n):
        ax_l.plot(t, result.lambda_[:, o + q], lw=0.8, label=f"lambda_{i + 1}_{q + 1}")
    ax_l.set_ylabel(f"lambda_{i + 1}", fontsize=8)
    ax_l.set_xlabel(names.time_label)
    _legend(ax_l)
    title = f"channel {i + 1}" + (f" ({names.states[i][0]})" if names.states else "")
    ax_y.set_title(plain(f"{title}, {sc.name}: compensation {sc.compensation!r}"), fontsize=9)
    return fig


def figure_input(result: ChannelsResult, j: int):
    """Input j (0-based): v_j and u_j = sat_j(v_j) with u_min_j and u_max_j; a chattering
    u_j (the sign law) is drawn as its 20 ms envelope and mean, as in Figure 4."""
    sc = result.scenario
    names, t = sc.names, result.t
    u, v = result.u[:, j], result.v[:, j]
    lo_u, hi_u = float(sc.u_min[j]), float(sc.u_max[j])
    fig = new_figure(1, 3.4)
    ax = fig.subplots()
    window = _window(result)
    if _chatters(u, window):
        from numpy.lib.stride_tricks import sliding_window_view

        padded = np.pad(u, (window // 2, window - 1 - window // 2), mode="edge")
        view = sliding_window_view(padded, window)
        ax.fill_between(t, view.min(axis=1), view.max(axis=1), color="C0", alpha=0.25, lw=0,
                        label=f"u_{j + 1} envelope (20 ms)")
        ax.plot(t, _moving_average(u, window), lw=0.9, color="C0",
                label=f"u_{j + 1}, 20 ms mean")
    else:
        ax.plot(t, v, lw=0.6, color="0.6", label=f"v_{j + 1} (designed)")
        ax.plot(t, u, lw=0.8, color="C0", label=f"u_{j + 1} = sat(v_{j + 1})")
    for limit in (lo_u, hi_u):
        ax.axhline(limit, color="C3", ls="--", lw=0.8)
    span = hi_u - lo_u
    finite = v[np.isfinite(v)]
    lo = min(lo_u - 0.25 * span, float(np.percentile(finite, 1)) if finite.size else lo_u)
    hi = max(hi_u + 0.25 * span, float(np.percentile(finite, 99)) if finite.size else hi_u)
    ax.set_ylim(lo, hi)
    ax.set_ylabel(names.input_label(j), fontsize=8)
    ax.set_xlabel(names.time_label)
    ax.set_title(plain(f"input {j + 1}, {sc.name}: limits [{lo_u:g}, {hi_u:g}]"), fontsize=9)
    _legend(ax)
    return fig


def channels_figure_makers(result: ChannelsResult
                           ) -> dict[str, tuple[Callable[..., Any], tuple]]:
    """The figures of :data:`CHANNELS_FIGURES` for ``result``: file name -> (maker,
    arguments); makers are module-level functions (a worker process can draw them)."""
    m = result.scenario.outputs
    makers: dict[str, tuple[Callable[..., Any], tuple]] = {}
    for i in range(m):
        makers[f"channel_{i + 1}.png"] = (figure_channel, (result, i))
    for j in range(m):
        makers[f"input_{j + 1}.png"] = (figure_input, (result, j))
    return makers


def write_channels_figures(result: ChannelsResult, out_dir: str | Path, *,
                           drawing: Any = None) -> list[Path]:
    """Write the figures of :data:`CHANNELS_FIGURES` into ``out_dir``; returns their paths
    (a figure that cannot be drawn is a FigureWarning and missing from the list)."""
    instance("result", result, ChannelsResult, what="a ChannelsResult (smcde.simulate)")
    out = Path(path_arg("out_dir", out_dir))
    write = draw if drawing is None else drawing.write
    return [p for name, (make, args) in channels_figure_makers(result).items()
            for p in write(out / name, make, *args)]
