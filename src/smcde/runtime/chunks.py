"""Saved chunks of a batch (Monte Carlo) checked as data before they are used.

The checkpoint (:class:`smcde.runtime.checkpoint.Checkpoint`) proves that a
chunk is this user's and unchanged; :func:`load_chunk` then checks what it holds
with the check its batch gives (for the engine's batches
:func:`smcde.engine.variants.check_chunk`: every batch metric, of the right type and
shape, each within its range and consistent with the others) and runs again one row
chosen at random, which must give the saved values to the bit. A chunk that fails is
refused with one line (:class:`~smcde.errors.ResumeError`).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from ..errors import ResumeError
from .checkpoint import Checkpoint

__all__ = ["chunk_name", "load_chunk"]

def chunk_name(start: int) -> str:
    """Checkpoint part name of the chunk starting at row ``start``."""
    return f"chunk_{start:012d}"


def load_chunk(checkpoint: Checkpoint | None, start: int, rows: int, *,
               check: Callable[[dict[str, np.ndarray], int], str | None],
               run_row: Callable[[int], dict[str, np.ndarray]]) -> dict[str, np.ndarray] | None:
    """A saved chunk of ``rows`` rows starting at ``start``, checked; None if not saved.

    Parameters
    ----------
    checkpoint : Checkpoint or None
    start, rows : int
        The chunk's first row in its batch, and its rows.
    check : callable
        ``check(part, rows)``: what is wrong with the chunk's arrays, or None.
    run_row : callable
        ``run_row(i)``: the arrays of row ``i`` of the batch run again, each of length 1.

    Raises
    ------
    ResumeError
        The chunk is of another size, fails ``check``, or a row run again does not give
        its saved values.
    """
    part = checkpoint.load(chunk_name(start)) if checkpoint else None
    if part is None:
        return None
    where = f"the saved chunk at row {start} in {checkpoint.directory}"
    if any(v.ndim != 1 or len(v) != rows for v in part.values()):
        raise ResumeError(f"cannot resume: {where} has another size than {rows} rows "
                          "(another chunk size?); start afresh instead of resuming")
    problem = check(part, rows)
    if problem is not None:
        raise ResumeError(f"cannot resume: {where} cannot be metrics of this run: {problem}; "
                          "delete it to compute it again")
    row = int.from_bytes(os.urandom(4), "little") % rows  # no one can tell which in advance
    again = run_row(start + row)
    differ = [k for k in again  # NaN equals NaN for the floats (a time that did not happen)
              if not np.array_equal(again[k], part[k][row:row + 1],
                                    equal_nan=part[k].dtype.kind == "f")]
    if differ:
        raise ResumeError(f"cannot resume: {where}: row {start + row} run again gives other "
                          f"{', '.join(differ)} than saved; delete it to compute it again")
    return part
