"""How long closed-loop runs of a problem take, from a short calibration run now.

:func:`predict_problem_runs` times the compiled loop on a few variants of the first
samples of the problem (the same plant, law, sensor and substeps, the same resolved
controller) and lets :func:`smcde.runtime.timing.predict_runs` scale the time to the
runs asked for on the threads in use; :func:`check_runs_time` states or refuses the
prediction (:func:`smcde.runtime.timing.check_time`).
"""

from __future__ import annotations

from functools import partial

import numpy as np

from ..model.problem import Problem
from ..model.resolution import resolve
from ..runtime.threads import current_kernel_threads, kernel_threads
from ..runtime.timing import TimePrediction, best_time, check_time, nested, predict_runs
from .variants import prepare_batch, run_chunk

__all__ = ["predict_problem_runs", "check_runs_time"]


def _calibration_problem(problem: Problem, samples: int) -> Problem:
    """The problem cut to its first ``samples`` samples (same resolved controller: the
    estimate it was resolved with, if any, is passed in again)."""
    sc = problem.scenario
    short = sc.with_values({"simulation.t_final": sc.simulation.sample_time * (samples - 1)})
    estimation = problem.controller.estimation
    return resolve(short, estimation=estimation if short.controller.b_hat == "estimate"
                   else None, keep=False)


def _calibration_seconds(problem: Problem, cut: int, rows: int, threads: int) -> float:
    """Best wall time of ``rows`` nominal variants of the first ``cut`` samples."""
    short = problem if cut == int(problem.yd.shape[0]) else _calibration_problem(problem, cut)
    prep = prepare_batch(short, {"plant.disturbance_scale": np.ones(rows)})  # nominal rows
    with kernel_threads(threads):
        return best_time(lambda: run_chunk(prep.shared, prep.variants, prep.disturbance_bound))


def predict_problem_runs(problem: Problem, runs: int, *, threads: int | None = None,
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
    return predict_runs(runs, int(problem.yd.shape[0]), int(problem.substeps),
                        partial(_calibration_seconds, problem),
                        threads=threads or current_kernel_threads(), keys=keys)


def check_runs_time(problem: Problem, runs: int, **options) -> None:
    """:func:`predict_problem_runs`, then :func:`smcde.runtime.timing.check_time`
    (nothing inside a study that was predicted as a whole)."""
    if not nested():
        check_time(predict_problem_runs(problem, runs, **options))
