"""The figures of a multi-input run: one per channel and one per input, labelled from
``[names]``, written by ``smcde simulate``."""

from __future__ import annotations

import numpy as np
import pytest

from smcde.engine.channels_simulate import run_channels_problem
from smcde.model.channels import resolve_channels
from smcde.reports.channels_plots import (
    channels_figure_makers,
    figure_channel,
    figure_input,
    write_channels_figures,
)
from smcde.scenario.channels import channels_from_dict

DATA = {"name": "two-axis",
        "plant": {"outputs": 2, "order": [2, 1], "b": [["1", "0.2"], ["0", "2"]],
                  "u_max": [1.0, 2.0], "x0": [0.5, 0.0, -0.3]},
        "reference": {"y_d": ["sin(t)", "0.5"]},
        "controller": {"eta": [0.5, 0.4], "c": [[10.0, 1.0], [1.0]], "switching": "sat"},
        "simulation": {"t_final": 1.0, "sample_time": 0.01},
        "names": {"states": [["angle", "rate"], ["height"]],
                  "units": [["rad", "rad/s"], ["m"]], "input": ["torque", "force"],
                  "input_unit": ["N m", "N"]}}


@pytest.fixture(scope="module")
def result():
    return run_channels_problem(resolve_channels(channels_from_dict(DATA)))


def test_a_figure_per_channel_and_per_input(result, tmp_path):
    assert list(channels_figure_makers(result)) == ["channel_1.png", "channel_2.png",
                                                    "input_1.png", "input_2.png"]
    written = write_channels_figures(result, tmp_path)
    assert [p.name for p in written] == ["channel_1.png", "channel_2.png", "input_1.png",
                                         "input_2.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)


def test_the_channel_figure_draws_the_run_and_its_names(result):
    fig = figure_channel(result, 0)
    ax_y, ax_e, ax_s, ax_l = fig.axes
    assert ax_y.get_ylabel() == "y_1 (angle) [rad]"
    assert ax_e.get_ylabel() == "error [rad]"
    assert ax_l.get_xlabel() == "t [s]"
    lines = {line.get_label(): line.get_ydata() for line in ax_y.lines}
    np.testing.assert_array_equal(lines["y_1"], result.x[:, 0])
    np.testing.assert_array_equal(lines["y_d_1"], np.sin(result.t))  # y_d_1 = sin(t)
    s = {line.get_label(): line.get_ydata() for line in ax_s.lines}["s_1"]
    np.testing.assert_array_equal(s, result.s[:, 0])
    lam = {line.get_label(): line.get_ydata() for line in ax_l.lines}
    assert sorted(lam) == ["lambda_1_1", "lambda_1_2"]
    np.testing.assert_array_equal(lam["lambda_1_2"], result.lambda_[:, 1])
    second = figure_channel(result, 1)
    assert second.axes[0].get_ylabel() == "y_2 (height) [m]"
    lam2 = [line.get_label() for line in second.axes[3].lines]
    assert lam2 == ["lambda_2_1"]  # channel 2 has order 1
    np.testing.assert_array_equal(second.axes[3].lines[0].get_ydata(), result.lambda_[:, 2])


def test_the_input_figure_draws_v_u_and_the_limits(result):
    fig = figure_input(result, 1)
    (ax,) = fig.axes
    assert ax.get_ylabel() == "u_2 (force) [N]"
    lines = {line.get_label(): line.get_ydata() for line in ax.lines}
    np.testing.assert_array_equal(lines["u_2 = sat(v_2)"], result.u[:, 1])
    np.testing.assert_array_equal(lines["v_2 (designed)"], result.v[:, 1])
    levels = sorted(float(line.get_ydata()[0]) for line in ax.lines
                    if line.get_label().startswith("_"))
    assert levels == [-2.0, 2.0]
    assert np.all(np.abs(result.u[:, 1]) <= 2.0)  # the invariant the figure shows
    assert "[-2, 2]" in ax.get_title()


def test_simulate_prints_the_names_and_units_and_writes_the_figures(tmp_path, capsys):
    import tomli_w

    from smcde.cli.main import main

    path = tmp_path / "two.toml"
    path.write_text(tomli_w.dumps(DATA))
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--no-trajectory"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = next(line for line in lines if line.startswith("output / input"))
    assert names.split()[3:] == ["angle", "/", "torque", "height", "/", "force"]
    units = next(line for line in lines if line.startswith("units (y / u)"))
    assert units.split()[4:] == ["rad", "/", "N", "m", "m", "/", "N"]
    assert any(line.startswith("time to mu [s]") for line in lines)
    assert lines[-1].endswith("(metrics.json, scenario.toml, 4 figures)")
    assert sorted(p.name for p in out.glob("*.png")) == [
        "channel_1.png", "channel_2.png", "input_1.png", "input_2.png"]
    plain = dict(DATA)
    plain.pop("names")
    path.write_text(tomli_w.dumps(plain))
    assert main(["simulate", str(path), "--out", str(tmp_path / "plain")]) == 0
    printed = capsys.readouterr().out
    assert "output / input" not in printed and "units (y / u)" not in printed
