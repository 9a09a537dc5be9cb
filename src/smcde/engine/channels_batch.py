"""Batches of multi-input runs: B variants of one square plant, metrics per channel.

``run_channels_variants(scenario, {"plant.params.m2": [1.0, 1.3], "controller.eta":
[[2, 2], [3, 2]]})`` (what :func:`smcde.simulate_batch` calls for a
:class:`~smcde.scenario.channels.ChannelsScenario`) runs the compiled loop of
:mod:`smcde.engine.channels_kernel` once per variant, logging off, the rows shared by
threads (the loop releases the GIL; :func:`smcde.runtime.threads.run_tasks`,
:func:`~smcde.runtime.threads.kernel_threads`), and returns each variant's metrics per
channel and the worst over the channels, without storing trajectories.

Each variant is the scenario with the variant's keys replaced
(:meth:`ChannelsScenario.with_values`: validated by the scenario's own rules, so a bad
value is refused naming its row and key), run with the nominal problem's tables: the
programs of f, B and B_hat, y_d_i on the grid, d_i on the RK4 stage grid and the RK4
steps per sample S. Its controller row (gains, limits, ``[controller.params]``, the
Eq. 11 tables) is :func:`smcde.model.channels.controller_row` of that scenario, the
code of a single run, so every row's metrics equal those of :func:`smcde.simulate` of
:meth:`ChannelsBatchResult.scenario_of` bit for bit (tested).

Two limits, as in the single-input batch (:mod:`smcde.engine.parameters`):

- a plant parameter that appears in ``plant.disturbance`` cannot vary (d_i is sampled
  once per batch);
- every variant integrates with the nominal S (``simulation.substeps = "auto"`` is
  pinned to it in :attr:`ChannelsBatchResult.scenario`); a variant of the plant's
  parameters, x0 or limits is checked against that step as a given ``substeps`` is
  (h rho <= 1, :func:`smcde.model.stiffness.choose_substeps`, rho of the Jacobian under
  a held u, :func:`smcde.model.channels.held_input_radius`) and refused, naming its row,
  where RK4 would be inaccurate or unstable.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ScenarioError
from ..model.channels import ChannelsProblem, controller_row, held_input_radius, resolve_channels
from ..model.stiffness import choose_substeps
from ..runtime.arguments import mapping, options, real_array
from ..runtime.threads import LONG_WORK, current_kernel_threads, kernel_threads, run_tasks
from ..scenario.channels import ChannelsScenario
from ..scenario.rules import suggest_then
from .channels_kernel import (
    STATUS_SINGULAR,
    ChannelsShared,
    channels_work_length,
    run_channels,
)
from .kernel import ACCUMULATORS, rows_per_task
from .summary import summarize

__all__ = ["ChannelsBatchResult", "run_channels_variants", "channels_batch_keys",
           "CHANNEL_METRICS"]

#: Per-channel metrics of a batch row (the fields of
#: :class:`~smcde.engine.channels_simulate.ChannelMetrics` but ``mu``); ``worst`` holds
#: the worst of each over the channels, with ``success``, ``diverged``, ``diverged_at``,
#: ``singular`` and ``rcond``.
CHANNEL_METRICS = ("rms_tracking_error", "max_abs_tracking_error",
                   "rms_tracking_error_second_half", "max_abs_tracking_error_second_half",
                   "time_to_accuracy", "settled", "saturated_fraction",
                   "control_total_variation", "max_abs_lambda_1")
#: Keys with one value per channel: columns (B, m).
_PER_CHANNEL = ("plant.u_max", "plant.u_min", "controller.eta", "controller.k",
                "controller.boundary_layer")
#: Keys with n_i values per channel: columns (B, N), channel by channel (as x).
_PER_STATE = ("plant.x0", "controller.c", "controller.m")
#: Keys that change the plant's Jacobian under a held u (checked against the RK4 step).
_STIFF = ("plant.x0", "plant.u_max", "plant.u_min")
_SAMPLES = ACCUMULATORS.index("samples")


def channels_batch_keys(scenario: ChannelsScenario) -> tuple[str, ...]:
    """Every key a batch of ``scenario`` can vary."""
    names = sorted(scenario.params)
    return (*_PER_CHANNEL, *_PER_STATE, *(f"plant.params.{n}" for n in names),
            *(f"controller.params.{n}" for n in names))


@dataclass(frozen=True, repr=False)
class ChannelsBatchResult:
    """Metrics of B variants of a multi-input scenario.

    Attributes
    ----------
    scenario : ChannelsScenario
        The nominal scenario as it ran (``simulation.substeps`` the batch's S).
    variants : dict of str to ndarray
        The varied values as given: (B,) for a parameter, (B, m) for a key with one
        value per channel, (B, N) for ``plant.x0``, ``controller.c``, ``controller.m``
        (channel by channel).
    metrics : dict of str to ndarray, shape (B, m)
        :data:`CHANNEL_METRICS` per channel (``time_to_accuracy`` NaN where not settled;
        ``saturated_fraction`` and ``control_total_variation`` of input i).
    worst : dict of str to ndarray, shape (B,)
        The worst of each metric over the channels (largest errors, fraction, variation
        and |lambda_1|; the latest ``time_to_accuracy``, NaN if a channel never settled;
        ``settled`` when every channel settled), ``success`` (not stopped and every
        channel's max |y_i - y_d_i| over the second half <= mu_i), ``diverged`` (the
        state left ``simulation.state_limit`` or B_hat(x_k) was singular),
        ``diverged_at`` (s, NaN when not), ``singular`` and ``rcond`` (rcond_1 of the
        B_hat(x_k) that stopped the run, NaN when none did).
    problem : ChannelsProblem
        The nominal problem.
    """

    scenario: ChannelsScenario
    variants: dict[str, NDArray]
    metrics: dict[str, NDArray]
    worst: dict[str, NDArray]
    problem: ChannelsProblem = field(repr=False)

    @property
    def size(self) -> int:
        """B."""
        return len(self.worst["success"])

    def columns(self) -> dict[str, np.ndarray]:
        """The varied values (``KEY_j`` per component of a vector key), each metric per
        channel (``NAME_i``, i = 1..m) and the worst (``worst_NAME``), one row per variant."""
        data: dict[str, np.ndarray] = {}
        for key, values in self.variants.items():
            if values.ndim == 2:
                for j in range(values.shape[1]):
                    data[f"{key}_{j + 1}"] = values[:, j]
            else:
                data[key] = values
        for name in CHANNEL_METRICS:
            for i in range(self.scenario.outputs):
                data[f"{name}_{i + 1}"] = self.metrics[name][:, i]
        for name, values in self.worst.items():
            data[f"worst_{name}"] = values
        return data

    def to_dataframe(self):
        """:meth:`columns` as a DataFrame."""
        from ..runtime.frames import dataframe

        return dataframe(self.columns())

    def __repr__(self) -> str:
        keys = ", ".join(self.variants)
        return (f"ChannelsBatchResult({self.scenario.name!r}: {self.size} variants of {keys},"
                f" {self.scenario.outputs} channels; success "
                f"{100 * float(np.mean(self.worst['success'])):.1f} %, stopped "
                f"{int(np.sum(self.worst['diverged']))})")

    def scenario_of(self, index: int) -> ChannelsScenario:
        """The scenario of variant ``index``, to re-run it with :func:`smcde.simulate`
        (which then gives the row's metrics bit for bit)."""
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or \
                not 0 <= index < self.size:
            raise ScenarioError(f"index = {index!r}: expected an integer from 0 to "
                                f"{self.size - 1} (a row of the batch)")
        return self.scenario.with_values(_row_values(self.scenario, self.variants,
                                                     int(index)))


def _row_values(scenario: ChannelsScenario, columns: Mapping[str, np.ndarray], row: int
                ) -> dict:
    """The dotted keys of one row as ``with_values`` takes them (c and m split per
    channel)."""
    values = {}
    for key, column in columns.items():
        value = column[row]
        if key in ("controller.c", "controller.m"):
            parts, at = [], 0
            for n in scenario.order:
                parts.append(value[at:at + n].tolist())
                at += n
            values[key] = parts
        else:
            values[key] = value.tolist() if np.ndim(value) else float(value)
    return values


def _columns(scenario: ChannelsScenario, variants: Mapping[str, ArrayLike]
             ) -> dict[str, np.ndarray]:
    """The columns checked for keys, shapes, row counts and finiteness."""
    if not variants:
        raise ScenarioError("variants: give at least one key, e.g. "
                            "{'controller.eta': [[2.0, 2.0], [3.0, 2.0]]}")
    known = channels_batch_keys(scenario)
    in_d = {s.name for expr in scenario.parsed["disturbance"] for s in expr.free_symbols}
    m, states = scenario.outputs, scenario.states
    cols: dict[str, np.ndarray] = {}
    size = None
    for key, values in variants.items():
        if key not in known:
            raise ScenarioError(f"variants[{key!r}]: not a batch key of this multi-input "
                                "scenario" + suggest_then(key, known, "batch keys: "
                                                          + ", ".join(known)))
        arr = real_array(f"variants[{key!r}]", values)
        width = m if key in _PER_CHANNEL else states if key in _PER_STATE else None
        shape = "(B,)" if width is None else f"(B, {width})"
        what = "" if width is None else (f": one value per channel, m = {m}"
                                         if key in _PER_CHANNEL else
                                         f": N = {states} values, channel by channel")
        if arr.ndim != (1 if width is None else 2) or (width is not None and
                                                       arr.shape[1] != width):
            raise ScenarioError(f"variants[{key!r}]: shape {arr.shape}, expected {shape}{what}")
        if arr.shape[0] == 0:
            raise ScenarioError(f"variants[{key!r}]: no rows; give at least one variant")
        if size is not None and arr.shape[0] != size:
            raise ScenarioError(f"variants[{key!r}]: {arr.shape[0]} rows, expected {size} "
                                "like the other keys")
        bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1))
        if bad.size:
            raise ScenarioError(f"variants[{key!r}]: non-finite values at rows "
                                f"{bad[:5].tolist()}")
        name = key[len("plant.params."):]
        if key.startswith("plant.params.") and name in in_d:
            raise ScenarioError(f"variants[{key!r}]: {name} appears in plant.disturbance, "
                                "which is sampled once per batch; move the parameter out "
                                "of d, or run the variants one by one")
        cols[key] = arr
        size = len(arr)
    return cols


def run_channels_variants(scenario: ChannelsScenario | ChannelsProblem,
                          variants: Mapping[str, ArrayLike], *, workers: int | None = None,
                          chunk_size: int = 8192,
                          progress: Callable[[int, int], None] | None = None
                          ) -> ChannelsBatchResult:
    """Run B variants of a multi-input scenario; their metrics per channel.

    Parameters
    ----------
    scenario : ChannelsScenario or ChannelsProblem
    variants : mapping of str to array_like
        Keys of :func:`channels_batch_keys` to B rows each (shapes in
        :class:`ChannelsBatchResult`).
    workers : int, optional
        Threads (default: every core this process may use).
    chunk_size : int
        Variants per call of the threads (progress is reported per chunk).
    progress : callable, optional
        ``progress(done, total)`` after each chunk.

    Returns
    -------
    ChannelsBatchResult

    Raises
    ------
    ScenarioError
        An unknown key, a wrong shape, rows that disagree, a value the scenario's rules
        refuse, or a variant whose plant is too stiff for the batch's RK4 step; the
        message names the key and the first bad row.

    References
    ----------
    Eqs. 1, 2, 11 and 14 per channel; docs/many-inputs.md.

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> sc = channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["g", "0.2"], ["0", "1"]],
    ...               "u_max": [2.0, 2.0], "x0": [0.5, -0.5], "params": {"g": 1.0}},
    ...     "reference": {"y_d": ["0", "0"]},
    ...     "controller": {"eta": [1.0, 1.0], "switching": "sat"},
    ...     "simulation": {"t_final": 2.0}})
    >>> res = run_channels_variants(sc, {"plant.params.g": [1.0, 0.5]})
    >>> res.metrics["settled"].tolist(), res.worst["success"].tolist()
    ([[True, True], [True, True]], [True, True])
    """
    problem = scenario if isinstance(scenario, ChannelsProblem) else \
        resolve_channels(scenario)
    variants = mapping("variants", variants, what="a mapping of dotted keys to arrays")
    options(workers=workers, chunk_size=chunk_size, progress=progress)
    nominal = problem.scenario
    if nominal.simulation.substeps != problem.substeps:  # "auto": pinned to what ran
        nominal = nominal.with_values({"simulation.substeps": problem.substeps})
    cols = _columns(nominal, variants)
    size = len(next(iter(cols.values())))
    parameters = problem.parameters
    stiff = any(k in _STIFF or k.startswith("plant.params.") for k in cols)
    parsed = nominal.parsed
    sim = nominal.simulation
    shared, rows = [], []
    tables: dict = {}  # the Eq. 11 tables by poles: computed once for the variants sharing them
    for r in range(size):
        values = _row_values(nominal, cols, r)
        try:
            sc = nominal.with_values(values)
            if stiff:
                radius, at = held_input_radius(
                    sc, parsed["f"], parsed["b"], problem.yd, problem.t, parameters,
                    tuple(sc.params[k] for k in parameters))
                choose_substeps(problem.substeps, problem.sample_time, radius, at,
                                allow_unstable=sim.allow_unstable_step)
        except ScenarioError as exc:
            found = exc.problems[0]
            keys = ", ".join(cols)
            raise ScenarioError(f"variants ({keys}): row {r} is invalid: {found}") from None
        p_true = np.array([sc.params[k] for k in parameters], dtype=float)
        p_true.setflags(write=False)  # as the single run's: the same compiled loop
        hat = {**sc.params, **sc.controller_params}
        p_hat = np.array([hat[k] for k in parameters], dtype=float)
        p_hat.setflags(write=False)
        rows.append(controller_row(sc, p_hat, tables))
        shared.append(ChannelsShared(yd=problem.yd, d_fine=problem.d_fine,
                                     substeps=problem.substeps,
                                     limit=float(sim.state_limit),
                                     mu=np.array(sc.mu, dtype=float),
                                     x0=np.array(sc.x0, dtype=float), p_true=p_true))
    m, nx = nominal.outputs, nominal.states
    acc = np.empty((size, m, len(ACCUMULATORS)))
    final = np.empty((size, nx))
    status = np.zeros(size, dtype=np.int64)
    with kernel_threads(workers):
        threads = current_kernel_threads()
        for start in range(0, size, chunk_size):
            stop = min(start + chunk_size, size)
            _run_rows_threaded(problem, shared, rows, start, stop, acc, final, status,
                               threads)
            if progress is not None:
                progress(stop, size)
    metrics, worst = _metrics(nominal, problem.sample_time, acc, status)
    return ChannelsBatchResult(scenario=nominal, variants=cols, metrics=metrics, worst=worst,
                               problem=problem)


def _run_rows(problem: ChannelsProblem, shared: list, rows: list, start: int, stop: int,
              acc: np.ndarray, final: np.ndarray, status: np.ndarray) -> None:
    """Rows ``start:stop``, one compiled run each (the GIL released inside it)."""
    config, sc = problem.config, problem.scenario
    m, nx = sc.outputs, sc.states
    longest = int(np.max(np.diff(config.starts)))
    work = np.empty(channels_work_length(nx, m, max(sc.order), longest, config.definitions))
    perm = np.empty(m, dtype=np.int64)
    empty_x, empty_m = np.empty((0, nx)), np.empty((0, m))
    for r in range(start, stop):
        status[r] = run_channels(shared[r], config, rows[r], False, empty_x, empty_x, empty_m,
                                 empty_m, empty_m, empty_m, empty_m, acc[r], final[r], perm,
                                 work)


def _run_rows_threaded(problem: ChannelsProblem, shared: list, rows: list, start: int,
                       stop: int, acc: np.ndarray, final: np.ndarray, status: np.ndarray,
                       threads: int) -> None:
    """Rows ``start:stop`` on ``threads`` threads (:func:`~smcde.engine.kernel.
    rows_per_task` rows per task); a long chunk on worker threads even with one thread,
    so that Ctrl-C is honoured (:func:`~smcde.runtime.threads.run_tasks`)."""
    count = stop - start
    work = count * len(problem.t) * max(1, problem.substeps)
    if (threads <= 1 or count < 2) and work <= LONG_WORK:
        _run_rows(problem, shared, rows, start, stop, acc, final, status)
        return
    step = rows_per_task(count, max(1, threads))
    run_tasks([partial(_run_rows, problem, shared, rows, s, min(s + step, stop), acc, final,
                       status) for s in range(start, stop, step)], threads)


def _metrics(scenario: ChannelsScenario, ts: float, acc: np.ndarray, status: np.ndarray
             ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per-channel metrics (:func:`summarize` of each channel's accumulators, the code of
    :func:`~smcde.engine.channels_simulate.channels_metrics`) and the worst."""
    m = scenario.outputs
    singular = status == STATUS_SINGULAR
    diverged_at = acc[:, 0, ACCUMULATORS.index("diverged_at")].copy()
    rcond = np.where(singular, acc[:, 0, _SAMPLES], np.nan)
    if singular.any():  # the kernel left rcond where channel 1 counts its samples: the
        # samples before t_k, which the run did not accumulate
        acc = acc.copy()
        acc[singular, 0, _SAMPLES] = np.round(diverged_at[singular] / ts)
    per = [summarize(np.ascontiguousarray(acc[:, i, :]), status, ts, float(scenario.mu[i]))
           for i in range(m)]
    metrics = {name: np.stack([p[name] for p in per], axis=1) for name in CHANNEL_METRICS}
    worst = {}
    for name in CHANNEL_METRICS:
        values = metrics[name]
        if name == "settled":
            worst[name] = np.all(values, axis=1)
        elif name == "time_to_accuracy":
            worst[name] = np.where(np.all(np.isfinite(values), axis=1),
                                   np.max(values, axis=1), np.nan)
        else:
            worst[name] = np.max(values, axis=1)
    mu = np.array(scenario.mu, dtype=float)
    stopped = status != 0
    with np.errstate(invalid="ignore"):
        within = np.all(metrics["max_abs_tracking_error_second_half"] <= mu, axis=1)
    worst["success"] = ~stopped & within
    worst["diverged"] = stopped
    worst["diverged_at"] = np.where(stopped, diverged_at, np.nan)
    worst["singular"] = singular
    worst["rcond"] = rcond
    return metrics, worst
