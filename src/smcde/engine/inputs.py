"""The kernel's inputs, built in one place from a resolved :class:`~smcde.model.Problem`.

:func:`shared_inputs` makes the ``Shared`` tuple of :mod:`smcde.engine.kernel`
(signals on the grid, the stack program of f, sampling): once per problem, kept for
as long as the problem lives, so repeated runs of one problem (a batch, a tuning
loop, a benchmark) compile f once. :func:`variant_inputs` makes the ``Variants``
tuple: the nominal values of the problem, with any batch column replacing its key.
A single run is a batch of one (:func:`loop_inputs`).

The zero-order-hold step of Eq. 11 (``phi_m``, ``gamma``, one matrix exponential per
distinct row of m) is kept per row (:func:`discretize_rows`), so a tuning loop that
varies other gains does not recompute it, and SciPy's ``expm`` runs with one BLAS
thread: its LU solve otherwise hands 3 x 3 systems to OpenBLAS's worker thread,
which then spins beside the compiled loop's threads (measured: 44-52 ms of overhead
per 50-row batch on a busy 2-core machine, 2.4 ms with one thread; the results are
the same bits, tested).
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from ..control.auxiliary import discretize
from ..control.sensor import noise_keys, sensor_model, stream_keys
from ..model.controller_inputs import (
    controller_columns,
    controller_config,
    controller_scratch_size,
    controller_state_size,
    nominal_values,
    sample_input,
    uses_lambda,
)
from ..model.problem import Problem
from ..runtime.threads import one_blas_thread
from .actuator import actuator_constants
from .kernel import Shared, Variants

__all__ = ["shared_inputs", "variant_inputs", "loop_inputs", "VECTOR_KEYS", "CHANNEL_KEYS",
           "discretize_rows"]

#: Batch keys whose values are rows of n numbers.
VECTOR_KEYS = ("controller.c", "controller.m", "plant.x0")
#: Batch keys with one value per measured channel: rows of m numbers, or one number per
#: variant for every channel.
CHANNEL_KEYS = ("sensor.noise_std", "sensor.quantization", "sensor.bias")

_SHARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SINGLE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def shared_inputs(problem: Problem) -> Shared:
    """The inputs every variant of ``problem`` shares (computed once per problem)."""
    shared = _SHARED.get(problem)
    if shared is None:
        sc = problem.scenario
        config = controller_config(problem)  # the plant runs the same program of f
        sensor = sc.sensor
        shared = Shared(yd=problem.yd, reference_input=sample_input(problem),
                        d_fine=problem.d_fine, substeps=problem.substeps,
                        limit=float(sc.simulation.state_limit), mu=float(sc.reference.mu),
                        sensor_delay=int(sensor.delay),
                        sensor_model=sensor_model(sensor),
                        actuator=actuator_constants(
                            sc.actuator.time_constant, sc.actuator.rate_limit,
                            sc.actuator.dead_zone, problem.sample_time / problem.substeps),
                        z_size=controller_state_size(problem),
                        scratch_size=controller_scratch_size(problem),
                        **config._asdict())
        _SHARED[problem] = shared
    return shared


def _parameters(problem: Problem, columns: Mapping[str, np.ndarray], size: int,
                prefix: str, nominal: np.ndarray) -> np.ndarray:
    """(size, P) parameter vectors: the nominal ones with any ``prefix + name`` column."""
    out = np.array(np.broadcast_to(nominal, (size, len(nominal))), dtype=float, order="C")
    for j, name in enumerate(problem.plant.parameters):
        if prefix + name in columns:
            out[:, j] = columns[prefix + name]
    return out


def variant_inputs(problem: Problem, columns: Mapping[str, np.ndarray], size: int,
                   streams: np.ndarray | None = None) -> Variants:
    """The ``Variants`` tuple of ``size`` rows: ``columns`` where given, else nominal.

    ``columns`` must already be validated (see :func:`smcde.engine.batch.prepare_batch`).
    ``streams`` (size,) are the rows' noise stream indices; default ``sensor.stream + i``
    for row i (every row its own noise).
    """
    sensor = problem.scenario.sensor
    keys = noise_keys(sensor.seed, size, sensor.stream) if streams is None else \
        stream_keys(sensor.seed, streams)
    nominal = nominal_values(problem)

    def get(key: str) -> np.ndarray:
        value = columns[key] if key in columns else nominal[key]
        return np.array(np.broadcast_to(value, (size, *np.shape(nominal[key]))), dtype=float,
                        order="C")

    tables = discretize_rows(get("controller.m"), problem.sample_time,
                             active=uses_lambda(problem))
    p_hat = _parameters(problem, columns, size, "controller.params.", problem.p_hat)
    return Variants(
        x0=get("plant.x0"), b=get("plant.b"), d_scale=get("plant.disturbance_scale"),
        p_true=_parameters(problem, columns, size, "plant.params.", problem.p_true),
        noise_std=get("sensor.noise_std"), quantization=get("sensor.quantization"),
        bias=get("sensor.bias"), noise_key=keys,
        **controller_columns(problem, get, tables, p_hat, given=columns))


#: Discretised rows of m kept (LRU), per (sample time, active, row).
_ZOH_CACHE_SIZE = 16384
_ZOH: OrderedDict = OrderedDict()


def discretize_rows(m: np.ndarray, sample_time: float, *, active: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`smcde.control.auxiliary.discretize` of the rows of m (B, n), each row kept.

    Every row's result depends on that row only, so rows computed in an earlier call
    are reused as they are; the rest go through ``discretize`` in one call, with one
    BLAS thread (:func:`smcde.runtime.threads.one_blas_thread`). Same values, bit for bit.
    """
    m = np.ascontiguousarray(np.atleast_2d(np.asarray(m, dtype=float)))
    unique, inverse = np.unique(m, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    keys = [(float(sample_time), bool(active), row.tobytes()) for row in unique]
    missing = [i for i, key in enumerate(keys) if key not in _ZOH]
    if missing:
        with one_blas_thread():
            rows, phi, gamma = discretize(unique[missing], sample_time, active=active)
        for j, i in enumerate(missing):
            _ZOH[keys[i]] = (rows[j].copy(), phi[j].copy(), gamma[j].copy())
    parts = []
    for key in keys:
        _ZOH.move_to_end(key)
        parts.append(_ZOH[key])
    while len(_ZOH) > _ZOH_CACHE_SIZE:
        _ZOH.popitem(last=False)
    rows, phi, gamma = (np.stack([p[q] for p in parts]) for q in range(3))
    return (np.ascontiguousarray(rows[inverse]), np.ascontiguousarray(phi[inverse]),
            np.ascontiguousarray(gamma[inverse]))


def loop_inputs(problem: Problem) -> tuple[Shared, Variants]:
    """The inputs of one run of ``problem`` (a batch of one), kept with the problem."""
    single = _SINGLE.get(problem)
    if single is None:  # the kernel only reads them, so one copy serves every run
        single = _SINGLE[problem] = variant_inputs(problem, {}, 1)
    return shared_inputs(problem), single
