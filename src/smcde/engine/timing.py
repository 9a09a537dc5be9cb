"""Predicting how long closed-loop runs take, from a short calibration run now.

:func:`predict_runs` times the compiled loop on a few variants of the first
:data:`CALIBRATION_SAMPLES` samples of the problem (the same plant, law, sensor and
substeps), and scales the time per variant-sample to the runs asked for on the
threads in use. Runs under :data:`PREDICT_ABOVE` kernel steps are not predicted
(they take seconds at most, and the calibration would cost more than it says).
"""

from __future__ import annotations

import time

import numpy as np

from ..model.problem import Problem, build_problem
from ..runtime.threads import current_kernel_threads, kernel_threads
from ..runtime.timing import TimePrediction, check_time, nested

__all__ = ["CALIBRATION_SAMPLES", "CALIBRATION_ROWS", "PREDICT_ABOVE", "predict_runs",
           "check_runs_time"]

#: Samples of the calibration run.
CALIBRATION_SAMPLES = 20_000
#: Variants of the calibration run.
CALIBRATION_ROWS = 4
#: Kernel steps (runs x samples x substeps) below which nothing is predicted.
PREDICT_ABOVE = 20_000_000


def _calibration_problem(problem: Problem, samples: int) -> Problem:
    """The problem cut to its first ``samples`` samples (same resolved controller)."""
    sc = problem.scenario
    short = sc.with_values({"simulation.t_final": sc.simulation.sample_time * (samples - 1)})
    c = problem.controller
    if c.estimation is None or short.controller.b_hat != "estimate":
        return build_problem(short)  # a resolved scenario holds the estimated values
    values = dict(c.estimation.x)
    b_hat = values.pop("b")
    return build_problem(short, b_hat=b_hat, params_hat=values, estimation=c.estimation)


def predict_runs(problem: Problem, runs: int, *, threads: int | None = None,
                 keys: tuple[str, ...] = ("--samples",)) -> TimePrediction | None:
    """Predicted seconds of ``runs`` closed-loop runs of ``problem`` (None if short).

    Parameters
    ----------
    problem : Problem
    runs : int
        Closed-loop runs (variants, candidates x plants x generations, ...).
    threads : int, optional
        Threads the runs share (default: the kernel's thread count in force).
    keys : tuple of str
        What shortens the run, for the message.
    """
    samples, substeps = int(problem.yd.shape[0]), int(problem.substeps)
    if runs * samples * substeps < PREDICT_ABOVE:
        return None
    from .variants import prepare_batch, run_chunk  # variants -> metrics -> simulate -> here
    threads = min(max(1, threads or current_kernel_threads()), max(1, runs))
    cut = min(samples, CALIBRATION_SAMPLES)
    short = problem if cut == samples else _calibration_problem(problem, cut)
    rows = CALIBRATION_ROWS * threads  # the threads of the real run, each with its rows
    prep = prepare_batch(short, {"plant.disturbance_scale": np.ones(rows)})  # nominal rows
    best = np.inf
    with kernel_threads(threads):
        run_chunk(prep.shared, prep.variants, prep.disturbance_bound)  # compiled, warm
        for _ in range(3):
            start = time.perf_counter()
            run_chunk(prep.shared, prep.variants, prep.disturbance_bound)
            best = min(best, time.perf_counter() - start)
    per_sample = best / (rows * cut)  # wall time per variant-sample with these threads
    seconds = per_sample * runs * samples
    return TimePrediction(seconds, f"{runs} runs x {samples} samples at "
                                   f"{1e6 * per_sample:.3g} us per sample on {threads} "
                                   f"thread{'s' if threads > 1 else ''}, from a calibration "
                                   f"run of {rows} x {cut} samples now",
                          keys + ("simulation.t_final",))


def check_runs_time(problem: Problem, runs: int, **options) -> None:
    """:func:`predict_runs`, then :func:`smcde.runtime.timing.check_time` (nothing inside a
    study that was predicted as a whole)."""
    if not nested():
        check_time(predict_runs(problem, runs, **options))
