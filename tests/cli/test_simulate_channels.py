"""``smcde simulate`` of a multi-input scenario, and every command and function not built for
m > 1 refusing one in one line."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.engine.channels_simulate import channels_columns, channels_metrics

ARM = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


@pytest.fixture(scope="module")
def arm_file(tmp_path_factory) -> Path:
    data = tomllib.loads(ARM.read_text())
    data["simulation"]["t_final"] = 0.5
    lines = ARM.read_text().replace("t_final = 10.0", "t_final = 0.5")
    path = tmp_path_factory.mktemp("arm") / "arm.toml"
    path.write_text(lines)
    assert tomllib.loads(lines) == data
    return path


def test_simulate_writes_the_channels_files(arm_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(arm_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "channel 1" in printed and "worst" in printed
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        ["channel_1.png", "channel_2.png", "input_1.png", "input_2.png", "metrics.json",
         "scenario.toml", "trajectory.csv"]
    assert "4 figures" in printed
    with open(out / "trajectory.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == channels_columns((2, 2))
    assert len(rows) == 1 + 501
    result = smcde.simulate(smcde.load_scenario(arm_file))
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(table, result.table())  # written exactly
    metrics = json.loads((out / "metrics.json").read_text())
    expected = channels_metrics(result).to_dict()
    assert metrics["channels"] == expected["channels"]
    assert metrics["worst"] == expected["worst"]
    assert metrics["worst"]["max_abs_tracking_error"] == max(
        c["max_abs_tracking_error"] for c in metrics["channels"])
    again = smcde.load_scenario(out / "scenario.toml")  # the scenario as it ran
    np.testing.assert_array_equal(smcde.simulate(again).x, result.x)


@pytest.mark.parametrize("command", [
    ["compare"]],
    ids=lambda c: " ".join(c[:2]))
def test_commands_not_built_for_many_inputs_refuse_in_one_line(arm_file, command, capsys):
    head = command[:2] if command[0] == "export" else command[:1]
    argv = [*head, str(arm_file), *command[len(head):]]
    status = main(argv)
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1
    assert f"smcde {command[0]} does not take multi-input scenarios yet" in err


@pytest.mark.parametrize("call", [
    lambda sc: smcde.compare_optimizers(sc),
    lambda sc: smcde.resolve(sc),
    lambda sc: smcde.simulate(sc, estimation=object()),
], ids=["compare_optimizers", "resolve", "simulate-estimation"])
def test_functions_not_built_for_many_inputs_refuse(arm_file, call):
    sc = smcde.load_scenario(arm_file)
    with pytest.raises((smcde.ScenarioError, TypeError, ValueError),
                       match=r"multi-input|EstimationResult") as caught:
        call(sc)
    assert "\n" not in str(caught.value)


def test_simulate_without_trajectory_and_every_kth_sample(arm_file, tmp_path, capsys):
    assert main(["simulate", str(arm_file), "--out", str(tmp_path / "a"), "--no-trajectory"]) == 0
    assert not (tmp_path / "a" / "trajectory.csv").exists()
    assert main(["simulate", str(arm_file), "--out", str(tmp_path / "b"), "--log-every",
                 "100"]) == 0
    rows = (tmp_path / "b" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 and rows[2].startswith("0.1,")
    assert "every 100th sample" in capsys.readouterr().out


def test_simulate_refuses_an_estimation_file_for_many_inputs(arm_file, tmp_path, capsys):
    status = main(["simulate", str(arm_file), "--out", str(tmp_path / "c"), "--estimation",
                   str(tmp_path / "estimation.json")])
    assert status == 2
    assert "smcde simulate --estimation does not take multi-input" in capsys.readouterr().err
