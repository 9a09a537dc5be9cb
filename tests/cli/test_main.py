"""The command line, in-process through main() and once as the installed script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import smcde
from smcde.cli import main
from smcde.reports.plots import FIGURES

from ..conftest import short

THIRD_ORDER = """
name = "my-third-order"
[plant]
order = 3
f = "-x2 - 0.5*x3"
b = 2.0
u_max = 5.0
disturbance = "0.2*sin(t)"
[reference]
y_d = "0.5*sin(t)"
[controller]
c = [16.0, 8.0, 1.0]
eta = 0.3
k = 1.0
switching = "tanh"
boundary_layer = 0.02
[simulation]
t_final = 2.0
"""


def test_simulate_writes_every_output(tmp_path, capsys):
    scenario = tmp_path / "mine.toml"
    scenario.write_text(THIRD_ORDER)
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    # v(0) = 5.9 > u_max = 5 with n = 3 and the compensator: no guarantee (and it does not
    # reach mu in these 2 s)
    assert "rms |y - y_d|" in printed and "feasibility: NOT GUARANTEED" in printed
    for name in ["trajectory.csv", "metrics.json", "scenario.toml", *FIGURES]:
        if name == "sensing.png":  # a run with a [sensor] only
            assert not (out / name).exists()
            continue
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["feasibility"]["feasible"] is False
    assert metrics["feasibility"]["classification"] == "NOT GUARANTEED"
    assert metrics["run"]["versions"]["smcde"]
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,x_1,x_2,x_3,y,y_d,tracking_error,e,s,v,u,delta_u,lambda_1")


def test_terminal_control_characters_in_a_scenario_are_shown_not_obeyed(tmp_path, capsys):
    # before: a name holding escape sequences (retitle the terminal, clear the screen) was
    # printed raw; now every character below U+0020 but tab and newline, DEL, C1 and the
    # bidirectional overrides are printed as their escapes, wherever the text came from
    name = "evil\x1b]0;pwned\x07\x1b[2J\r\u202e\x9b"
    data = smcde.scenario_from_dict({**short("liu-motor", 0.05).to_dict(), "name": name})
    path = tmp_path / "e.toml"
    path.write_text(data.to_toml())
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 0
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2  # not empty
    assert main(["simulate", str(tmp_path / "missing\x1b[2J.toml")]) == 2
    out, err = capsys.readouterr()
    assert "evil\\x1b]0;pwned\\x07\\x1b[2J\\x0d\\u202e\\x9b" in out
    assert "missing\\x1b[2J.toml" in err
    assert not any(c in out + err for c in "\x1b\x07\r\u202e\x9b")


def test_builtin_infeasible_verdict_is_printed(tmp_path, capsys):
    path = tmp_path / "pm.toml"
    path.write_text(short("paper-motor", 1.0).to_toml())
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "INFEASIBLE" in out and "9.89" in out


def test_non_empty_out_needs_force(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(THIRD_ORDER.replace("t_final = 2.0", "t_final = 0.2"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    assert "not empty; pass --force" in capsys.readouterr().err
    assert not (out / "metrics.json").exists()
    assert main(["simulate", str(path), "--out", str(out), "--force"]) == 0
    assert (out / "keep.txt").read_text() == "mine"


def test_bad_scenario_exits_2_with_one_line_per_problem(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(THIRD_ORDER.replace("b = 2.0", "b = 0").replace("eta = 0.3", "eta = -1"))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plant.b" in err and "controller.eta" in err and "Traceback" not in err


def test_scenarios_and_feasibility_commands(capsys):
    assert main(["scenarios"]) == 0
    listed = capsys.readouterr().out
    assert "paper-motor-feasible" in listed and "third-order" in listed
    assert main(["feasibility", "paper-motor"]) == 4  # exit status of INFEASIBLE
    assert "INFEASIBLE" in capsys.readouterr().out


def test_python_dash_m_and_console_script(tmp_path):
    exe = shutil.which("smcde")
    assert exe, "the console script 'smcde' is not on PATH: install the package first"
    infeasible = tmp_path / "pm.toml"
    infeasible.write_text(short("paper-motor", 2.0, controller__b_hat=23.0).to_toml())
    done = subprocess.run([exe, "feasibility", str(infeasible)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 4, done.stderr  # the installed script exits by the verdict
    assert "INFEASIBLE: no controller can keep y = y_d" in done.stdout
    path = tmp_path / "s.toml"
    path.write_text(THIRD_ORDER.replace("t_final = 2.0", "t_final = 0.2"))
    done = subprocess.run([sys.executable, "-m", "smcde", "simulate", str(path), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "o" / "metrics.json").exists()


def test_cli_estimate_and_compare(tmp_path, capsys):
    assert main(["estimate", "paper-motor", "--out", str(tmp_path / "e")]) == 0
    out = capsys.readouterr().out
    assert "b        23" in out and "J -> 0" in out
    history = (tmp_path / "e" / "history.csv").read_text().splitlines()
    assert history[0] == "generation,best_J" and len(history) == 202
    assert main(["estimate", "paper-motor", "--method", "lstsq", "--out", str(tmp_path / "l")]) == 0
    assert main(["compare", "paper-motor", "--repeats", "2", "--out", str(tmp_path / "c")]) == 0
    assert "DE vs PSO, R = 2 seeds" in capsys.readouterr().out
    assert (tmp_path / "c" / "fig3_convergence.png").exists()


def test_cli_bad_data_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u\n0,1\n1,2\n")
    assert main(["estimate", "liu-motor", "--data", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "missing column(s) y" in capsys.readouterr().err
