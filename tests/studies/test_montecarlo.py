"""Monte-Carlo studies, end to end on short scenarios."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smcde.cli import main
from smcde.studies.montecarlo import montecarlo
from smcde.studies.sampling import parse_vary

from ..conftest import short


def test_montecarlo_is_deterministic_and_counts_successes():
    sc = short("paper-motor-feasible", 4.0, controller__b_hat=23.0)
    dists = [parse_vary("b=uniform(15,30)")]
    a = montecarlo(sc, dists, 60, rng=5)
    b = montecarlo(sc, dists, 60, rng=5)
    np.testing.assert_array_equal(a.batch.variants["plant.b"], b.batch.variants["plant.b"])
    m = a.batch.metrics
    assert a.success_rate == pytest.approx(np.mean(m["max_abs_tracking_error_second_half"]
                                                   <= sc.reference.mu))
    # with b_hat fixed at 23, plants with b well below 23 lose authority: fewer successes
    low = a.batch.variants["plant.b"] < 18
    assert m["success"][~low].mean() > m["success"][low].mean()
    assert set(a.quantiles()["rms_tracking_error"]) == {"q05", "q25", "q50", "q75", "q95"}


def test_cli_montecarlo_end_to_end(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 2.0).to_toml())
    out = tmp_path / "mc"
    assert main(["montecarlo", str(path), "--samples", "50", "--vary", "b=uniform(15,30)",
                 "--vary", "u_max=normal(0.5,0.02)", "--seed", "2", "--out", str(out)]) == 0
    assert "success rate" in capsys.readouterr().out
    rows = (out / "variants.csv").read_text().splitlines()
    assert len(rows) == 51 and rows[0].startswith("variant,plant.b,plant.u_max,")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 50 and 0 <= summary["success_rate"] <= 1
    assert (out / "histograms.png").exists() and (out / "worst_cases.png").exists()
