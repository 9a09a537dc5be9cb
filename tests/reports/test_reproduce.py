"""``smcde reproduce``: the paper's Section 4 end to end, run once for the whole module."""

from __future__ import annotations

import json

import pytest

from smcde.cli import main


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "r"
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["reproduce", "--out", str(out), "--repeats", "2"]) == 0
    return out, buffer.getvalue()


def test_cli_prints_the_verdicts(reproduced):
    _, out = reproduced
    assert "paper-motor: b = 23, b_hat = 23" in out and "INFEASIBLE" in out


def test_report_and_files(reproduced):
    tmp_path, _ = reproduced
    text = (tmp_path / "REPORT.md").read_text()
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
    comparison = json.loads((tmp_path / "comparison.json").read_text())
    assert {"summary", "threshold", "repeats", "names", "lstsq", "data", "seed"} <= set(comparison)
