"""Command-line options: --max-memory and the memory check before a run (the estimates
themselves are tested in tests/engine/test_resources.py)."""

from __future__ import annotations

import importlib

import pytest

from smcde.cli.options import memory_size

cli_main = importlib.import_module("smcde.cli.main")  # smcde.cli.main is also the function

ORDER_12 = """
name = "order-12"
[plant]
order = 12
b = 2.0
u_max = 10.0
[reference]
y_d = "0"
[controller]
eta = 0.5
[simulation]
t_final = 20000.0
sample_time = 0.001
"""


def test_memory_size():
    assert memory_size("4G") == 4 * 2**30


def test_the_largest_accepted_run_is_refused_before_it_starts(tmp_path, capsys, monkeypatch):
    """20 M samples of order 12 needed about 25 GB (issue 13): predicted before the grid is
    even built, so the refusal is immediate."""
    path = tmp_path / "order12.toml"
    path.write_text(ORDER_12)
    monkeypatch.setattr(cli_main, "resolve", _no_run)
    assert cli_main.main(["simulate", str(path), "--max-memory", "16G",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a run of 20000001 samples" in err, err
    assert "above the limit of 16 GiB" in err and "simulation.sample_time" in err
    assert not (tmp_path / "o").exists()


def _no_run(*args, **kwargs):
    raise AssertionError("the run started although it needs more memory than allowed")


def test_cli_montecarlo_with_a_billion_samples_is_one_line(capsys, tmp_path):
    argv = ["montecarlo", "paper-motor", "--samples", str(10**9), "--vary", "b=uniform(15,30)",
            "--out", str(tmp_path / "mc")]
    assert cli_main.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a batch of 1000000000 variants" in err, err
    assert "--samples" in err and not (tmp_path / "mc").exists()


@pytest.mark.parametrize("argv", [
    ["simulate", "paper-motor"], ["feasibility", "paper-motor"], ["estimate", "paper-motor"],
    ["compare", "paper-motor"], ["tune", "paper-motor"],
    ["montecarlo", "paper-motor", "--samples", "5", "--vary", "b=uniform(15,30)"],
], ids=["simulate", "feasibility", "estimate", "compare", "tune", "montecarlo"])
def test_cli_max_memory(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli_main.main([*argv, "--max-memory", "10K"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "above the limit of 10 KiB (set with --max-memory)" in err
    assert not (tmp_path / "smcde-out").exists()


def test_cli_max_memory_must_be_a_size(capsys):
    assert cli_main.main(["simulate", "paper-motor", "--max-memory", "lots"]) == 2
    assert "argument --max-memory: expected a size such as 4G" in capsys.readouterr().err
