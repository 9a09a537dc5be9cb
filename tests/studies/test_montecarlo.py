"""Monte-Carlo studies and gain tuning, end to end on short scenarios."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.errors import ScenarioError
from smcde.studies.montecarlo import montecarlo
from smcde.studies.sampling import parse_vary
from smcde.studies.tune import tune

from ..conftest import short


@pytest.mark.parametrize(
    ("text", "key", "kind"),
    [("b=uniform(15,30)", "plant.b", "uniform"), ("u_max=normal(0.43, 0.02)", "plant.u_max",
                                                   "normal"),
     ("controller.eta=loguniform(5,20)", "controller.eta", "loguniform")],
)
def test_parse_vary(text, key, kind):
    d = parse_vary(text)
    assert (d.key, d.kind) == (key, kind)


@pytest.mark.parametrize(
    ("text", "match"),
    [("b=uniform(30,15)", "lo < hi"), ("bb=uniform(1,2)", "did you mean 'b'"),
     ("b=gauss(1,2)", "unknown distribution"), ("b=uniform(1)", "two finite numbers"),
     ("b", "expected KEY=uniform"), ("c=uniform(1,2)", "cannot be varied")],
)
def test_parse_vary_refuses_bad_text(text, match):
    with pytest.raises(ScenarioError, match=match):
        parse_vary(text)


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


def _tunable(t_final=1.0):
    return short("paper-motor-feasible", t_final, controller__b_hat=23.0,
                 controller__switching="sat", tune__population=10, tune__generations=8,
                 tune__bounds={"c": [2.0, 30.0], "eta": [10.0, 16.0]})


def test_tune_improves_the_cost_and_records_gains():
    result = tune(_tunable())
    assert result.fun <= result.initial_cost
    assert set(result.x) == {"c", "eta"} and result.x["c"][-1] == 1.0
    assert result.scenario.controller.eta == pytest.approx(result.x["eta"])
    assert len(result.history) == result.nit + 1 and np.all(np.diff(result.history) <= 0)
    assert result.nfev == 10 * 9


def test_tune_over_sampled_plants():
    sc = _tunable().with_values({"tune.plants": 3, "tune.vary": {"b": "uniform(20, 26)"}})
    result = tune(sc)
    assert result.nfev == 10 * 9 and np.isfinite(result.fun)


def test_tune_needs_bounds():
    with pytest.raises(ScenarioError, match="tune.bounds: no gain to tune"):
        tune(short("liu-motor", 0.5))


def test_cli_tune_end_to_end(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(_tunable().to_toml())
    out = tmp_path / "t"
    assert main(["tune", str(path), "--out", str(out)]) == 0
    assert "cost" in capsys.readouterr().out
    tuned = smcde.load_scenario(out / "tuned.toml")
    assert tuned.controller.eta != 10.5
    for name in ("tune.json", "tune_history.csv", "before_after.png"):
        assert (out / name).stat().st_size > 0


def test_tune_cost_uses_the_estimated_f_parameters():
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 1.0, "controller.b_hat": "estimate",
        "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
        "tune.population": 6, "tune.generations": 2, "tune.bounds": {"eta": [10.0, 15.0]}})
    result = tune(sc)
    r = smcde.simulate(sc)
    expected = np.sum(r.tracking_error**2) * 1e-3 + 1e-4 * np.sum(np.abs(np.diff(r.u)))
    assert result.initial_cost == pytest.approx(expected, rel=1e-9)
