"""`smcde export c` compiles the files it wrote and replays a short simulated run
through them (issue 19 point 6), and says whether it could and what it found."""

from __future__ import annotations

import argparse
import re
import shutil

import numpy as np
import pytest

import smcde
from smcde.export.c_check import _short, replay_check
from smcde.export.c_code import SOURCE_NAME, export_c

CC = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")


def _cli(argv):
    from smcde.cli.export import add_export_parser, export_command
    parser = argparse.ArgumentParser(prog="smcde")
    add_export_parser(parser.add_subparsers(dest="command"))
    return export_command(parser.parse_args(argv))


def _sensed(tmp_path):
    """liu-motor measured by y with noise, levant observer: the readings are not x."""
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 1.0, "sensor.measured": "y", "sensor.noise_std": 1e-4,
        "controller.observer": "levant", "plant.u_max": 0.08})
    path = tmp_path / "sensed.toml"
    path.write_text(sc.to_toml())
    return path


def test_the_short_run_is_the_start_of_the_whole_run(tmp_path):
    problem = smcde.resolve(smcde.load_scenario(_sensed(tmp_path)))
    whole = smcde.simulate(problem)
    start = smcde.simulate(_short(problem, 300))
    assert len(start.t) == 300
    for key in ("x", "u", "measurement", "x_hat"):
        np.testing.assert_array_equal(getattr(start, key), getattr(whole, key)[:300], key)


@pytest.mark.parametrize("values", [{}, {"controller.observer_disturbance_order": 1}],
                         ids=["order-2", "order-1"])
def test_the_short_run_keeps_the_whole_runs_controller(values):
    """Every number of the controller is resolved for the whole run: the run cut short
    for the replay has the same row (the Kalman filter's initial covariance included,
    whose y_d and d' maxima over a shorter run differ in the last bits)."""
    from smcde.model.controller_inputs import nominal_row
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 7.0, "sensor.measured": "y", "sensor.noise_std": 5e-3,
        "plant.disturbance": "t*sin(3*t)", **values})
    problem = smcde.resolve(sc)
    whole, short = nominal_row(problem), nominal_row(_short(problem, 300))
    for name, value in whole._asdict().items():
        np.testing.assert_array_equal(getattr(short, name), value, name)


@needs_cc
@pytest.mark.parametrize("name", ["liu-motor", "third-order", "sensed"])
def test_cli_replays_the_run_bit_for_bit(tmp_path, capsys, name):
    scenario = str(_sensed(tmp_path)) if name == "sensed" else name
    out = tmp_path / "c"
    assert _cli(["export", "c", scenario, "--out", str(out), "--check-samples", "700"]) == 0
    printed = capsys.readouterr().out
    total = len(smcde.resolve(smcde.load_scenario(scenario)).t)
    assert re.search(rf"replay: compiled with \S+ -std=c99 -O2 -ffp-contract=off; fed the "
                     rf"first 700 of {total} samples of the simulated run, it returned the "
                     r"simulation's u bit for bit at all 700\n", printed), printed


def test_cli_says_when_it_could_not_check(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no compiler on it
    monkeypatch.delenv("CC", raising=False)
    assert _cli(["export", "c", "liu-motor", "--out", str(tmp_path / "c")]) == 0
    assert "replay: not checked: no C compiler (cc, gcc or clang on PATH, or $CC)\n" in \
        capsys.readouterr().out
    assert _cli(["export", "c", "liu-motor", "--out", str(tmp_path / "d"), "--no-check"]) == 0
    assert "replay: not checked (--no-check)\n" in capsys.readouterr().out


@needs_cc
def test_a_changed_constant_is_found(tmp_path, capsys, monkeypatch):
    """The check can fail: one digit of eta changed in the written source."""
    import smcde.cli.export as module

    def export_then_change(problem, out, **kwargs):
        paths = export_c(problem, out, **kwargs)
        source = out / SOURCE_NAME
        text = source.read_text()
        assert "smcde_eta = 10.5;" in text
        source.write_text(text.replace("smcde_eta = 10.5;", "smcde_eta = 10.6;"))
        return paths

    monkeypatch.setattr(module, "export_c", export_then_change)
    sc = smcde.load_scenario("paper-motor-feasible").with_values({"controller.b_hat": 23.0})
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    assert _cli(["export", "c", str(path), "--out", str(tmp_path / "c")]) == 1
    found = re.search(r"replay: compiled with .*; fed the first 2000 of 20001 samples of the "
                      r"simulated run, its u differs from the simulation's at (\d+) of 2000 "
                      r"\(max \|difference\| (\S+)\)", capsys.readouterr().out)
    assert found and int(found.group(1)) > 0


@needs_cc
def test_a_source_that_does_not_compile_is_reported(tmp_path):
    problem = smcde.resolve(smcde.load_scenario("liu-motor"))
    export_c(problem, tmp_path)
    (tmp_path / SOURCE_NAME).write_text("this is not C\n")
    check = replay_check(problem, tmp_path)
    assert check.failed and not check.ran and not check.exact
    assert re.match(r"not checked: \S+ failed to compile the files \(.+\)", check.message)
