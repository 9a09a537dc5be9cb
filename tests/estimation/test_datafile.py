"""CSV logs for estimation: accepted forms and clear errors."""

from __future__ import annotations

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
