"""A logged run of a multi-input controller beside the simulation: ``smcde overlay``.

The log is a CSV file with a column ``t`` (seconds from the start, increasing) and any of
the multi-input ``trajectory.csv`` columns ``y_1..y_m``, ``u_1..u_m`` and ``x_1..x_N``
(:func:`smcde.engine.channels_simulate.channels_columns`); ``trajectory.csv`` itself is
such a log. Its other columns (``y_d_i``, ``s_i``, ``lambda_i_q``, ``v_j``, ...) are
listed as not compared. The rules are those of the single-input overlay
(:mod:`smcde.reports.overlay`): the scenario is simulated up to the log's last t; on the
sample grid the simulated sample is compared, between samples the states (y_i, x_q) are
interpolated linearly and u_j held; per column the largest |log - simulation|, where,
the RMS and the share of the simulated range; on the grid the lag of the log (whole
samples, sought on ``y_1``, else the first column compared).

With ``replay``, the scenario's controller
(:class:`~smcde.export.stepping_channels.ChannelsController`, Eqs. 2, 11 and 14 per
channel and B_hat(x_k) v = w) is fed the log's states x_1..x_N (``y_i`` standing for the
first state of channel i when that x is not logged) at t_k = k Ts from t = 0, and each
logged u_j is compared with its u_j.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..engine.channels_simulate import ChannelsResult, run_channels_problem
from ..errors import DataError
from ..estimation.datafile import check_time, read_columns
from ..export.stepping_channels import ChannelsController
from ..files import atomic_write_text, output_set
from ..model.channels import resolve_channels
from ..scenario.channels import ChannelsScenario
from .drawing import Drawing
from .outputs import to_json, versions
from .overlay import ON_GRID, ColumnDifference, Overlay, _difference, _lag, _verdict
from .plots import new_figure, plain

__all__ = ["channels_overlay", "write_channels_overlay", "figure_channel_overlay",
           "channels_overlay_columns", "channel_of", "overlay_figure_names"]


def channels_overlay_columns(scenario: ChannelsScenario) -> tuple[str, ...]:
    """The columns a log of this scenario's run can be compared on, in order."""
    m, nx = scenario.outputs, scenario.states
    return (*(f"y_{i + 1}" for i in range(m)), *(f"u_{j + 1}" for j in range(m)),
            *(f"x_{q + 1}" for q in range(nx)))


def channel_of(scenario: ChannelsScenario, column: str) -> int:
    """The channel (0-based) a compared column belongs to: y_i and u_i to i, x_q to the
    channel whose states hold it."""
    kind, index = column.split("_")
    q = int(index) - 1
    if kind in ("y", "u"):
        return q
    return max(i for i, o in enumerate(scenario.offsets) if o <= q)


def _read(path: Path, scenario: ChannelsScenario, replay: bool
          ) -> tuple[np.ndarray, dict[str, np.ndarray], tuple[str, ...]]:
    wanted = ("t", *channels_overlay_columns(scenario))
    header, columns = read_columns(path, wanted)
    if "t" not in columns:
        raise DataError(path, "missing column t (seconds from the start of the run); "
                              f"expected t and any of {', '.join(wanted[1:])}", line=1)
    t = columns.pop("t")
    check_time(path, t)
    if t[0] < 0:
        raise DataError(path, f"t starts at {t[0]:g}: the simulation starts at t = 0; "
                              "expected t >= 0", line=2, column="t")
    if not columns:
        raise DataError(path, "no column to compare: expected any of "
                              f"{', '.join(wanted[1:])} beside t; found "
                              f"{', '.join(header[:20])}", line=1)
    if replay:
        needed = _measured_columns(scenario, columns)
        inputs = [f"u_{j + 1}" for j in range(scenario.outputs)]
        missing = [name for name in needed if name not in columns]
        if missing or not any(name in columns for name in inputs):
            raise DataError(path, "--replay needs a logged u_j and the controller's "
                                  f"measurements {', '.join(needed)}; missing "
                                  f"{', '.join(missing) or 'every u_j'}", line=1)
    others = tuple(h for h in header if h not in wanted)
    return t, columns, others


def _measured_columns(scenario: ChannelsScenario, columns: dict[str, np.ndarray]
                      ) -> tuple[str, ...]:
    """x_1..x_N, y_i for the first state of channel i where that x is not logged."""
    names = [f"x_{q + 1}" for q in range(scenario.states)]
    for i, o in enumerate(scenario.offsets):
        if names[o] not in columns and f"y_{i + 1}" in columns:
            names[o] = f"y_{i + 1}"
    return tuple(names)


def _simulated(result: ChannelsResult) -> dict[str, np.ndarray]:
    sc = result.scenario
    out: dict[str, np.ndarray] = {}
    for i, o in enumerate(sc.offsets):
        out[f"y_{i + 1}"] = result.x[:, o]
    for j in range(sc.outputs):
        out[f"u_{j + 1}"] = result.u[:, j]
    for q in range(sc.states):
        out[f"x_{q + 1}"] = result.x[:, q]
    return out


def _at(t_log: np.ndarray, grid: np.ndarray, index: np.ndarray | None, name: str,
        values: np.ndarray) -> np.ndarray:
    """``values`` at the log's times: the sample on the grid; else u_j held and the
    states linear."""
    if index is not None:
        return values[index]
    if name.startswith("u_"):
        return values[np.clip(np.searchsorted(grid, t_log, side="right") - 1, 0, None)]
    return np.interp(t_log, grid, values)


def _replay(result: ChannelsResult, columns: dict[str, np.ndarray], t: np.ndarray,
            index: np.ndarray | None, path: Path) -> np.ndarray:
    ts = float(result.problem.sample_time)
    if index is None or index[0] != 0 or np.any(np.diff(index) != 1):
        raise DataError(path, f"--replay steps the controller at every sample t_k = k Ts "
                              f"(Ts = {ts:g} s) from t = 0; this log's times are not those "
                              "samples, in order from 0", column="t")
    names = _measured_columns(result.scenario, columns)
    table = np.column_stack([columns[name] for name in names])
    ctrl = ChannelsController(result.problem)
    return np.array([ctrl.step(k * ts, table[k]) for k in range(len(t))])


def channels_overlay(scenario: ChannelsScenario, log: str | Path, *,
                     replay: bool = False) -> Overlay:
    """Hold a logged run against the simulation of a multi-input ``scenario`` (module
    docstring); what :func:`smcde.reports.overlay.overlay` does for one.

    Returns
    -------
    Overlay
        ``replayed`` holds the controller's u_j for each logged u_j (with ``replay``).

    Raises
    ------
    DataError
        A log without t, with t not increasing or negative, a NaN or non-number, no
        column to compare, or (``replay``) without a u_j or the states.
    """
    path = Path(log)
    t, logged, others = _read(path, scenario, replay)
    ts = float(scenario.simulation.sample_time)
    last = max(int(math.ceil(t[-1] / ts - ON_GRID)), 1)
    run = scenario.with_values({"simulation.t_final": last * ts})
    result = run_channels_problem(resolve_channels(run))
    grid = result.t
    index = np.rint(t / ts).astype(np.int64)
    on_grid = bool(np.all(index < len(grid)) and
                   np.all(np.abs(t - index * ts) <= ON_GRID * np.maximum(ts, np.abs(t))))
    index = index if on_grid else None
    full = _simulated(result)
    simulated = {name: _at(t, grid, index, name, full[name]) for name in logged}
    order = [name for name in channels_overlay_columns(scenario) if name in logged]
    diffs = tuple(_difference(name, t, logged[name], simulated[name]) for name in order)
    lag = None
    if on_grid and np.all(np.diff(index) == 1):
        first = "y_1" if "y_1" in logged else order[0]
        lag = _lag(first, logged[first], simulated[first], ts)
    replayed, replays = None, ()
    if replay:
        u = _replay(result, logged, t, index, path)
        replayed = {f"u_{j + 1}": u[:, j] for j in range(scenario.outputs)
                    if f"u_{j + 1}" in logged}
        replays = tuple(_difference(name, t, logged[name], values)
                        for name, values in replayed.items())
    verdict = _verdict(diffs, lag, (), len(t), scenario) + _replay_verdict(replays, scenario)
    return Overlay(scenario=run, log=path.name, t=t, logged=logged, simulated=simulated,
                   replayed=replayed, simulation=diffs, replay=replays, lag=lag,
                   on_grid=on_grid, not_compared=others, verdict=verdict)


def _replay_verdict(replays: tuple[ColumnDifference, ...], scenario: ChannelsScenario
                    ) -> str:
    if not replays:
        return ""
    names = ", ".join(d.column for d in replays)
    worst = max(replays, key=lambda d: d.max_abs)
    if worst.max_abs == 0:
        return f"; the controller fed the log's states gives the logged {names} exactly"
    return (f"; the controller fed the log's states gives the logged {names} to max "
            f"|difference| {worst.max_abs:.3g} in {worst.column} at t = {worst.t_max:.6g} "
            f"{scenario.names.time_unit} (RMS {worst.rms:.3g})")


def figure_channel_overlay(result: Overlay, channel: int, difference: bool = False):
    """The compared columns of channel ``channel`` (0-based: y_i, its states, u_i): the log
    against the simulation (and the replay); with ``difference``, log - simulation."""
    sc = result.scenario
    names = [d.column for d in result.simulation if channel_of(sc, d.column) == channel]
    fig = new_figure(rows=len(names), height=2.4)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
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
        ax.set_ylabel(_label(sc, name), fontsize=8)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel(sc.names.time_label)
    what = "difference, " if difference else ""
    axes[0].set_title(plain(f"{sc.name}, channel {channel + 1}: {what}log {result.log} "
                            "against the simulation"), fontsize=9)
    return fig


def _label(scenario: ChannelsScenario, name: str) -> str:
    """The axis label of a compared column, from ``[names]``."""
    names = scenario.names
    kind, index = name.split("_")
    k = int(index) - 1
    if kind == "y":
        return names.output_label(k)
    if kind == "u":
        return names.input_label(k)
    i = channel_of(scenario, name)
    return names.state(i, k - scenario.offsets[i], scenario.offsets)


def overlay_figure_names(result: Overlay) -> list[tuple[str, int, bool]]:
    """(file name, channel, difference) of each overlay figure: two per channel with a
    compared column."""
    sc = result.scenario
    channels = sorted({channel_of(sc, d.column) for d in result.simulation})
    return [(f"overlay_channel_{i + 1}{'_difference' if diff else ''}.png", i, diff)
            for i in channels for diff in (False, True)]


def write_channels_overlay(result: Overlay, out_dir: str | Path, *,
                           drawing: Drawing | None = None) -> list[Path]:
    """Write ``overlay.json``, ``scenario.toml`` and per channel with a compared column
    ``overlay_channel_i.png`` and ``overlay_channel_i_difference.png``, as one set."""
    drawing = drawing or Drawing()
    with output_set(out_dir) as out:
        written = [atomic_write_text(out / "overlay.json",
                                     to_json({**result.to_dict(), "versions": versions()})),
                   atomic_write_text(out / "scenario.toml", result.scenario.to_toml())]
        for name, channel, diff in overlay_figure_names(result):
            written += drawing.write(out / name, figure_channel_overlay, result, channel, diff)
    return written
