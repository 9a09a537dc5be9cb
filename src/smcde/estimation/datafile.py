"""Reading logged data for estimation (``smcde estimate --data FILE``).

Accepted CSV files (comma-separated, one header line, then numbers):

* ``t, u, y`` and optionally ``x_2 .. x_n``: a logged run, fitted by output error;
  ``trajectory.csv`` written by ``smcde simulate`` is such a file.
* ``u, Y`` (optionally ``t``): equation-error data of Eq. 9, Y = x_n' - f.

Every problem is reported with the file, the line and the column.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..errors import DataError
from .identification import EquationErrorData, OutputErrorData

__all__ = ["read_log", "MAX_BYTES"]

#: Largest file read (bytes): larger logs should be cut or decimated first.
MAX_BYTES = 512 * 1024 * 1024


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
        infinite value, a short row, non-increasing or duplicated t, too large.
    """
    path = Path(path)
    columns = _read_columns(path)
    names = set(columns)
    if {"t", "u", "y"} <= names:
        t, u, y = columns["t"], columns["u"], columns["y"]
        _check_time(path, t)
        x0 = np.zeros(order)
        x0[0] = y[0]
        assumed = []
        for k in range(2, order + 1):
            if f"x_{k}" in columns:
                x0[k - 1] = columns[f"x_{k}"][0]
            else:
                assumed.append(f"x_{k}")
        desc = f"logged output {path.name} ({len(t)} samples, output error)"
        if assumed:
            desc += f"; initial {', '.join(assumed)} not logged, taken as 0"
        return OutputErrorData(t=t, u=u, y=y, x0=x0, assumed_zero=tuple(assumed),
                               description=desc)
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
    raise DataError(path, f"missing column(s) {', '.join(missing)}: expected t, u, y "
                          f"[x_2..x_n] (output error) or u, Y (equation error); found "
                          f"{', '.join(columns) or 'none'}", line=1)


def _read_columns(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise DataError(path, "no such file")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise DataError(path, f"file is {size / 2**20:.0f} MiB, above the limit of "
                              f"{MAX_BYTES / 2**20:.0f} MiB; decimate or cut the log first")
    with path.open(newline="", encoding="utf-8-sig", errors="replace") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or not any(h.strip() for h in header):
            raise DataError(path, "empty file: expected a header line such as t,u,y", line=1)
        header = [h.strip() for h in header]
        if len(header) == 1:
            for sep in (";", "\t", " "):
                if sep in header[0]:
                    raise DataError(path, f"the header uses {sep!r} as delimiter; expected "
                                          "comma-separated columns", line=1)
        dupes = {h for h in header if header.count(h) > 1}
        if dupes:
            raise DataError(path, f"duplicated column name(s) {', '.join(sorted(dupes))}",
                            line=1)
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise DataError(path, f"{len(row)} values, expected {len(header)} (one per "
                                      "header column)", line=line_no)
            values = []
            for name, cell in zip(header, row):
                try:
                    v = float(cell)
                except ValueError:
                    raise DataError(path, f"{cell.strip()!r} is not a number",
                                    line=line_no, column=name) from None
                if not math.isfinite(v):
                    raise DataError(path, f"{cell.strip()} is not finite", line=line_no,
                                    column=name)
                values.append(v)
            rows.append(values)
    if len(rows) < 2:
        raise DataError(path, f"{len(rows)} data row(s): expected at least 2")
    table = np.array(rows, dtype=float)
    return {name: table[:, j] for j, name in enumerate(header)}


def _check_time(path: Path, t: np.ndarray) -> None:
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        kind = "duplicated" if steps[i] == 0 else "decreasing"
        raise DataError(path, f"t is {kind}: {t[i + 1]:g} after {t[i]:g}; t must increase",
                        line=i + 3, column="t")
