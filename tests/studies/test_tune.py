"""Gain tuning by DE over the gains of ``[tune.bounds]``, on short scenarios."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.errors import ScenarioError
from smcde.studies.tune import tune

from ..conftest import short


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
