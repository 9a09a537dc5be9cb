"""``smcde overlay`` of a multi-input scenario: a log with t and any of y_i, u_j, x_q
beside the simulation (issue 28 point 5, for the many-input loop of issue 29)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import tomli_w

from smcde.cli.main import main
from smcde.engine.channels_simulate import run_channels_problem
from smcde.errors import DataError
from smcde.model.channels import resolve_channels
from smcde.reports.channels_overlay import channels_overlay as overlay
from smcde.reports.channels_overlay import write_channels_overlay as write_overlay
from smcde.scenario.channels import channels_from_dict

DATA = {"name": "two-axis",
        "plant": {"outputs": 2, "order": [2, 1], "b": [["1", "0.2"], ["0", "2"]],
                  "f": ["-0.5*x2", "-x3"], "u_max": [1.0, 2.0], "x0": [0.5, 0.0, -0.3]},
        "reference": {"y_d": ["sin(t)", "0.5"]},
        "controller": {"eta": [0.5, 0.4], "c": [[10.0, 1.0], [1.0]], "switching": "sat"},
        "simulation": {"t_final": 1.0, "sample_time": 0.01},
        "names": {"states": [["angle", "rate"], ["height"]],
                  "units": [["rad", "rad/s"], ["m"]], "input": ["torque", "force"],
                  "input_unit": ["N m", "N"]}}
COMPARED = ["y_1", "y_2", "u_1", "u_2", "x_1", "x_2", "x_3"]


@pytest.fixture(scope="module")
def scenario():
    return channels_from_dict(DATA)


@pytest.fixture(scope="module")
def run(scenario):
    return run_channels_problem(resolve_channels(scenario))


def _log(tmp_path, run, name="trajectory.csv"):
    path = tmp_path / name
    run.to_csv(path)
    return path


def _rewrite(path, target, change):
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = change(rows[0], rows[1:])
    with target.open("w", newline="") as handle:
        csv.writer(handle).writerows([header, *body])
    return target


def test_its_own_simulation_as_the_log_differs_by_zero(tmp_path, scenario, run):
    result = overlay(scenario, _log(tmp_path, run), replay=True)
    assert result.on_grid and len(result.t) == len(run.t)
    assert [d.column for d in result.simulation] == COMPARED
    assert all(d.max_abs == 0 and d.rms == 0 for d in result.simulation)
    assert [d.column for d in result.replay] == ["u_1", "u_2"]
    assert all(d.max_abs == 0 for d in result.replay)  # the controller fed x gives u
    np.testing.assert_array_equal(result.replayed["u_2"], run.u[:, 1])
    assert result.lag.samples == 0 and not result.lag.found and result.lag.column == "y_1"
    assert result.verdict == (
        f"the log equals the simulation: {', '.join(COMPARED)} differ by 0 over "
        f"{len(run.t)} samples; the controller fed the log's states gives the logged "
        "u_1, u_2 exactly")
    assert {"y_d_1", "s_2", "lambda_1_2", "v_1", "delta_u_2"} <= set(result.not_compared)


def test_a_log_shifted_by_one_sample_is_found(tmp_path, scenario, run):
    path = _log(tmp_path, run)

    def delay(header, body):
        cols = [header.index(c) for c in COMPARED]
        out = []
        for k, row in enumerate(body):
            row = list(row)
            for c in cols:
                row[c] = body[max(k - 1, 0)][c]
            out.append(row)
        return header, out

    shifted = overlay(scenario, _rewrite(path, tmp_path / "late.csv", delay))
    lag = shifted.lag
    assert lag.samples == 1 and lag.found and lag.rms_at_lag == 0 and lag.column == "y_1"
    assert lag.seconds == pytest.approx(0.01)
    y = run.x[:, 0]  # the RMS as logged, here from the run: y_1,k - y_1,k-1
    expected = np.sqrt(np.mean(np.concatenate([[0.0], y[:-1] - y[1:]]) ** 2))
    assert lag.rms_as_logged == pytest.approx(expected, rel=1e-12)
    assert "the log lags the simulation by 1 sample(s) (0.01 s)" in shifted.verdict
    worst = max(shifted.simulation, key=lambda d: (d.relative, d.max_abs))
    assert f"most in {worst.column}" in shifted.verdict
    # each column's largest difference, computed here
    for d in shifted.simulation:
        full = {"y_1": run.x[:, 0], "y_2": run.x[:, 2], "u_1": run.u[:, 0],
                "u_2": run.u[:, 1], "x_1": run.x[:, 0], "x_2": run.x[:, 1],
                "x_3": run.x[:, 2]}[d.column]
        diff = np.concatenate([[0.0], full[:-1] - full[1:]])
        assert d.max_abs == pytest.approx(np.max(np.abs(diff)), rel=1e-12)
        assert d.rms == pytest.approx(np.sqrt(np.mean(diff ** 2)), rel=1e-12)


def test_a_log_between_the_samples_is_interpolated_and_u_held(tmp_path, scenario, run):
    ts = 0.01
    k = np.arange(0, 90)
    t = (k + 0.5) * ts
    path = tmp_path / "between.csv"
    with path.open("w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t", "y_2", "u_1"])
        for tt in t:
            w.writerow([repr(float(tt)), 0.0, 0.0])
    result = overlay(scenario, path)
    assert not result.on_grid and result.lag is None
    np.testing.assert_allclose(result.simulated["y_2"],
                               0.5 * (run.x[k, 2] + run.x[k + 1, 2]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.simulated["u_1"], run.u[k, 0])  # held
    assert result.simulation[0].max_abs == pytest.approx(
        np.max(np.abs(0.5 * (run.x[k, 2] + run.x[k + 1, 2]))), rel=1e-9)


def test_a_changed_input_is_found_by_the_replay(tmp_path, scenario, run):
    path = _log(tmp_path, run)

    def bump(header, body):
        c = header.index("u_2")
        out = [list(row) for row in body]
        out[40][c] = repr(float(out[40][c]) + 0.25)
        return header, out

    result = overlay(scenario, _rewrite(path, tmp_path / "bumped.csv", bump), replay=True)
    u2 = next(d for d in result.replay if d.column == "u_2")
    assert u2.max_abs == pytest.approx(0.25, rel=1e-12) and u2.t_max == pytest.approx(0.4)
    assert next(d for d in result.replay if d.column == "u_1").max_abs == 0
    assert "gives the logged u_1, u_2 to max |difference| 0.25 in u_2 at t = 0.4 s" in \
        result.verdict


def test_replay_without_the_states_is_one_line(tmp_path, scenario, run):
    path = _rewrite(_log(tmp_path, run), tmp_path / "few.csv",
                    lambda h, b: (["t", "y_1", "u_1"],
                                  [[r[h.index("t")], r[h.index("y_1")], r[h.index("u_1")]]
                                   for r in b]))
    with pytest.raises(DataError, match=r"--replay needs a logged u_j and the controller's "
                       r"measurements y_1, x_2, x_3; missing x_2, x_3") as caught:
        overlay(scenario, path, replay=True)
    assert "\n" not in str(caught.value)
    with pytest.raises(DataError, match="no column to compare"):
        overlay(scenario, _rewrite(path, tmp_path / "none.csv",
                                   lambda h, b: (["t", "z"], [[r[0], "1"] for r in b])))


def test_the_command_writes_the_json_and_a_figure_pair_per_channel(tmp_path, scenario, run,
                                                                   capsys):
    sc_file = tmp_path / "two.toml"
    sc_file.write_text(tomli_w.dumps(DATA))
    log = _log(tmp_path, run)
    out = tmp_path / "ov"
    assert main(["overlay", str(sc_file), "--log", str(log), "--replay", "--out",
                 str(out)]) == 0
    printed = capsys.readouterr().out
    assert "the log equals the simulation" in printed and "u_2 (replay)" in printed
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "overlay.json", "overlay_channel_1.png", "overlay_channel_1_difference.png",
        "overlay_channel_2.png", "overlay_channel_2_difference.png", "scenario.toml"]
    data = json.loads((out / "overlay.json").read_text())
    assert list(data["simulation"]) == COMPARED
    assert data["simulation"]["x_3"] == {"max_abs": 0.0, "t_of_max": 0.0, "rms": 0.0,
                                         "simulated_range": float(np.ptp(run.x[:, 2])),
                                         "relative": 0.0}
    assert data["replay"]["u_1"]["max_abs"] == 0.0 and data["lag"]["samples"] == 0
    assert data["samples"] == len(run.t) and "\n" not in data["verdict"]


def test_the_figures_are_labelled_from_names(tmp_path, scenario, run):
    from smcde.reports.channels_overlay import figure_channel_overlay

    result = overlay(scenario, _log(tmp_path, run))
    fig = figure_channel_overlay(result, 0)
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "y_1 (angle) [rad]", "u_1 (torque) [N m]", "x_1 (angle) [rad]", "x_2 (rate) [rad/s]"]
    second = figure_channel_overlay(result, 1, True)
    assert [ax.get_ylabel() for ax in second.axes] == [
        "y_2 (height) [m]", "u_2 (force) [N]", "x_3 (height) [m]"]
    written = write_overlay(result, tmp_path / "w")
    assert [p.name for p in written][:2] == ["overlay.json", "scenario.toml"]
