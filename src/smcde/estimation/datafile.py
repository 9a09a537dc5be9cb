"""Reading logged data for estimation (``smcde estimate --data FILE``).

Accepted CSV files (comma-separated, one header line, then numbers):

* ``t, u, y`` and optionally ``x_2 .. x_n``: a logged run, fitted by output error
  (or by multiple shooting, which needs every ``x_k``); ``trajectory.csv`` written by
  ``smcde simulate`` is such a file.
* ``u, Y`` (optionally ``t``): equation-error data of Eq. 9, Y = x_n' - f.

Every problem is reported with the file, the line and the column.

The file is read as a stream of rows (the csv module): every cell is checked, only the
columns the estimation uses (t, u, y, Y, x_2..x_n, and the first value of every column) are
kept, in an array sized from the file's line count before the first row is read, so
memory is the kept numbers (8 bytes each, at most 4x the file size for a file of
one-character numbers) plus a chunk of rows; a 50 MB log once took 2.1 GB. The
duplicate-column check is linear in the header.
"""

from __future__ import annotations

import csv
import math
import operator
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import DataError
from .identification import EquationErrorData, OutputErrorData

__all__ = ["read_log", "read_columns", "check_time", "MAX_BYTES"]

#: Largest file read (bytes): larger logs should be cut or decimated first.
MAX_BYTES = 512 * 1024 * 1024

#: The columns kept whole (of the others only the first row is kept: x_k(0)).
_KEPT = ("t", "u", "y", "Y")
_CHUNK = 8192  # rows converted to the array at once (their floats are Python objects)


def read_log(path: str | Path, *, order: int) -> EquationErrorData | OutputErrorData:
    """Read a CSV log for estimation.

    Parameters
    ----------
    path : str or Path
    order : int
        Plant order n (which ``x_k`` columns may give the initial state).

    Returns
    -------
    OutputErrorData if the file has ``t, u, y``; EquationErrorData if it has ``u, Y``.

    Raises
    ------
    DataError
        Missing file or column, empty file, wrong delimiter, a non-numeric, NaN or
        infinite value, a short row, non-increasing or duplicated t, too large, not
        CSV (e.g. a field over the csv module's limit or a NUL byte).
    """
    path = Path(path)
    states = tuple(f"x_{k}" for k in range(2, order + 1))
    header, columns, first = _read_columns(path, (*_KEPT, *states))
    names = set(header)
    if {"t", "u", "y"} <= names:
        t, u, y = columns["t"], columns["u"], columns["y"]
        _check_time(path, t)
        x0 = np.zeros(order)
        x0[0] = y[0]
        assumed = []
        for k in range(2, order + 1):
            if f"x_{k}" in first:
                x0[k - 1] = first[f"x_{k}"]
            else:
                assumed.append(f"x_{k}")
        desc = f"logged output {path.name} ({len(t)} samples, output error)"
        if assumed:
            desc += f"; initial {', '.join(assumed)} not logged, taken as 0"
        logged = None if assumed else np.column_stack([y, *(columns[k] for k in states)])
        return OutputErrorData(t=t, u=u, y=y, x0=x0, assumed_zero=tuple(assumed),
                               description=desc, states=logged)
    if {"u", "Y"} <= names:
        t = columns.get("t")
        if t is not None:
            _check_time(path, t)
        else:
            t = np.arange(len(columns["u"]), dtype=float)
        return EquationErrorData(t=t, u=columns["u"], x=None, target=columns["Y"],
                                 description=f"logged equation-error data {path.name} "
                                             f"({len(t)} samples of u, Y)")
    missing = sorted({"t", "u", "y"} - names)
    shown = ", ".join(header[:20]) + (f", ... ({len(header)} columns)" if len(header) > 20
                                      else "")
    raise DataError(path, f"missing column(s) {', '.join(missing)}: expected t, u, y "
                          f"[x_2..x_n] (output error) or u, Y (equation error); found "
                          f"{shown or 'none'}", line=1)


def read_columns(path: str | Path, kept: tuple[str, ...]
                 ) -> tuple[list[str], dict[str, np.ndarray]]:
    """The header of a CSV log and its ``kept`` columns that it has, every cell checked
    as :func:`read_log` checks them (numbers, finite, one per header column, at least
    two rows); ``smcde overlay`` reads its logs so."""
    header, columns, _ = _read_columns(Path(path), tuple(kept))
    return header, columns


def check_time(path: str | Path, t: np.ndarray) -> None:
    """Refuse a time column that does not increase (DataError naming the line)."""
    _check_time(Path(path), t)


def _read_columns(path: Path, kept: tuple[str, ...]
                  ) -> tuple[list[str], dict[str, np.ndarray], dict[str, float]]:
    """The header, the ``kept`` columns and the first data row, by name."""
    if not path.is_file():
        raise DataError(path, "no such file" if not path.exists() else
                        "not a regular file (a FIFO, a device or a folder is not read: it "
                        "could block for ever)")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise DataError(path, f"file is {size / 2**20:.0f} MiB, above the limit of "
                              f"{MAX_BYTES / 2**20:.0f} MiB; decimate or cut the log first")
    with path.open(newline="", encoding="utf-8-sig", errors="replace") as handle:
        reader = csv.reader(handle)
        try:
            header = _header(path, next(reader, None))
            return header, *_rows(path, reader, header, size, kept)
        except csv.Error as exc:
            raise DataError(path, f"not a valid CSV file: {exc}", line=reader.line_num) from None


def _header(path: Path, header: list[str] | None) -> list[str]:
    if header is None or not any(h.strip() for h in header):
        raise DataError(path, "empty file: expected a header line such as t,u,y", line=1)
    header = [h.strip() for h in header]
    if len(header) == 1:
        for sep in (";", "\t", " "):
            if sep in header[0]:
                raise DataError(path, f"the header uses {sep!r} as delimiter; expected "
                                      "comma-separated columns", line=1)
    dupes = sorted(h for h, count in Counter(header).items() if count > 1)
    if dupes:
        shown = ", ".join(dupes[:10]) + (f" and {len(dupes) - 10} more" if len(dupes) > 10
                                         else "")
        raise DataError(path, f"duplicated column name(s) {shown}", line=1)
    return header


def _rows(path: Path, reader, header: list[str], size: int, kept_names: tuple[str, ...]
          ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    width = len(header)
    keep = [j for j, name in enumerate(header) if name in kept_names]
    table = np.empty((min(_lines(path), size // (2 * width) + 1), len(keep)))
    kept = operator.itemgetter(*keep) if len(keep) > 1 else \
        (lambda v: (v[keep[0]],)) if keep else (lambda v: ())
    pending: list = []
    rows, first = 0, None
    for line_no, row in enumerate(reader, start=2):
        if len(row) != width:
            if not row or all(not c.strip() for c in row):
                continue
            raise DataError(path, f"{len(row)} values, expected {width} (one per header "
                                  "column)", line=line_no)
        try:
            values = list(map(float, row))
        except ValueError:
            if all(not c.strip() for c in row):
                continue
            _bad_cell(path, header, row, line_no)
        if not math.isfinite(sum(values)):  # a finite sum means every value is finite
            _bad_cell(path, header, row, line_no)
        if first is None:
            first = dict(zip(header, values))
        pending.append(kept(values))
        if len(pending) == _CHUNK:
            table, rows, pending = _store(table, rows, pending), rows + _CHUNK, []
    if pending:
        table, rows = _store(table, rows, pending), rows + len(pending)
    if rows < 2:
        raise DataError(path, f"{rows} data row(s): expected at least 2")
    table.resize((rows, len(keep)), refcheck=False)  # in place: no second copy
    return {header[j]: table[:, i] for i, j in enumerate(keep)}, first


def _lines(path: Path) -> int:
    """Line breaks + 1: at least the number of rows (one pass over the bytes, no decoding)."""
    newlines = returns = 0
    with path.open("rb") as handle:
        while block := handle.read(1 << 16):
            newlines += block.count(b"\n")
            returns += block.count(b"\r")
    return max(newlines, returns) + 1


def _store(table: np.ndarray, rows: int, pending: list) -> np.ndarray:
    """Write ``pending`` rows at ``rows``; grow the table if the line count fell short (a
    file mixing CR and LF line breaks)."""
    if rows + len(pending) > len(table):
        table.resize((2 * (rows + len(pending)), table.shape[1]), refcheck=False)
    table[rows:rows + len(pending)] = pending
    return table


def _bad_cell(path: Path, header: list[str], row: list[str], line_no: int) -> None:
    """Raise for the first cell of ``row`` that is not a finite number (if any)."""
    for name, cell in zip(header, row):
        try:
            v = float(cell)
        except ValueError:
            raise DataError(path, f"{cell.strip()!r} is not a number", line=line_no,
                            column=name) from None
        if not math.isfinite(v):
            raise DataError(path, f"{cell.strip()} is not finite", line=line_no, column=name)


def _check_time(path: Path, t: np.ndarray) -> None:
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        kind = "duplicated" if steps[i] == 0 else "decreasing"
        raise DataError(path, f"t is {kind}: {t[i + 1]:g} after {t[i]:g}; t must increase",
                        line=i + 3, column="t")
