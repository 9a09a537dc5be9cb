"""Batch variants: validated columns, the kernel's per-variant inputs, one chunk's run.

A batch is B variants of one resolved problem: dotted keys of :data:`VARIABLE_KEYS`
mapped to B values each ((B, n) rows for vector keys). :func:`prepare_batch` checks
them with the scenario's own rules (:data:`smcde.scenario.rules.RULES`, vectorised)
and builds the kernel inputs; :func:`run_chunk` runs rows of them and returns
their metrics. Both the local runner and the Dask runner call :func:`run_chunk`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..control.observers.registry import owner_of_gain
from ..errors import ScenarioError
from ..model.plant import authority
from ..model.problem import Problem
from ..runtime.arguments import real_array
from ..runtime.threads import current_kernel_threads
from ..scenario.codes import OBSERVER_GAINS
from ..scenario.rules import RULES, follows_u_max, suggest_then
from ..scenario.value_checks import PLAUSIBLE_FACTOR
from .inputs import CHANNEL_KEYS, VECTOR_KEYS, shared_inputs, variant_inputs
from .kernel import ACCUMULATORS, Shared, Variants, run_batch
from .parameters import check_parameter_columns, derived_gains, parameter_keys
from .summary import summarize

__all__ = ["VARIABLE_KEYS", "BATCH_METRICS", "PreparedBatch", "prepare_batch", "run_chunk",
           "batch_keys", "check_observer_keys", "rows_of", "check_chunk", "FLAGS"]

#: Keys a batch can vary; vector keys take (B, n) arrays.
VARIABLE_KEYS = ("plant.b", "controller.b_hat", "plant.u_max", "plant.u_min", "controller.eta",
                 "controller.k", "controller.c", "controller.m", "controller.boundary_layer",
                 "plant.disturbance_scale", "plant.x0", "controller.k1", "controller.k2",
                 "controller.antiwindup_gain", "controller.deadzone", "controller.aux_gain",
                 "controller.aux_threshold", *(f"controller.{g}" for g in OBSERVER_GAINS),
                 *CHANNEL_KEYS)

def batch_keys(problem: Problem) -> tuple[str, ...]:
    """Every key a batch of ``problem`` can vary: :data:`VARIABLE_KEYS` and its model
    parameters (``plant.params.NAME``, ``controller.params.NAME``)."""
    return VARIABLE_KEYS + parameter_keys(problem)


#: Metric names of a batch result (the scalar ``metrics.json`` keys, and more).
BATCH_METRICS = ("rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
                 "max_abs_tracking_error_second_half", "time_to_accuracy", "settled",
                 "saturated_fraction", "control_total_variation", "max_abs_lambda_1",
                 "integral_squared_error", "diverged", "diverged_at", "success",
                 "authority_exceeds_disturbance", "eta_covers_disturbance")


@dataclass(frozen=True)
class PreparedBatch:
    """Everything a batch needs to run, built by :func:`prepare_batch`.

    Attributes
    ----------
    problem : Problem
        The nominal problem.
    shared : Shared
        Kernel inputs every variant shares.
    variants : Variants
        Kernel inputs per variant (leading axis B).
    disturbance_bound : float
        The nominal D (scaled per variant by ``plant.disturbance_scale``).
    derived : dict of str to ndarray
        Columns derived from the given ones (``plant.u_min`` of a symmetric actuator
        whose ``plant.u_max`` varies; ``plant.b`` and ``controller.b_hat`` that follow
        parameter columns through the expression of ``plant.b``).
    """

    problem: Problem = field(repr=False)
    shared: Shared = field(repr=False)
    variants: Variants = field(repr=False)
    disturbance_bound: float
    derived: dict[str, np.ndarray]

    @property
    def size(self) -> int:
        """B."""
        return len(self.variants.b)


def _column(key: str, values: ArrayLike, size: int | None, n: int, m: int) -> np.ndarray:
    arr = real_array(f"variants[{key!r}]", values)  # complex or bool refused, not cast
    if key in CHANNEL_KEYS:  # one number for every channel, or one per channel
        if arr.ndim == 1:
            arr = np.repeat(arr[:, None], m, axis=1)
        elif arr.ndim != 2 or arr.shape[1] != m:
            raise ScenarioError(f"variants[{key!r}]: shape {arr.shape}, expected (B,) or "
                                f"(B, {m}) (one value per measured channel)")
    vector = key in VECTOR_KEYS
    if key not in CHANNEL_KEYS and (arr.ndim != (2 if vector else 1) or
                                    (vector and arr.shape[1] != n)):
        shape = f"(B, {n})" if vector else "(B,)"
        raise ScenarioError(f"variants[{key!r}]: shape {arr.shape}, expected {shape}")
    if size is not None and arr.shape[0] != size:
        raise ScenarioError(f"variants[{key!r}]: {arr.shape[0]} rows, expected {size} like "
                            "the other keys")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1))
        raise ScenarioError(f"variants[{key!r}]: non-finite values at rows {bad[:5].tolist()}")
    if arr.shape[0] == 0:
        raise ScenarioError(f"variants[{key!r}]: no rows; give at least one variant")
    if key not in RULES:  # a model parameter: any finite number
        return arr
    ok, _, expected = RULES[key]
    bad = np.flatnonzero(~ok(arr))
    if bad.size:
        raise ScenarioError(f"variants[{key!r}]: rows {bad[:5].tolist()} (e.g. "
                            f"{arr[bad[0]].tolist()}) are invalid: expected {expected}")
    return arr


def prepare_batch(problem: Problem, variants: Mapping[str, ArrayLike],
                  streams: np.ndarray | None = None) -> PreparedBatch:
    """Validate variants and build every per-variant kernel input.

    ``streams`` (B,) are the rows' noise stream indices (validated by the caller,
    :func:`smcde.engine.batch.run_variants`); default ``sensor.stream + i`` for row i.

    Raises
    ------
    ScenarioError
        Unknown key, wrong shape, rows that disagree, or an invalid value (the
        message names the key, the first bad rows and the expectation).
    """
    if not variants:
        raise ScenarioError("variants: give at least one key, e.g. {'plant.b': [20.0, 23.0]}")
    cols: dict[str, np.ndarray] = {}
    size = None
    known = batch_keys(problem)
    for key, values in variants.items():
        if key not in known:
            raise ScenarioError(f"variants[{key!r}]: not a batch key"
                                + suggest_then(key, known, "batch keys: " + ", ".join(known)))
        cols[key] = _column(key, values, size, problem.order,
                            len(problem.scenario.sensor.measured))
        size = len(cols[key])
    check_parameter_columns(problem, cols)
    check_observer_keys(problem, cols)
    check_sensor_columns(problem, cols)
    plant = problem.plant
    derived = {}
    if "plant.u_max" in cols and "plant.u_min" not in cols and \
            follows_u_max(plant.u_min, plant.u_max):
        derived["plant.u_min"] = -cols["plant.u_max"]  # a symmetric actuator stays symmetric
    derived.update(derived_gains(problem, cols, size))  # b = kt / (Rm Jr) follows Jr
    _check_limits(plant, {**cols, **derived})
    if streams is not None and len(streams) != size:
        raise ScenarioError(f"streams: {len(streams)} stream indices, expected {size}, one "
                            "per variant")
    inputs = variant_inputs(problem, {**cols, **derived}, size, streams)
    shared = shared_inputs(problem)
    if shared.sensor_model is None and any(np.any(cols[k] != 0) for k in CHANNEL_KEYS
                                           if k in cols):
        # the nominal sensor is exact, these not: the model runs, without outliers
        shared = shared._replace(sensor_model=(0.0, 0.0))
    return PreparedBatch(problem=problem, shared=shared, variants=inputs,
                         disturbance_bound=problem.disturbance_bound, derived=derived)


def check_sensor_columns(problem: Problem, cols: Mapping[str, np.ndarray]) -> None:
    """Refuse rows whose sensor error or EKF measurement noise is above
    :data:`~smcde.scenario.value_checks.PLAUSIBLE_FACTOR` times the scale of the signal
    (the rule a scenario's own values follow, :func:`~smcde.scenario.value_checks.
    check_sensor_scales`, here on the run's whole grid and each row's x0)."""
    keys = [k for k in (*CHANNEL_KEYS, "controller.observer_measurement_noise") if k in cols]
    if not keys:
        return
    measured = np.asarray(problem.scenario.sensor.measured) - 1
    x0 = np.atleast_2d(cols.get("plant.x0", np.asarray(problem.scenario.plant.x0)))
    with np.errstate(invalid="ignore"):
        reach = np.max(np.abs(problem.yd[:, measured]), axis=0)
    scale = np.maximum(np.maximum(reach, np.abs(x0[:, measured])),
                       problem.scenario.reference.mu)  # (rows or 1, m)
    bound = PLAUSIBLE_FACTOR * scale
    for key in keys:
        arr = np.abs(cols[key])
        limit = bound if arr.ndim == 2 else np.max(bound, axis=1)  # one value: the widest
        over = arr > limit
        bad = np.flatnonzero(over.any(axis=1) if over.ndim == 2 else over)
        if bad.size:
            row = bad[0]
            shown = np.round(limit[min(row, len(limit) - 1)], 6).tolist()
            raise ScenarioError(
                f"variants[{key!r}]: rows {bad[:5].tolist()} (e.g. {cols[key][row].tolist()}) "
                f"are invalid: expected at most {PLAUSIBLE_FACTOR:g} x the scale of the "
                f"measured signal, i.e. <= {shown} (the largest of max |y_d^(i-1)| on the "
                "run's grid, |x0_i| and reference.mu for each measured x_i); a larger value "
                "buries the signal")


def _check_limits(plant, cols: dict[str, np.ndarray]) -> None:
    """Refuse rows whose actuator interval is empty (u_min >= u_max), naming them."""
    if "plant.u_max" not in cols and "plant.u_min" not in cols:
        return
    u_min = cols.get("plant.u_min", plant.u_min)
    u_max = cols.get("plant.u_max", plant.u_max)
    bad = np.flatnonzero(~(np.asarray(u_min) < np.asarray(u_max)))
    if bad.size:
        i = int(bad[0])
        hi = float(u_max if np.ndim(u_max) == 0 else u_max[i])
        lo = float(u_min if np.ndim(u_min) == 0 else u_min[i])
        key = "plant.u_max" if "plant.u_max" in cols else "plant.u_min"
        raise ScenarioError(f"variants[{key!r}]: plant.u_min >= plant.u_max at rows "
                            f"{bad[:5].tolist()} (row {i}: u_min = {lo:g}, u_max = {hi:g}); "
                            "expected u_min < u_max in every row")


def check_observer_keys(problem: Problem, keys: Iterable[str], where: str = "variants"
                        ) -> None:
    """Refuse an observer gain among ``keys`` that the problem's observer does not use
    (varying it would change nothing); ``where`` names the keys' place in the message."""
    kind = problem.observer.kind
    keys = set(keys)
    for name in OBSERVER_GAINS:
        user = owner_of_gain(name)
        if f"controller.{name}" in keys and problem.observer.code != user.code:
            place = f"variants['controller.{name}']" if where == "variants" \
                else f"{where}.{name}"
            raise ScenarioError(f"{place}: the controller's observer is "
                                f"{kind!r}, which does not use {name} (a gain of "
                                f"controller.observer = {user.key!r}); vary that observer's "
                                "gains, or choose it")


def run_chunk(shared: Shared, variants: Variants, disturbance_bound: float
              ) -> dict[str, np.ndarray]:
    """Run every row of ``variants``; their metrics (:data:`BATCH_METRICS`)."""
    rows, n = variants.x0.shape
    acc = np.empty((rows, len(ACCUMULATORS)))
    final = np.empty((rows, n))
    status = np.empty(rows, dtype=np.int64)
    run_batch(shared, variants, acc, final, status, threads=current_kernel_threads())
    out = summarize(acc, status, shared.ts, shared.mu)
    scaled = disturbance_bound * np.abs(variants.d_scale)
    out["authority_exceeds_disturbance"] = authority(variants.b, variants.u_min,
                                                     variants.u_max) > scaled
    out["eta_covers_disturbance"] = variants.eta >= scaled
    return {k: out[k] for k in BATCH_METRICS}


def rows_of(variants: Variants, start: int, stop: int) -> Variants:
    """Rows ``start:stop`` of every per-variant array, contiguous."""
    return Variants(*(np.ascontiguousarray(a[start:stop]) for a in variants))


#: The true/false metrics of a batch; the others are float64.
FLAGS = ("settled", "diverged", "success", "authority_exceeds_disturbance",
         "eta_covers_disturbance")
#: Metrics that are times, NaN where the event did not happen.
_TIMES = ("time_to_accuracy", "diverged_at")


def check_chunk(part: dict[str, np.ndarray], rows: int) -> str | None:
    """What is wrong with a chunk of ``rows`` rows of batch metrics, or None.

    Examples
    --------
    >>> check_chunk({"settled": np.ones(2, bool)}, 2)[:29]
    'it lacks rms_tracking_error, '
    """
    missing = [k for k in BATCH_METRICS if k not in part]
    extra = sorted(set(part) - set(BATCH_METRICS))
    if missing or extra:
        return (f"it lacks {', '.join(missing)}" if missing else
                f"it holds {', '.join(extra)}, which is no batch metric")
    for key in BATCH_METRICS:
        value = part[key]
        dtype = np.dtype(bool) if key in FLAGS else np.dtype(np.float64)
        if value.shape != (rows,) or value.dtype != dtype:
            return f"{key} has shape {value.shape} and type {value.dtype}, expected " \
                   f"({rows},) and {dtype}"
    diverged, settled = part["diverged"], part["settled"]
    for key in BATCH_METRICS:
        if key in FLAGS or key in _TIMES:
            continue
        value = part[key]
        bad = (value < 0) | (~diverged & ~np.isfinite(value))  # NaN < 0 is False
        if key == "saturated_fraction":
            bad = ~((value >= 0) & (value <= 1))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            return f"{key} = {float(value[row])!r} in row {row}, outside its range"
    tta, at = part["time_to_accuracy"], part["diverged_at"]
    checks = (
        (settled & diverged, "settled and diverged at once"),
        (part["success"] & diverged, "a success that diverged"),
        (settled != np.isfinite(tta),
         "time_to_accuracy and settled in disagreement (a time is finite exactly where settled)"),
        (np.isfinite(tta) & (tta < 0), "a negative time_to_accuracy"),
        (diverged != np.isfinite(at),
         "diverged_at and diverged in disagreement (a time is finite exactly where diverged)"),
        (np.isfinite(at) & (at < 0), "a negative diverged_at"),
    )
    for bad, what in checks:
        if bad.any():
            return f"row {int(np.flatnonzero(bad)[0])} has {what}"
    return None
