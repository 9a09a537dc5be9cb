"""DE against PSO over seeds (Figure 3), and the reproduce report."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.reports.reproduce import reproduce


@pytest.fixture(scope="module")
def comparison():
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.generations": 60})
    return smcde.compare_optimizers(sc, repeats=3)


def test_both_methods_share_start_and_budget(comparison):
    de, pso = comparison.histories["de"], comparison.histories["pso"]
    assert de.shape == pso.shape == (3, 61)
    # same initial population -> same generation-0 best J (to SciPy's rescaling)
    np.testing.assert_allclose(de[:, 0], pso[:, 0], rtol=1e-12)
    assert np.all(comparison.nfev["de"] == 50 * 61)
    assert np.all(comparison.nfev["pso"] == 50 * 61)
    assert comparison.lstsq == pytest.approx([23.0], rel=1e-12)


def test_summary_is_read_off_the_histories(comparison):
    s = comparison.summary()
    gens = comparison.generations_to_threshold("de")
    assert s["de"]["median_generations_to_threshold"] == np.median(gens)
    for g, row in zip(gens, comparison.histories["de"]):
        assert row[int(g)] <= comparison.threshold < row[int(g) - 1]


def test_reproduce_writes_the_full_report(tmp_path):
    rep = reproduce(tmp_path, repeats=2)
    text = rep.report.read_text()
    for heading in ("## What the runs show", "## Closed-loop metrics", "## Feasibility verdicts",
                    "## Estimation of b: DE against PSO", "## Unprinted choices and why"):
        assert heading in text
    assert "9.89 <= D = 10" in text and "does not hold for its own printed numbers" in text
    assert "`reference.y_d` (paper-motor)" in text
    assert "`plant.u_max` (paper-motor-feasible)" in text
    for image in ("fig3_convergence.png", "paper-motor/fig4_control.png",
                  "paper-motor-feasible/fig7_3d.png", "paper-motor/history.csv",
                  "paper-motor/estimation.json"):
        assert (tmp_path / image).stat().st_size > 0
    est = json.loads((tmp_path / "paper-motor" / "estimation.json").read_text())
    assert set(est) >= {"x", "fun", "nfev", "nit", "method", "success", "message"}
    assert est["x"]["b"] == pytest.approx(23.0, rel=1e-9)
    metrics = json.loads((tmp_path / "paper-motor" / "metrics.json").read_text())
    assert metrics["run"]["b"] == 23.0 and metrics["run"]["b_hat_method"] == "de"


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


def test_cli_reproduce(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--repeats", "2"]) == 0
    out = capsys.readouterr().out
    assert "paper-motor: b = 23, b_hat = 23" in out and "INFEASIBLE" in out
    assert (tmp_path / "r" / "REPORT.md").exists()


def test_cli_bad_data_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u\n0,1\n1,2\n")
    assert main(["estimate", "liu-motor", "--data", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "missing column(s) y" in capsys.readouterr().err
