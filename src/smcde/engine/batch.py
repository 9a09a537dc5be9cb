"""Batches of closed-loop runs: B variants of one problem, metrics per variant.

``run_variants(problem, {"plant.b": b_values, "controller.eta": eta_values})``
(what :func:`smcde.simulate_batch` calls once the scenario is resolved) runs the
compiled loop of :mod:`smcde.engine.kernel` once per row, in parallel
threads (or on a Dask cluster, :mod:`smcde.runtime.cluster`), and returns the
tracking metrics per variant without storing trajectories, so memory grows with B
only through the metrics. Each variant runs exactly the code of a single run with
its values, and the metrics come from the same accumulators by the same code
(:func:`smcde.engine.summary.summarize`), so they equal those of one-by-one runs.

Every variant's controller uses the nominal problem's b_hat and f-hat parameters
(unless ``controller.b_hat`` itself is varied): with ``b_hat = "estimate"`` the
estimate is made once, on the nominal scenario (:func:`smcde.simulate_batch`), as
a robustness study asks how a controller tuned on the nominal plant copes with
other plants.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ScenarioError
from ..model.problem import Problem
from ..runtime.arguments import instance, mapping, options
from ..runtime.checkpoint import Checkpoint
from ..runtime.chunks import chunk_name, load_chunk
from ..runtime.resources import batch_bytes, check_memory
from ..runtime.threads import kernel_threads
from ..scenario.spec import Scenario
from .calibration import check_runs_time
from .variants import (
    BATCH_METRICS,
    PreparedBatch,
    check_chunk,
    prepare_batch,
    rows_of,
    run_chunk,
)

__all__ = ["BatchResult", "run_variants", "BATCH_METRICS", "load_batch_chunk"]


@dataclass(frozen=True, repr=False)
class BatchResult:
    """Metrics of B variants of a problem.

    Attributes
    ----------
    scenario : Scenario
        The nominal scenario as it ran (numeric b_hat and f-hat parameters).
    variants : dict of str to ndarray
        The varied values, shape (B,) or (B, n), as given, plus ``plant.u_min`` when it
        was derived from a varied ``plant.u_max`` (symmetric actuator), and ``plant.b``
        / ``controller.b_hat`` when they follow varied parameters (``plant.b`` an
        expression, :func:`smcde.engine.parameters.derived_gains`).
    metrics : dict of str to ndarray, shape (B,)
        See :data:`BATCH_METRICS`. ``time_to_accuracy`` is NaN where never reached;
        ``success`` means not diverged and max |y - y_d| <= mu over the second half;
        ``integral_squared_error`` is sum (y - y_d)^2 Ts.
    b_hat : float
        The nominal controller's b_hat (used where ``controller.b_hat`` is not varied).
    params_hat : dict of str to float
        The controller's values of f's parameters.
    problem : Problem
        The nominal problem.
    """

    scenario: Scenario
    variants: dict[str, NDArray]
    metrics: dict[str, NDArray]
    b_hat: float
    params_hat: dict[str, float]
    problem: Problem = field(repr=False)

    @property
    def size(self) -> int:
        """B."""
        return len(self.metrics["success"])

    def columns(self) -> dict[str, np.ndarray]:
        """The varied values (a column per component of a vector key, ``KEY_i``), then
        every metric of :data:`BATCH_METRICS`, one row per variant."""
        data: dict[str, np.ndarray] = {}
        for key, values in self.variants.items():
            if values.ndim == 2:
                for j in range(values.shape[1]):
                    data[f"{key}_{j + 1}"] = values[:, j]
            else:
                data[key] = values
        for name in BATCH_METRICS:
            data[name] = np.asarray(self.metrics[name])
        return data

    def to_dataframe(self):
        """:meth:`columns` as a DataFrame."""
        from ..runtime.frames import dataframe

        return dataframe(self.columns())

    def __repr__(self) -> str:
        keys = ", ".join(self.variants)
        return (f"BatchResult({self.scenario.name!r}: {self.size} variants of {keys}; "
                f"success {100 * float(np.mean(self.metrics['success'])):.1f} %, diverged "
                f"{int(np.sum(self.metrics['diverged']))})")

    def scenario_of(self, index: int) -> Scenario:
        """The scenario of one variant, to re-run it with :func:`smcde.simulate`.

        The nominal scenario already pins the controller that ran (numeric b_hat,
        f-hat parameters, the observer and its gains), so only the varied keys change;
        with a sensor, ``sensor.stream`` becomes the variant's noise stream, so the run
        repeats its very noise.
        """
        values: dict = {}
        for key, column in self.variants.items():
            if key == "plant.b" and self.scenario.plant.b_expression:
                continue  # derived: the scenario's expression gives it from the parameters
            if key == "plant.disturbance_scale":
                raise ScenarioError("plant.disturbance_scale has no scenario key; scale "
                                    "plant.disturbance by hand")
            value = column[index]
            values[key] = value.tolist() if np.ndim(value) else float(value)
        sensor = self.scenario.sensor
        if sensor.present or any(key.startswith("sensor.") for key in values):
            values["sensor.stream"] = sensor.stream + index  # this variant's noise
            if not sensor.present:  # a new [sensor] keeps what the batch measured, and
                values["sensor.measured"] = "state"  # the observer the batch ran
                values["controller.observer"] = "none"
        return self.scenario.with_values(values)


def run_variants(problem: Problem, variants: Mapping[str, ArrayLike], *,
                 workers: int | None = None, chunk_size: int = 8192,
                 progress: Callable[[int, int], None] | None = None,
                 scheduler: object | None = None,
                 checkpoint: Checkpoint | None = None) -> BatchResult:
    """Run B variants of a resolved problem and return their metrics.

    :func:`smcde.simulate_batch` is the public form (a scenario is resolved first).

    Parameters
    ----------
    problem : Problem
        A resolved problem (:func:`smcde.resolve`).
    variants, workers, chunk_size, progress, scheduler, checkpoint
        As for :func:`smcde.simulate_batch`.

    Returns
    -------
    BatchResult

    """
    instance("problem", problem, Problem,
             what="a resolved Problem (smcde.resolve; smcde.simulate_batch takes a scenario)")
    variants = mapping("variants", variants, what="a mapping of dotted keys to arrays")
    options(workers=workers, chunk_size=chunk_size, progress=progress)
    instance("checkpoint", checkpoint, Checkpoint, what="a Checkpoint", none=True)
    check_memory(batch_bytes(problem, variants))  # before the kernel inputs are built
    prep = prepare_batch(problem, variants)
    if scheduler is None:  # stated (over a minute) or refused (--max-time) before it runs
        check_runs_time(problem, prep.size, threads=workers)
    if scheduler is not None:
        metrics = _run_on_dask(prep, scheduler, max(chunk_size, 1000), progress, checkpoint)
    else:
        metrics = _run_local(prep, workers, chunk_size, progress, checkpoint)
    given = {k: np.asarray(v, dtype=float) for k, v in variants.items()}
    return BatchResult(scenario=problem.scenario, variants={**given, **prep.derived},
                       metrics=metrics, b_hat=problem.controller.b_hat,
                       params_hat=dict(problem.controller.params), problem=problem)


def load_batch_chunk(checkpoint, prep: PreparedBatch, start: int, rows: int
                     ) -> dict[str, np.ndarray] | None:
    """A saved chunk of the batch ``prep`` (:func:`smcde.runtime.chunks.load_chunk`),
    checked by :func:`~smcde.engine.variants.check_chunk`, one row run again."""
    def run_row(row: int) -> dict[str, np.ndarray]:
        return run_chunk(prep.shared, rows_of(prep.variants, row, row + 1),
                         prep.disturbance_bound)

    return load_chunk(checkpoint, start, rows, check=check_chunk, run_row=run_row)


def _chunk_on_worker(shared, variants, bound):
    """One chunk on a Dask worker: one Dask thread, one kernel thread."""
    with kernel_threads(1):
        return run_chunk(shared, variants, bound)


def _run_on_dask(prep: PreparedBatch, scheduler: object, chunk_size: int,
                 progress: Callable[[int, int], None] | None,
                 checkpoint: Checkpoint | None) -> dict[str, np.ndarray]:
    """The chunks on a Dask cluster (shared inputs scattered once); metrics in row order.

    With a checkpoint, chunks already saved are not shipped again and each gathered
    chunk is saved.
    """
    from ..runtime.cluster import map_on_dask

    starts = list(range(0, prep.size, chunk_size))
    parts = {s: load_batch_chunk(checkpoint, prep, s, min(chunk_size, prep.size - s))
             for s in starts}
    tasks = {s: (rows_of(prep.variants, s, s + chunk_size), prep.disturbance_bound)
             for s in starts if parts[s] is None}

    def done(start: int, part: dict[str, np.ndarray]) -> None:
        parts[start] = part
        if checkpoint:
            checkpoint.save(chunk_name(start), part)

    map_on_dask(_chunk_on_worker, prep.shared, tasks, scheduler, done=done)
    if progress is not None:
        for i in range(len(starts)):
            progress(min((i + 1) * chunk_size, prep.size), prep.size)
    ordered = [parts[s] for s in starts]
    return {k: np.concatenate([p[k] for p in ordered]) for k in ordered[0]}


def _run_local(prep: PreparedBatch, workers: int | None, chunk_size: int,
               progress: Callable[[int, int], None] | None,
               checkpoint: Checkpoint | None) -> dict[str, np.ndarray]:
    parts = []
    with kernel_threads(workers):
        for start in range(0, prep.size, chunk_size):
            part = load_batch_chunk(checkpoint, prep, start, min(chunk_size, prep.size - start))
            if part is None:
                part = run_chunk(prep.shared, rows_of(prep.variants, start, start + chunk_size),
                                 prep.disturbance_bound)
                if checkpoint:
                    checkpoint.save(chunk_name(start), part)
            parts.append(part)
            if progress is not None:
                progress(min(start + chunk_size, prep.size), prep.size)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
