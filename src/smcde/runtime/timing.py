"""Time a run will take, predicted before it starts, and the limit it must stay under.

A long command (a Monte-Carlo study, a tuning run, a compensation study, a very
long simulation) is timed before it starts from a short calibration run of the
same compiled loop (:func:`predict_runs`, with the calibration the engine supplies:
:func:`smcde.engine.calibration.predict_problem_runs`). A prediction above
:data:`ANNOUNCE_AFTER` seconds is stated before the work starts (the command line
prints it); inside a ``with time_limit(seconds)`` block (the command line's
``--max-time``) a prediction above the limit is refused with
:class:`~smcde.errors.ScenarioError` before anything runs.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from ..errors import ScenarioError

__all__ = ["ANNOUNCE_AFTER", "TimePrediction", "time_limit", "check_time", "format_seconds",
           "predicting_inside", "nested", "predict_runs", "best_time", "CALIBRATION_SAMPLES",
           "CALIBRATION_ROWS", "PREDICT_ABOVE"]

#: Seconds above which a predicted run is announced before it starts.
ANNOUNCE_AFTER = 60.0
#: Samples of the calibration run.
CALIBRATION_SAMPLES = 20_000
#: Variants of the calibration run (per thread).
CALIBRATION_ROWS = 4
#: Kernel steps (runs x samples x substeps) below which nothing is predicted.
PREDICT_ABOVE = 20_000_000

_LIMIT: contextvars.ContextVar[tuple[float | None, Callable[[str], None] | None]] = \
    contextvars.ContextVar("smcde_time_limit", default=(None, None))
_INSIDE: contextvars.ContextVar[bool] = contextvars.ContextVar("smcde_time_inside",
                                                                default=False)


@dataclass(frozen=True)
class TimePrediction:
    """The predicted duration of a run.

    Attributes
    ----------
    seconds : float
    what : str
        How it was predicted, e.g. ``2000 runs x 200001 samples at 0.05 us per sample
        on 2 threads, from a calibration run of 4 x 20000 samples``.
    keys : tuple of str
        The scenario keys and options that shorten the run.
    """

    seconds: float
    what: str
    keys: tuple[str, ...]


def format_seconds(seconds: float) -> str:
    """``42 s``, ``3.4 min``, ``2.1 h``.

    Examples
    --------
    >>> format_seconds(42.0), format_seconds(204.0), format_seconds(7560.0)
    ('42 s', '3.4 min', '2.1 h')
    """
    if seconds < 120:
        return f"{seconds:.2g} s" if seconds < 10 else f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.2g} min"
    return f"{seconds / 3600:.2g} h"


@contextlib.contextmanager
def time_limit(seconds: float | None, announce: Callable[[str], None] | None = None
               ) -> Iterator[None]:
    """Refuse runs predicted above ``seconds`` inside the block (None: no limit), and
    hand the statement of a long predicted run to ``announce``.

    Examples
    --------
    >>> with time_limit(60.0):
    ...     check_time(TimePrediction(30.0, "a test", ("x",)))
    """
    if seconds is not None and (isinstance(seconds, bool) or not isinstance(seconds, (int, float))
                                or not math.isfinite(seconds) or seconds <= 0):
        raise ScenarioError(f"time limit (--max-time) = {seconds!r}: expected a positive "
                            "number of seconds")
    token = _LIMIT.set((None if seconds is None else float(seconds), announce))
    try:
        yield
    finally:
        _LIMIT.reset(token)


@contextlib.contextmanager
def predicting_inside() -> Iterator[None]:
    """The runs inside the block belong to a study that was predicted as a whole: they
    are not predicted again (see :func:`check_time`)."""
    token = _INSIDE.set(True)
    try:
        yield
    finally:
        _INSIDE.reset(token)


def nested() -> bool:
    """Whether a study predicted as a whole is running (then parts are not predicted)."""
    return _INSIDE.get()


def check_time(prediction: TimePrediction | None) -> None:
    """State a long predicted run, and refuse one above the time limit in force.

    Raises
    ------
    ScenarioError
        The prediction is above the limit of :func:`time_limit`.
    """
    if prediction is None:
        return
    limit, announce = _LIMIT.get()
    text = f"about {format_seconds(prediction.seconds)} ({prediction.what})"
    if limit is not None and prediction.seconds > limit:
        keys = list(prediction.keys)
        change = ", ".join(keys[:-1]) + " or " + keys[-1] if len(keys) > 1 else keys[0]
        raise ScenarioError(f"time: this run is predicted to take {text}, above the limit "
                            f"of {format_seconds(limit)} (--max-time); to make it shorter "
                            f"change {change}, or raise --max-time")
    if announce is not None and prediction.seconds > ANNOUNCE_AFTER:
        announce(f"this run is predicted to take {text}; --max-time SECONDS refuses "
                 "longer runs")


def best_time(work: Callable[[], object], repeats: int = 3) -> float:
    """Least wall time of ``repeats`` calls of ``work``, after one call that is not timed
    (it compiles and warms the caches)."""
    work()
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return best


def predict_runs(runs: int, samples: int, substeps: int,
                 calibrate: Callable[[int, int, int], float], *, threads: int,
                 keys: tuple[str, ...] = ("--samples",)) -> TimePrediction | None:
    """Predicted seconds of ``runs`` runs of ``samples`` samples (None if short).

    Runs under :data:`PREDICT_ABOVE` steps (runs x samples x substeps) are not
    predicted (they take seconds at most, and the calibration would cost more than it
    says). Otherwise ``calibrate(cut, rows, threads)`` times ``rows`` =
    :data:`CALIBRATION_ROWS` x threads variants of the first ``cut`` samples (at most
    :data:`CALIBRATION_SAMPLES`) on ``threads`` threads, and the time per
    variant-sample is scaled to the runs asked for.

    Parameters
    ----------
    runs, samples, substeps : int
        Closed-loop runs, samples per run and integration steps per sample.
    calibrate : callable
        ``calibrate(cut, rows, threads) -> seconds`` of the calibration run.
    threads : int
        Threads the runs share (at least 1; at most ``runs`` are used).
    keys : tuple of str
        What shortens the run, for the message.
    """
    if runs * samples * substeps < PREDICT_ABOVE:
        return None
    threads = min(max(1, threads), max(1, runs))
    cut = min(samples, CALIBRATION_SAMPLES)
    rows = CALIBRATION_ROWS * threads  # the threads of the real run, each with its rows
    per_sample = calibrate(cut, rows, threads) / (rows * cut)  # per variant-sample
    seconds = per_sample * runs * samples
    return TimePrediction(seconds, f"{runs} runs x {samples} samples at "
                                   f"{1e6 * per_sample:.3g} us per sample on {threads} "
                                   f"thread{'s' if threads > 1 else ''}, from a calibration "
                                   f"run of {rows} x {cut} samples now",
                          keys + ("simulation.t_final",))
