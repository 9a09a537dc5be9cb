"""Saved chunks of a batch (Monte Carlo) checked as data before they are used.

The checkpoint (:class:`smcde.runtime.checkpoint.Checkpoint`) proves that a
chunk is this user's and unchanged; :func:`load_chunk` then checks what it holds
(every metric of :data:`~smcde.engine.variants.BATCH_METRICS`, of the right type
and shape, each within its range and consistent with the others) and runs again
one row chosen at random, which must give the saved metrics to the bit. A chunk
that fails is refused with one line (:class:`~smcde.errors.ResumeError`).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import ResumeError
from ..runtime.checkpoint import Checkpoint
from .variants import BATCH_METRICS, PreparedBatch, rows_of, run_chunk

__all__ = ["chunk_name", "load_chunk", "check_chunk", "FLAGS"]

#: The true/false metrics of a batch; the others are float64.
FLAGS = ("settled", "diverged", "success", "authority_exceeds_disturbance",
         "eta_covers_disturbance")
#: Metrics that are times, NaN where the event did not happen.
_TIMES = ("time_to_accuracy", "diverged_at")


def chunk_name(start: int) -> str:
    """Checkpoint part name of the chunk starting at row ``start``."""
    return f"chunk_{start:012d}"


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


def load_chunk(checkpoint: Checkpoint | None, prep: PreparedBatch, start: int, rows: int
               ) -> dict[str, np.ndarray] | None:
    """A saved chunk of ``rows`` rows starting at ``start``, checked; None if not saved.

    Raises
    ------
    ResumeError
        The chunk is of another size, fails :func:`check_chunk`, or a row run again
        does not give its saved metrics.
    """
    part = checkpoint.load(chunk_name(start)) if checkpoint else None
    if part is None:
        return None
    where = f"the saved chunk at row {start} in {checkpoint.directory}"
    if any(v.ndim != 1 or len(v) != rows for v in part.values()):
        raise ResumeError(f"cannot resume: {where} has another size than {rows} rows "
                          "(another chunk size?); start afresh instead of resuming")
    problem = check_chunk(part, rows)
    if problem is not None:
        raise ResumeError(f"cannot resume: {where} cannot be metrics of this run: {problem}; "
                          "delete it to compute it again")
    row = int.from_bytes(os.urandom(4), "little") % rows  # no one can tell which in advance
    again = run_chunk(prep.shared, rows_of(prep.variants, start + row, start + row + 1),
                      prep.disturbance_bound)
    differ = [k for k in BATCH_METRICS
              if not np.array_equal(again[k], part[k][row:row + 1], equal_nan=k not in FLAGS)]
    if differ:
        raise ResumeError(f"cannot resume: {where}: row {start + row} run again gives other "
                          f"{', '.join(differ)} than saved; delete it to compute it again")
    return part
