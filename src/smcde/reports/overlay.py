"""A logged run beside the simulation: ``smcde overlay SCENARIO --log FILE``.

The log is a CSV file of a run of the scenario's controller outside smcde (a rig, the
exported C harness, the FMU, a :class:`~smcde.export.DiscreteController` loop) with a
column ``t`` (seconds from the start, increasing) and any of the ``trajectory.csv``
columns ``y``, ``u``, ``x_1..x_n`` and, with a ``[sensor]``, ``meas_1..meas_m``
(:func:`smcde.engine.simulate.csv_columns`); ``trajectory.csv`` itself is such a log.
Other columns (``y_d``, ``s``, ``lambda_1``, ...) are listed as not compared. A
``command`` column (the setpoint a caller sent) drives the simulation when the scenario
takes its reference at run time (``reference.source = "command"``): the command at t_k
is the log's last at or before t_k (its first before it), fed to the reference filter
in place of ``reference.command`` (:meth:`smcde.model.problem.Problem.with_commands`),
and to the controller of ``replay``. Without a ``command`` column such a scenario runs on
its own ``reference.command``; for a scenario with ``reference.y_d`` the column is listed
as not compared (there is no run-time reference to feed).

The scenario is simulated up to the log's last t. At a log time on the scenario's
sample grid (t = k Ts to 1e-9) the simulated sample k is compared; between samples
the states are interpolated linearly and u and the measurements held (zero-order
hold, as the controller applies them). For each column: the largest |log - simulation|,
where it is, the RMS, and the largest as a share of the simulated column's range.
When the log is on the grid, the lag of the log behind the simulation is sought in
whole samples (-L..L, L = min(50, samples / 4)): the lag that minimises the RMS of the
difference in ``y`` (else the first column compared), the smallest such lag when
several tie; a lag other than 0 is reported when its RMS is below half that of the log
as it is (a log shifted by one sample gives lag 1 and RMS 0 at that lag).

With ``replay``, the scenario's controller (:class:`~smcde.export.DiscreteController`)
is fed the log's measurements (``meas_1..meas_m`` with a sensor, else ``x_1..x_n``,
``y`` standing for x_1) at t_k = k Ts from t = 0, and its u is compared with the
logged u: the controller in the loop against smcde's, free of the plant model.

A multi-input scenario is held against its log by :mod:`smcde.reports.channels_overlay`
(columns ``y_i``, ``u_j``, ``x_q``; figures per channel), which ``smcde overlay`` calls
for one.

References
----------
Eq. 14 (the law), Eq. 11 (the compensator): the controller both runs share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..engine.simulate import SimulationResult, run_problem
from ..errors import DataError
from ..estimation.datafile import check_time, read_columns
from ..estimation.pipeline import resolve
from ..export.stepping import DiscreteController
from ..files import atomic_write_text, output_set
from ..runtime.resources import check_memory, simulation_bytes
from ..scenario.spec import Scenario
from .drawing import Drawing
from .outputs import to_json, versions
from .overlay_plots import figure_overlay

__all__ = ["ColumnDifference", "Lag", "Overlay", "overlay", "write_overlay", "figure_overlay",
           "OVERLAY_FILES", "MAX_LAG", "LAG_SHARE", "ON_GRID", "COMMAND"]

#: Largest lag searched, samples (and at most a quarter of the log).
MAX_LAG = 50
#: A lag is reported when the RMS at it is below this share of the RMS as logged.
LAG_SHARE = 0.5
#: A log time within this share of max(Ts, t) of k Ts is sample k.
ON_GRID = 1e-9
#: Files :func:`write_overlay` writes.
OVERLAY_FILES = ("overlay.json", "overlay.png", "overlay_difference.png", "scenario.toml")
#: The log column that drives a commanded scenario's reference filter.
COMMAND = "command"


@dataclass(frozen=True)
class ColumnDifference:
    """log - simulation (or - replay) of one column.

    Attributes
    ----------
    column : str
    max_abs : float
        max |difference| over the log's samples.
    t_max : float
        The log time of that largest difference, seconds.
    rms : float
        sqrt(mean(difference^2)).
    range : float
        max - min of the simulated (replayed) column.
    relative : float
        max_abs / range (max_abs itself when the range is 0).
    """

    column: str
    max_abs: float
    t_max: float
    rms: float
    range: float
    relative: float

    def to_dict(self) -> dict[str, Any]:
        return {"max_abs": self.max_abs, "t_of_max": self.t_max, "rms": self.rms,
                "simulated_range": self.range, "relative": self.relative}


@dataclass(frozen=True)
class Lag:
    """The lag of the log behind the simulation, in whole samples.

    Attributes
    ----------
    samples : int
        Positive: the log's value at t_k is the simulation's at t_(k - samples).
    seconds : float
    column : str
        The column the lag was sought on.
    rms_at_lag, rms_as_logged : float
        RMS of the difference at that lag (over the overlap) and at lag 0.
    searched : int
        Lags -searched..searched were tried.
    """

    samples: int
    seconds: float
    column: str
    rms_at_lag: float
    rms_as_logged: float
    searched: int

    @property
    def found(self) -> bool:
        """A lag other than 0 that explains the difference (:data:`LAG_SHARE`)."""
        return self.samples != 0 and self.rms_at_lag < LAG_SHARE * self.rms_as_logged

    def to_dict(self) -> dict[str, Any]:
        return {"samples": self.samples, "seconds": self.seconds, "column": self.column,
                "rms_at_lag": self.rms_at_lag, "rms_as_logged": self.rms_as_logged,
                "searched": self.searched, "found": self.found}


@dataclass(frozen=True)
class Overlay:
    """A log held against the simulation (and the replay) of a scenario.

    Attributes
    ----------
    scenario : Scenario
        The scenario simulated (``simulation.t_final`` the log's end).
    log : str
        The log's file name.
    t : ndarray, shape (N,)
        The log's times.
    logged, simulated : dict of str to ndarray, shape (N,)
        The compared columns of the log, and the simulation at the log's times.
    replayed : dict of str to ndarray or None
        ``{"u": ...}``: the controller fed the log's measurements (with ``replay``).
    simulation, replay : tuple of ColumnDifference
        Per compared column (``replay``: u only; empty without ``replay``).
    lag : Lag or None
        None when the log is not on the sample grid.
    on_grid : bool
        Every log time is a sample time k Ts.
    not_compared : tuple of str
        The log's other columns.
    log_commands : bool
        The simulation ran on the log's ``command`` column (module docstring).
    verdict : str
        One line, its numbers from the differences above.
    """

    scenario: Scenario = field(repr=False)
    log: str
    t: NDArray[np.float64] = field(repr=False)
    logged: dict[str, NDArray[np.float64]] = field(repr=False)
    simulated: dict[str, NDArray[np.float64]] = field(repr=False)
    replayed: dict[str, NDArray[np.float64]] | None = field(repr=False)
    simulation: tuple[ColumnDifference, ...]
    replay: tuple[ColumnDifference, ...]
    lag: Lag | None
    on_grid: bool
    not_compared: tuple[str, ...]
    verdict: str
    log_commands: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The content of ``overlay.json``."""
        return {"scenario": self.scenario.name, "log": self.log, "samples": int(len(self.t)),
                "t_first": float(self.t[0]), "t_last": float(self.t[-1]),
                "sample_time": float(self.scenario.simulation.sample_time),
                "on_grid": self.on_grid,
                "simulation": {d.column: d.to_dict() for d in self.simulation},
                "replay": {d.column: d.to_dict() for d in self.replay} if self.replayed
                else None,
                "lag": None if self.lag is None else self.lag.to_dict(),
                "not_compared": list(self.not_compared),
                "driven_by_the_log_command": self.log_commands, "verdict": self.verdict}


def _columns(scenario: Scenario) -> tuple[str, ...]:
    """The columns a log of this scenario's run can be compared on."""
    n = scenario.plant.order
    meas = tuple(f"meas_{j + 1}" for j in range(len(scenario.sensor.measured))) \
        if scenario.sensor.present else ()
    return ("y", "u", *(f"x_{i + 1}" for i in range(n)), *meas)


def _read(path: Path, scenario: Scenario, replay: bool
          ) -> tuple[np.ndarray, dict[str, np.ndarray], tuple[str, ...], np.ndarray | None]:
    """t, the compared columns, the others' names, and the commands (None: no column
    ``command``, or a scenario that takes no command)."""
    commanded = scenario.reference.commanded
    wanted = ("t", *_columns(scenario), *((COMMAND,) if commanded else ()))
    header, columns = read_columns(path, wanted)
    commands = columns.pop(COMMAND, None)
    if "t" not in columns:
        raise DataError(path, "missing column t (seconds from the start of the run); "
                              f"expected t and any of {', '.join(wanted[1:])}", line=1)
    t = columns.pop("t")
    check_time(path, t)
    if t[0] < 0:
        raise DataError(path, f"t starts at {t[0]:g}: the simulation starts at t = 0; "
                              "expected t >= 0", line=2, column="t")
    if not columns:
        raise DataError(path, f"no column to compare: expected any of "
                              f"{', '.join(_columns(scenario))} "
                              f"beside t; found {', '.join(header[:20])}", line=1)
    if replay:
        needed = _measured_columns(scenario, columns)
        missing = [name for name in ("u", *needed) if name not in columns]
        if missing:
            raise DataError(path, f"--replay needs the logged u and the controller's "
                                  f"measurements {', '.join(needed)}; missing "
                                  f"{', '.join(missing)}", line=1)
    others = tuple(h for h in header if h not in wanted)
    return t, columns, others, commands


def _measured_columns(scenario: Scenario, columns: dict[str, np.ndarray]) -> tuple[str, ...]:
    """The log columns the controller reads: meas_j with a sensor, else x_1..x_n (y for
    x_1 when x_1 is not logged)."""
    if scenario.sensor.present:
        return tuple(f"meas_{j + 1}" for j in range(len(scenario.sensor.measured)))
    states = [f"x_{i + 1}" for i in range(scenario.plant.order)]
    if "x_1" not in columns and "y" in columns:
        states[0] = "y"
    return tuple(states)


def _simulated(result: SimulationResult) -> dict[str, np.ndarray]:
    out = {"y": result.x[:, 0], "u": result.u}
    for i in range(result.x.shape[1]):
        out[f"x_{i + 1}"] = result.x[:, i]
    if result.scenario.sensor.present:
        for j in range(result.measurement.shape[1]):
            out[f"meas_{j + 1}"] = result.measurement[:, j]
    return out


def _at(t_log: np.ndarray, grid: np.ndarray, index: np.ndarray | None, name: str,
        values: np.ndarray) -> np.ndarray:
    """``values`` (on ``grid``) at the log's times: the sample itself on the grid, else
    states linear and held signals (u, meas) as held."""
    if index is not None:
        return values[index]
    if name == "u" or name.startswith("meas_"):
        return values[np.clip(np.searchsorted(grid, t_log, side="right") - 1, 0, None)]
    return np.interp(t_log, grid, values)


def _difference(name: str, t: np.ndarray, logged: np.ndarray, other: np.ndarray
                ) -> ColumnDifference:
    d = logged - other
    k = int(np.argmax(np.abs(d)))
    width = float(np.ptp(other))
    top = float(abs(d[k]))
    return ColumnDifference(column=name, max_abs=top, t_max=float(t[k]),
                            rms=float(np.sqrt(np.mean(d * d))), range=width,
                            relative=top / width if width > 0 else top)


def _lag(name: str, logged: np.ndarray, simulated: np.ndarray, ts: float) -> Lag:
    size = len(logged)
    reach = max(0, min(MAX_LAG, size // 4))
    best, best_rms = 0, math.inf
    at_zero = float(np.sqrt(np.mean((logged - simulated) ** 2)))
    for lag in sorted(range(-reach, reach + 1), key=lambda v: (abs(v), v)):
        if lag >= 0:
            d = logged[lag:] - simulated[:size - lag]
        else:
            d = logged[:size + lag] - simulated[-lag:]
        rms = float(np.sqrt(np.mean(d * d)))
        if rms < best_rms:
            best, best_rms = lag, rms
    return Lag(samples=best, seconds=best * ts, column=name, rms_at_lag=best_rms,
               rms_as_logged=at_zero, searched=reach)


def _grid_commands(t_log: np.ndarray, commands: np.ndarray, samples: int, ts: float
                   ) -> np.ndarray:
    """The log's commands at t_k = k Ts, k < ``samples``: the last logged at or before
    t_k (within :data:`ON_GRID`), the first one before the log starts."""
    grid = np.arange(samples) * ts
    at = np.searchsorted(t_log, grid + ON_GRID * np.maximum(ts, grid), side="right") - 1
    return commands[np.clip(at, 0, None)]


def _replay(result: SimulationResult, columns: dict[str, np.ndarray], t: np.ndarray,
            index: np.ndarray | None, path: Path) -> np.ndarray:
    ts = float(result.problem.sample_time)
    if index is None or index[0] != 0 or np.any(np.diff(index) != 1):
        raise DataError(path, f"--replay steps the controller at every sample t_k = k Ts "
                              f"(Ts = {ts:g} s) from t = 0; this log's times are not those "
                              "samples, in order from 0", column="t")
    names = _measured_columns(result.scenario, columns)
    table = np.column_stack([columns[name] for name in names])
    ctrl = DiscreteController(result.problem)
    if not result.problem.reference.commanded:
        return np.array([ctrl.step(k * ts, table[k]) for k in range(len(t))])
    commands = result.problem.reference.commands  # the log's, when it had them
    return np.array([ctrl.step(k * ts, table[k], command=float(commands[k]))
                     for k in range(len(t))])


def overlay(scenario: Scenario, log: str | Path, *, replay: bool = False) -> Overlay:
    """Hold a logged run against the simulation of ``scenario`` (module docstring).

    Parameters
    ----------
    scenario : Scenario
    log : path
        The CSV log.
    replay : bool
        Also feed the log's measurements to the scenario's controller and compare its u.

    Returns
    -------
    Overlay

    Raises
    ------
    DataError
        A log without t, with t not increasing or negative, a NaN or non-number, no
        column to compare, or (``replay``) without u or the measurements.
    """
    path = Path(log)
    t, logged, others, commands = _read(path, scenario, replay)
    ts = float(scenario.simulation.sample_time)
    last = max(int(math.ceil(t[-1] / ts - ON_GRID)), 1)
    run = scenario.with_values({"simulation.t_final": last * ts})
    problem = resolve(run)
    if commands is not None:  # the log's commands drive the reference filter
        problem = problem.with_commands(_grid_commands(t, commands, len(problem.t), ts))
    check_memory(simulation_bytes(problem, figures=True))
    result = run_problem(problem)
    grid = result.t
    index = np.rint(t / ts).astype(np.int64)
    on_grid = bool(np.all(index < len(grid)) and
                   np.all(np.abs(t - index * ts) <= ON_GRID * np.maximum(ts, np.abs(t))))
    index = index if on_grid else None
    full = _simulated(result)
    simulated = {name: _at(t, grid, index, name, full[name]) for name in logged}
    order = [name for name in _columns(scenario) if name in logged]
    diffs = tuple(_difference(name, t, logged[name], simulated[name]) for name in order)
    lag = None
    if on_grid and np.all(np.diff(index) == 1):
        first = "y" if "y" in logged else order[0]
        lag = _lag(first, logged[first], simulated[first], ts)
    replayed, replays = None, ()
    if replay:
        replayed = {"u": _replay(result, logged, t, index, path)}
        replays = (_difference("u", t, logged["u"], replayed["u"]),)
    verdict = _verdict(diffs, lag, replays, len(t), scenario)
    if commands is not None:
        verdict += (f"; the simulation ran on the log's {COMMAND} column "
                    f"({int(problem.reference.faults)} of its {len(problem.t)} samples faults, "
                    "held)")
    return Overlay(scenario=run, log=path.name, t=t, logged=logged, simulated=simulated,
                   replayed=replayed, simulation=diffs, replay=replays, lag=lag,
                   on_grid=on_grid, not_compared=others, verdict=verdict,
                   log_commands=commands is not None)


def _verdict(diffs: tuple[ColumnDifference, ...], lag: Lag | None,
             replays: tuple[ColumnDifference, ...], samples: int, scenario: Scenario) -> str:
    unit = scenario.names.time_unit
    worst = max(diffs, key=lambda d: (d.relative, d.max_abs))
    names = ", ".join(d.column for d in diffs)
    if worst.max_abs == 0:
        text = f"the log equals the simulation: {names} differ by 0 over {samples} samples"
    else:
        text = (f"the log differs from the simulation most in {worst.column}: max |log - "
                f"simulation| {worst.max_abs:.3g} at t = {worst.t_max:.6g} {unit} "
                f"({100 * worst.relative:.3g} % of its simulated range {worst.range:.3g}), "
                f"RMS {worst.rms:.3g}, over {samples} samples")
    if lag is not None and lag.found:
        text += (f"; the log lags the simulation by {lag.samples} sample(s) "
                 f"({lag.seconds:.6g} {unit}): RMS of the {lag.column} difference "
                 f"{lag.rms_at_lag:.3g} at that lag against {lag.rms_as_logged:.3g} as logged")
    for d in replays:
        text += ("; the controller fed the log's measurements gives the logged u "
                 + ("exactly" if d.max_abs == 0 else
                    f"to max |difference| {d.max_abs:.3g} at t = {d.t_max:.6g} {unit} "
                    f"(RMS {d.rms:.3g})"))
    return text


def write_overlay(result: Overlay, out_dir: str | Path, *,
                  drawing: Drawing | None = None) -> list[Path]:
    """Write :data:`OVERLAY_FILES` into ``out_dir`` as one set (a figure that cannot be
    drawn is a FigureWarning; the data files are written)."""
    drawing = drawing or Drawing()
    with output_set(out_dir) as out:
        written = [atomic_write_text(out / "overlay.json",
                                     to_json({**result.to_dict(), "versions": versions()})),
                   atomic_write_text(out / "scenario.toml", result.scenario.to_toml())]
        written += drawing.write(out / "overlay.png", figure_overlay, result)
        written += drawing.write(out / "overlay_difference.png", figure_overlay, result, True)
    return written
