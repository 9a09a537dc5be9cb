"""What `smcde tune` keeps and says (issue 19 point 4, issue 20 point 5): the tuned gains
do not worsen the untuned second half, the better of DE's best and the untuned gains is
kept, the printed run count is the number of runs simulated, and a tune where every
cost is +inf writes no tuned.toml."""

from __future__ import annotations

import importlib
import json
import re

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.studies.tune import tune

tune_module = importlib.import_module("smcde.studies.tune_cost")  # where tune runs its batches

#: The tutorial's pendulum and tuning cell (docs/tutorial.ipynb): with the cost alone
#: DE trades the second half for the transient, 0.0014 -> 0.058 (measured).
PENDULUM = {
    "name": "pendulum",
    "plant": {"order": 2, "f": "-9.81*sin(x1) - beta*x2", "params": {"beta": 0.5},
              "b": 2.0, "u_max": 4.0, "disturbance": "0.5*sin(3*t)"},
    "reference": {"y_d": "1.2*sin(2*t)", "mu": 0.01},
    "controller": {"c": [8.0, 1.0], "eta": 2.0, "m": [4.0, 4.0]},
    "simulation": {"t_final": 4.0, "sample_time": 0.001},
    "tune": {"bounds": {"c": [2.0, 20.0], "eta": [0.6, 4.0]}, "population": 8,
             "generations": 5, "weight_ise": 1.0, "weight_tv": 1e-4},  # the unscaled cost
}


def _second_half(scenario):
    """max |y - y_d| over the second half, from a run of simulate (not from tune)."""
    r = smcde.simulate(scenario)
    half = r.t >= r.t[-1] / 2
    return float(np.max(np.abs(r.y[half] - r.y_d[half])))


@pytest.fixture(scope="module")
def pendulum():
    return smcde.scenario_from_dict(PENDULUM)


def test_the_default_keeps_the_second_half_no_worse(pendulum):
    untuned = _second_half(pendulum)
    free = tune(pendulum.with_values({"tune.second_half": "free"}))
    # the criterion alone worsens the second half (the case): the check can fail;
    # the tutorial states these two numbers
    assert (round(untuned, 4), round(_second_half(free.scenario), 3)) == (0.0014, 0.058)
    result = tune(pendulum)
    assert result.scenario.tune.second_half == "no-worse"
    tuned = _second_half(result.scenario)
    assert tuned <= untuned and result.fun < result.initial_cost
    assert result.second_half[0] == pytest.approx(tuned, rel=1e-12)
    assert result.initial_second_half[0] == pytest.approx(untuned, rel=1e-12)
    assert not result.kept_untuned


def test_over_sampled_plants_no_plant_gets_worse(pendulum):
    sc = pendulum.with_values({"tune.plants": 4, "tune.vary": {"b": "uniform(1.6, 2.4)"}})
    result = tune(sc)
    assert result.second_half.shape == result.initial_second_half.shape == (4,)
    assert np.all(result.second_half <= result.initial_second_half)


@pytest.mark.parametrize("mode", ["no-worse", "free"])
def test_the_untuned_gains_are_kept_when_nothing_beats_them(pendulum, mode):
    # every c_1 in [30, 31] costs more than the untuned c_1 = 8 (measured: 0.563)
    sc = pendulum.with_values({"tune.bounds": {"c": [30.0, 31.0]}, "tune.second_half": mode})
    result = tune(sc)
    assert result.kept_untuned and result.fun == result.initial_cost
    assert min(result.history) > result.initial_cost
    assert result.x == {"c": [8.0, 1.0]} and result.scenario.controller.c == (8.0, 1.0)
    assert "the untuned gains are kept" in result.message


def test_the_printed_run_count_is_the_number_of_runs(pendulum, tmp_path, capsys,
                                                     monkeypatch):
    """70 candidates x 8 plants are 560 runs (+ the untuned and the result's), not 70."""
    simulated = []
    real = tune_module.run_variants

    def counting(problem, variants, **kwargs):
        simulated.append(len(next(iter(variants.values()))))
        return real(problem, variants, **kwargs)

    monkeypatch.setattr(tune_module, "run_variants", counting)
    sc = pendulum.with_values({"simulation.t_final": 1.0, "tune.population": 7,
                               "tune.generations": 9, "tune.plants": 8,
                               "tune.vary": {"b": "uniform(1.6, 2.4)"},
                               "tune.bounds": {"eta": [0.6, 4.0]}})
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    assert main(["tune", str(path), "--out", str(tmp_path / "t")]) == 0
    printed = capsys.readouterr().out
    kept = json.loads((tmp_path / "t" / "tune.json").read_text())["kept_untuned"]
    # DE's, the untuned gains', and the result's when it is not the untuned gains
    assert sum(simulated) == 70 * 8 + 8 + (0 if kept else 8)
    assert re.search(rf"after 9 generations: 70 gain vectors, {sum(simulated)} closed-loop "
                     r"runs \(8 plant\(s\) per gain vector\)", printed), printed
    assert re.search(r"max \|y - y_d\| over the second half \(worst of 8 plants\): "
                     r"\S+ untuned -> \S+", printed)


RUNAWAY = {"name": "runaway",
           "plant": {"order": 1, "f": "20*x1", "b": 1.0, "u_max": 0.1, "x0": [1.0]},
           "reference": {"y_d": "0"}, "controller": {"eta": 0.5},
           "simulation": {"t_final": 1.0},
           "tune": {"population": 5, "generations": 2, "bounds": {"eta": [0.1, 1.0]}}}


def test_every_cost_infinite_writes_no_tuned_toml(tmp_path, capsys):
    """x' = 20 x + u, |u| <= 0.1, x0 = 1 runs away whatever the gains (issue 20 point 5)."""
    sc = smcde.scenario_from_dict(RUNAWAY)
    with pytest.raises(smcde.SimulationError, match=r"tune: every cost is \+inf: the untuned "
                                                     r"gains and all 15 gain vectors"):
        tune(sc)
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    out = tmp_path / "t"
    assert main(["tune", str(path), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: tune: every cost is +inf")
    assert not (out / "tuned.toml").exists() and not (out / "tune.json").exists()


def test_second_half_is_validated(pendulum):
    with pytest.raises(smcde.ScenarioError, match=r"tune.second_half: = 'better' is invalid: "
                                                  r'expected "no-worse" \| "free"'):
        pendulum.with_values({"tune.second_half": "better"})
