"""CSV logs for estimation: accepted forms and clear errors."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from smcde.errors import DataError
from smcde.estimation.datafile import read_log
from smcde.estimation.identification import EquationErrorData, OutputErrorData


def write(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_output_error_form_with_initial_state(tmp_path):
    data = read_log(write(tmp_path, "t,u,y,x_2\n0,0.1,0.5,0.2\n0.1,0.2,0.6,0.3\n"), order=2)
    assert isinstance(data, OutputErrorData)
    assert list(data.x0) == [0.5, 0.2] and data.assumed_zero == ()


def test_equation_error_form(tmp_path):
    data = read_log(write(tmp_path, "u,Y\n0.1,2.3\n0.2,4.6\n"), order=2)
    assert isinstance(data, EquationErrorData) and data.x is None


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty file"),
        ("t,u\n0,1\n1,2\n", r"line 1: missing column\(s\) y"),
        ("t;u;y\n0;1;2\n", "uses ';' as delimiter"),
        ("t,u,y\n0,1,2\n1,nan,2\n", "line 3, column 'u': nan is not finite"),
        ("t,u,y\n0,1,2\n1,inf,2\n", "line 3, column 'u': inf is not finite"),
        ("t,u,y\n0,1,2\n1,abc,2\n", "line 3, column 'u': 'abc' is not a number"),
        ("t,u,y\n0,1,2\n0,1,2\n", "line 3, column 't': t is duplicated"),
        ("t,u,y\n1,1,2\n0,1,2\n", "line 3, column 't': t is decreasing"),
        ("t,u,y\n0,1,2\n1,2\n", "line 3: 2 values, expected 3"),
        ("t,u,y\n0,1,2\n", "1 data row"),
        ("t,u,u\n0,1,2\n1,1,2\n", "duplicated column name"),
    ],
    ids=["empty", "missing", "delimiter", "nan", "inf", "text", "duplicate-t",
         "decreasing-t", "short-row", "one-row", "dup-column"],
)
def test_bad_files_name_file_line_and_column(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(DataError, match=match) as info:
        read_log(path, order=2)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        read_log(tmp_path / "nope.csv", order=2)


def test_simulate_trajectory_csv_is_a_valid_log(tmp_path):
    import smcde

    from ..conftest import short

    r = smcde.simulate(short("liu-motor", 0.2))
    r.to_csv(tmp_path / "trajectory.csv")
    data = read_log(tmp_path / "trajectory.csv", order=2)
    assert isinstance(data, OutputErrorData)
    assert data.y.shape == (201,) and data.assumed_zero == ()


def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes("\ufefft,u,y\n0,1,2\n1,1,3\n".encode())
    assert isinstance(read_log(path, order=2), OutputErrorData)


# Streaming and bounded reading (issue 13 point 5): csv errors named, a linear duplicate
# check, memory within a few times the file size, chunk boundaries and line endings.

def test_field_over_the_csv_limit_is_a_data_error(tmp_path):
    path = write(tmp_path, "t,u,y\n0,1,2\n1," + "1" * 200_000 + ",2\n")
    with pytest.raises(DataError, match=r"line 3: not a valid CSV file: field larger than "
                                        r"field limit"):
        read_log(path, order=2)


def test_nul_byte_is_a_data_error(tmp_path):
    path = tmp_path / "nul.csv"
    path.write_bytes(b"t,u,y\n0,1,2\n1,\x00,2\n")
    with pytest.raises(DataError, match=r"nul.csv, line 3(: not a valid CSV file: .*NUL|"
                                        r", column 'u': '\\x00' is not a number)"):
        read_log(path, order=2)


def test_wide_header_with_a_duplicate_is_refused_at_once(tmp_path):
    """200 000 columns took over 90 s with a quadratic duplicate check."""
    names = [f"c{i}" for i in range(200_000)] + ["c5", "c7"]
    path = write(tmp_path, ",".join(names) + "\n" + ",".join("0" * len(names)) + "\n")
    start = time.perf_counter()
    with pytest.raises(DataError, match=r"line 1: duplicated column name\(s\) c5, c7$"):
        read_log(path, order=2)
    assert time.perf_counter() - start < 5.0


def test_wide_header_without_t_u_y_is_shown_shortened(tmp_path):
    names = [f"c{i}" for i in range(1000)]
    path = write(tmp_path, ",".join(names) + "\n" + ",".join("0" * 1000) + "\n" +
                 ",".join("1" * 1000) + "\n")
    with pytest.raises(DataError, match=r"found c0, c1, .*c19, \.\.\. \(1000 columns\)$"):
        read_log(path, order=2)


def test_large_log_reads_in_bounded_memory(tmp_path):
    """20 000 rows (over two chunks) of a 5-column log: values exact, and tracemalloc's
    peak below 1.5 times the file size (the list-of-rows reader took 3.4x here)."""
    rng = np.random.default_rng(1)
    rows = 20_000
    table = np.column_stack([np.arange(rows) * 0.001, *rng.normal(size=(4, rows))])
    path = tmp_path / "log.csv"
    np.savetxt(path, table, delimiter=",", comments="", fmt="%.17g", header="t,x_2,y,e,u")
    size = path.stat().st_size
    tracemalloc.start()
    try:
        data = read_log(path, order=2)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(data.t, table[:, 0])
    np.testing.assert_array_equal(data.u, table[:, 4])
    np.testing.assert_array_equal(data.y, table[:, 2])
    assert list(data.x0) == [table[0, 2], table[0, 1]]
    assert peak < 1.5 * size, (peak, size)


@pytest.mark.parametrize("breaks", ["\r", "\r\n", "mixed"], ids=["cr", "crlf", "mixed"])
def test_line_endings(tmp_path, breaks):
    lines = ["t,u,y"] + [f"{i},{i % 3},{2 * i}" for i in range(200)]
    ends = ["\r" if i % 2 else "\n" for i in range(len(lines))] if breaks == "mixed" else \
        [breaks] * len(lines)
    path = tmp_path / "ends.csv"
    path.write_bytes("".join(a + b for a, b in zip(lines, ends)).encode())
    data = read_log(path, order=2)
    assert data.t.tolist() == list(range(200)) and data.y[-1] == 398
