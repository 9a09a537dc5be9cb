"""smcde simulate --estimation / --log-every / --no-trajectory, and scenarios --show."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.estimation.saved import scenario_identity

from .test_main import THIRD_ORDER


@pytest.fixture()
def scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(THIRD_ORDER)
    return path


def _rows(path):
    with open(path) as handle:
        return list(csv.reader(handle))


def test_estimation_file_gives_the_run_of_b_hat_set_by_hand(tmp_path, capsys):
    sc = smcde.load_scenario("paper-motor").with_values({"simulation.t_final": 2.0})
    path = tmp_path / "motor.toml"
    path.write_text(sc.to_toml())
    assert main(["estimate", str(path), "--out", str(tmp_path / "est")]) == 0
    est = json.loads((tmp_path / "est" / "estimation.json").read_text())
    assert main(["simulate", str(path), "--estimation", str(tmp_path / "est" /
                 "estimation.json"), "--out", str(tmp_path / "a")]) == 0
    assert "from " in capsys.readouterr().out
    by_hand = tmp_path / "by-hand.toml"
    by_hand.write_text(sc.with_values({"controller.b_hat": est["x"]["b"]}).to_toml())
    assert main(["simulate", str(by_hand), "--out", str(tmp_path / "b")]) == 0
    a, b = _rows(tmp_path / "a" / "trajectory.csv"), _rows(tmp_path / "b" / "trajectory.csv")
    assert a == b
    assert est["scenario_identity"] == scenario_identity(sc)  # what --estimation checked


def test_an_estimate_of_another_scenario_needs_consent(tmp_path, capsys):
    # before: an estimation.json of another plant was applied without a word
    motor = smcde.load_scenario("paper-motor").with_values({"simulation.t_final": 0.2})
    made_for = {"x": {"b": 23.5}, "fun": 0.0, "success": True}
    others = {"other plant value": motor.with_values({"plant.b": 30.0}),
              "other controller": motor.with_values({"controller.eta": 11.0}),
              "other name": smcde.scenario_from_dict({**motor.to_dict(), "name": "m2"})}
    path = tmp_path / "motor.toml"
    path.write_text(motor.to_toml())
    files = {label: tmp_path / f"{i}.json" for i, label in enumerate([*others, "none"])}
    for label, file in files.items():
        ident = {} if label == "none" else {"scenario_identity": scenario_identity(others[label])}
        file.write_text(json.dumps({**made_for, **ident}))
    expected = {"other plant value": "the plant table (sha256 ", "other name": "the name ('m2'",
                "other controller": "the controller table", "none": "records no scenario"}
    for label, file in files.items():
        argv = ["simulate", str(path), "--estimation", str(file), "--out",
                str(tmp_path / f"out-{len(label)}")]
        assert main(argv) == 2, label
        err = capsys.readouterr().err
        assert expected[label] in err and "--force-estimation" in err, err
        assert err.count("\n") == 1 and not (tmp_path / f"out-{len(label)}").exists()
        assert main([*argv, "--force-estimation"]) == 0, label
        assert "b_hat = 23.5 from" in capsys.readouterr().out
    same = tmp_path / "same.json"
    same.write_text(json.dumps({**made_for, "scenario_identity": scenario_identity(motor)}))
    assert main(["simulate", str(path), "--estimation", str(same), "--out",
                 str(tmp_path / "same")]) == 0
    assert main(["simulate", str(path), "--force-estimation"]) == 2
    assert "none was given" in capsys.readouterr().err


@pytest.mark.parametrize(("content", "match"), [
    ("{", "is not JSON"),
    ('{"x": {"b": 2.0}}', "is not an estimation.json"),
    ('{"x": {"b": 2.0}, "fun": 1e308, "success": false}', "holds a failed estimate"),
    ('{"x": {"b": "two"}, "fun": 0.0, "success": true}', "x.b = 'two' is not a finite"),
    ('{"x": {"zz": 1.0}, "fun": 0.0, "success": true}', "controller.params.zz"),
], ids=["json", "not-estimation", "failed", "not-number", "unknown-parameter"])
def test_bad_estimation_files_are_refused(tmp_path, capsys, scenario_file, content, match):
    bad = tmp_path / "e.json"
    bad.write_text(content)
    status = main(["simulate", str(scenario_file), "--estimation", str(bad),
                   "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and match in err and err.count("\n") == 1, err


def test_log_every_and_no_trajectory(tmp_path, scenario_file):
    assert main(["simulate", str(scenario_file), "--out", str(tmp_path / "all")]) == 0
    assert main(["simulate", str(scenario_file), "--log-every", "10",
                 "--out", str(tmp_path / "tenth")]) == 0
    full, tenth = _rows(tmp_path / "all" / "trajectory.csv"), \
        _rows(tmp_path / "tenth" / "trajectory.csv")
    assert tenth[0] == full[0] and tenth[1:] == full[1::10]
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text())["rms_tracking_error"]
               for d in ("all", "tenth")]
    assert metrics[0] == metrics[1]  # from every sample either way
    assert main(["simulate", str(scenario_file), "--no-trajectory",
                 "--out", str(tmp_path / "none")]) == 0
    assert not (tmp_path / "none" / "trajectory.csv").exists()
    assert (tmp_path / "none" / "metrics.json").is_file()


def test_a_large_trajectory_is_announced_with_its_size(tmp_path, capsys, scenario_file,
                                                       monkeypatch):
    import importlib

    cli_main = importlib.import_module("smcde.cli.main")
    monkeypatch.setattr(cli_main, "LARGE_CSV", 1000)
    assert main(["simulate", str(scenario_file), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "warning: trajectory.csv will be about" in err and "--log-every" in err


def test_scenarios_show_prints_a_loadable_template(tmp_path, capsys):
    assert main(["scenarios", "--show", "paper-motor"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "t.toml"
    path.write_text(text)
    assert smcde.load_scenario(path).plant.b == 23.0
    assert main(["scenarios", "--show", "paper-motr"]) == 2
    assert "not a built-in scenario" in capsys.readouterr().err


def test_to_csv_every_keeps_every_kth_sample(tmp_path):
    r = smcde.simulate(smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 0.05}))
    r.to_csv(tmp_path / "k.csv", every=7)
    rows = np.loadtxt(tmp_path / "k.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], r.t[::7])
    with pytest.raises(ValueError, match="every = 0"):
        r.to_csv(tmp_path / "z.csv", every=0)
