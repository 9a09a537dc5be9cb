"""``smcde overlay``: a logged run beside the simulation (issue 28, point 5)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import smcde
from smcde.cli.main import main
from smcde.errors import DataError
from smcde.reports.overlay import overlay, write_overlay

from ..conftest import short


def _log(tmp_path, scenario, name="trajectory.csv"):
    """The scenario's own trajectory.csv, written by a run here."""
    run = smcde.simulate(scenario)
    path = tmp_path / name
    run.to_csv(path)
    return path, run


def _rewrite(path, target, change):
    """Copy the CSV at ``path`` to ``target`` with ``change(header, rows)`` applied."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    header, body = change(header, body)
    with target.open("w", newline="") as handle:
        csv.writer(handle).writerows([header, *body])
    return target


def test_its_own_simulation_as_the_log_differs_by_zero(tmp_path):
    sc = short("liu-motor", 0.4)
    path, run = _log(tmp_path, sc)
    result = overlay(sc, path, replay=True)
    assert result.on_grid and len(result.t) == len(run.t)
    assert [d.column for d in result.simulation] == ["y", "u", "x_1", "x_2"]
    assert all(d.max_abs == 0 and d.rms == 0 for d in result.simulation)
    assert result.replay[0].max_abs == 0  # the controller fed x gives the logged u
    assert result.lag.samples == 0 and not result.lag.found
    assert result.verdict.startswith("the log equals the simulation: y, u, x_1, x_2 differ "
                                     f"by 0 over {len(run.t)} samples")
    assert "\n" not in result.verdict
    assert "y_d" in result.not_compared and "lambda_1" in result.not_compared


def test_a_noisy_sensor_log_replays_its_measurements_exactly(tmp_path):
    sc = short("liu-motor", 0.3, sensor__measured="y", sensor__noise_std=2e-3)
    path, run = _log(tmp_path, sc)
    result = overlay(sc, path, replay=True)
    assert "meas_1" in [d.column for d in result.simulation]
    assert all(d.max_abs == 0 for d in result.simulation)
    np.testing.assert_array_equal(result.replayed["u"], run.u)


def test_a_log_shifted_by_one_sample_is_found(tmp_path):
    """Every logged column delayed by one sample (a late clock, a one-sample transport
    delay): the lag search finds 1 with RMS 0 there, and the verdict says so."""
    sc = short("liu-motor", 0.4)
    path, run = _log(tmp_path, sc)

    def delay(header, body):
        cols = [header.index(c) for c in ("y", "u", "x_1", "x_2")]
        out = []
        for k, row in enumerate(body):
            row = list(row)
            for c in cols:
                row[c] = body[max(k - 1, 0)][c]
            out.append(row)
        return header, out

    shifted = overlay(sc, _rewrite(path, tmp_path / "late.csv", delay))
    lag = shifted.lag
    assert lag.samples == 1 and lag.found and lag.rms_at_lag == 0
    assert lag.seconds == pytest.approx(sc.simulation.sample_time)
    # the RMS as logged, computed here from the run: y_k - y_(k-1)
    y = run.x[:, 0]
    expected = np.sqrt(np.mean(np.concatenate([[0.0], y[:-1] - y[1:]]) ** 2))
    assert lag.rms_as_logged == pytest.approx(expected, rel=1e-12)
    assert "the log lags the simulation by 1 sample(s)" in shifted.verdict
    worst = max(shifted.simulation, key=lambda d: d.relative)
    assert f"most in {worst.column}" in shifted.verdict


def test_a_log_between_the_samples_is_compared_by_interpolation(tmp_path):
    sc = short("liu-motor", 0.2)
    path, run = _log(tmp_path, sc)
    ts = sc.simulation.sample_time
    mid = (run.x[:-1, 0] + run.x[1:, 0]) / 2  # x_1 halfway between the samples

    def halfway(header, body):
        keep = [header.index("t"), header.index("x_1"), header.index("u")]
        rows = [[repr((k + 0.5) * ts), repr(float(mid[k])), repr(float(run.u[k]))]
                for k in range(len(body) - 1)]
        return ["t", "x_1", "u"], rows if keep else rows

    result = overlay(sc, _rewrite(path, tmp_path / "mid.csv", halfway))
    assert not result.on_grid and result.lag is None
    by = {d.column: d for d in result.simulation}
    assert by["x_1"].max_abs <= 1e-12 and by["u"].max_abs == 0  # u held between samples


@pytest.mark.parametrize("change, message", [
    (lambda h, b: ([c for c in h if c != "t"], [r[1:] for r in b]), r"missing column t"),
    (lambda h, b: (h, [b[0], b[2], b[1], *b[3:]]), r"t is decreasing: .* t must increase"),
    (lambda h, b: (h, [b[0], [b[1][0], "nan", *b[1][2:]], *b[2:]]),
     r"nan is not finite"),
    (lambda h, b: (["t", "y_d"], [[r[0], r[1]] for r in b]), r"no column to compare"),
], ids=["no-t", "non-monotonic", "nan", "nothing-to-compare"])
def test_a_bad_log_is_a_one_line_error(tmp_path, capsys, change, message):
    sc = short("liu-motor", 0.1)
    path, _ = _log(tmp_path, sc)
    bad = _rewrite(path, tmp_path / "bad.csv", change)
    with pytest.raises(DataError, match=message):
        overlay(sc, bad)
    scenario = tmp_path / "s.toml"
    scenario.write_text(sc.to_toml())
    assert main(["overlay", str(scenario), "--log", str(bad), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err


def test_replay_needs_the_measurements_and_samples_from_zero(tmp_path):
    sc = short("liu-motor", 0.1)
    path, _ = _log(tmp_path, sc)
    no_x2 = _rewrite(path, tmp_path / "a.csv", lambda h, b: (
        [c for c in h if c != "x_2"], [[v for c, v in zip(h, r) if c != "x_2"] for r in b]))
    with pytest.raises(DataError, match=r"--replay needs .*x_1, x_2; missing x_2"):
        overlay(sc, no_x2, replay=True)
    late = _rewrite(path, tmp_path / "b.csv", lambda h, b: (h, b[5:]))
    assert overlay(sc, late).simulation[0].max_abs == 0  # a late start is compared as it is
    with pytest.raises(DataError, match=r"--replay steps the controller at every sample"):
        overlay(sc, late, replay=True)


def test_the_cli_writes_overlay_json_and_prints_the_verdict(tmp_path, capsys):
    sc = short("liu-motor", 0.2).with_values({"names.states": ["angle", "speed"],
                                              "names.units": ["rad", "rad/s"]})
    path, _ = _log(tmp_path, sc)
    scenario = tmp_path / "s.toml"
    scenario.write_text(sc.to_toml())
    out = tmp_path / "o"
    assert main(["overlay", str(scenario), "--log", str(path), "--out", str(out),
                 "--replay"]) == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "overlay.json").read_text())
    assert data["verdict"] in printed
    assert set(data["simulation"]) == {"y", "u", "x_1", "x_2"}
    assert data["simulation"]["y"] == {"max_abs": 0.0, "t_of_max": 0.0, "rms": 0.0,
                                       "simulated_range": data["simulation"]["y"][
                                           "simulated_range"], "relative": 0.0}
    assert data["replay"]["u"]["max_abs"] == 0.0 and data["lag"]["samples"] == 0
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == \
        {"overlay.json", "overlay.png", "overlay_difference.png", "scenario.toml"}


def test_the_overlay_figures_use_the_names(tmp_path):
    from smcde.reports.overlay import figure_overlay

    sc = short("liu-motor", 0.1).with_values({"names.states": ["angle", "speed"],
                                              "names.units": ["rad", "rad/s"],
                                              "names.input": "voltage",
                                              "names.input_unit": "V"})
    path, _ = _log(tmp_path, sc)
    result = overlay(sc, path)
    labels = [ax.get_ylabel() for ax in figure_overlay(result).axes]
    assert labels == ["y = x_1 (angle) [rad]", "u (voltage) [V]", "x_1 (angle) [rad]",
                      "x_2 (speed) [rad/s]"]
    assert figure_overlay(result, True).axes[-1].get_xlabel() == "t [s]"
    assert len(write_overlay(result, tmp_path / "w")) == 4


def test_a_command_column_is_listed_as_not_compared_for_a_y_d_scenario(tmp_path):
    """``command`` (the setpoint a caller sent) has nothing to feed in a scenario that
    follows reference.y_d, so the column is read past and named, not compared."""
    sc = short("liu-motor", 0.1)
    path, _ = _log(tmp_path, sc)
    with_command = _rewrite(path, tmp_path / "c.csv", lambda h, b: (
        [*h, "command"], [[*r, r[h.index("y_d")]] for r in b]))
    result = overlay(sc, with_command)
    assert "command" in result.not_compared
    assert all(d.max_abs == 0 for d in result.simulation)


# --- a scenario that takes its reference at run time -----------------------------------

PLANT = {"order": 2, "f": "-x2 - 0.5*sin(x1)", "b": 2.0, "u_max": 4.0, "x0": [0.1, 0.0]}


def _commanded(command="0.5*sign(sin(3*t))"):
    return smcde.scenario_from_dict({
        "plant": PLANT,
        "reference": {"source": "command", "command": command, "filter_bandwidth": 25.0,
                      "rate_limit": 3.0},
        "controller": {"eta": 0.5, "c": [10.0, 1.0], "compensation": "paper"},
        "simulation": {"t_final": 0.8, "sample_time": 0.001}})


def _with_commands(path, target, commands):
    return _rewrite(path, target, lambda h, b: (
        [*h, "command"], [[*r, repr(float(c))] for r, c in zip(b, commands)]))


def test_the_log_s_commands_drive_the_simulation_and_the_replay(tmp_path):
    # the rig was sent another square wave than the scenario's reference.command: the
    # log's command column makes the simulation follow what the rig was sent
    rig = _commanded("0.3*sign(sin(7*t)) + 0.1")
    path, run = _log(tmp_path, rig)
    log = _with_commands(path, tmp_path / "rig.csv", run.problem.reference.commands)
    sc = _commanded()
    result = overlay(sc, log, replay=True)
    assert result.log_commands and "command" not in result.not_compared
    assert all(d.max_abs == 0 for d in result.simulation), result.verdict
    assert result.replay[0].max_abs == 0  # the controller fed x and the command
    assert "ran on the log's command column (0 of its" in result.verdict
    assert result.to_dict()["driven_by_the_log_command"] is True
    # without the column the scenario's own command runs, and the logs differ
    plain = overlay(sc, path)
    assert not plain.log_commands and max(d.max_abs for d in plain.simulation) > 0.1


def test_commands_between_the_samples_are_held_from_the_last_logged(tmp_path):
    from smcde.reports.overlay import _grid_commands

    t = np.array([0.0, 0.0025, 0.004, 0.0061])
    got = _grid_commands(t, np.array([1.0, 2.0, 3.0, 4.0]), 8, 0.001)
    # t_k = 0, 1, .., 7 ms: the last logged at or before each (t = 4 ms on the grid)
    np.testing.assert_array_equal(got, [1.0, 1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 4.0])
    late = _grid_commands(np.array([0.002, 0.003]), np.array([5.0, 6.0]), 4, 0.001)
    np.testing.assert_array_equal(late, [5.0, 5.0, 5.0, 6.0])  # the first before the log
