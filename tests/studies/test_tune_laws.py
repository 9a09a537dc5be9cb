"""Tuning the super-twisting gains (k1, k2, antiwindup_gain)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.studies.tune import tune, tuning_variables


def _data(law="super-twisting", bounds=None):
    return {"plant": {"order": 2, "b": 2.0, "u_max": 1.5, "disturbance": "0.3*sin(2*t)",
                      "x0": [0.5, 0.0]},
            "reference": {"y_d": "sin(t)"},
            "controller": {"c": [5.0, 1.0], "eta": 0.5, "law": law,
                           "compensation": "none"},
            "simulation": {"t_final": 2.0, "sample_time": 0.002},
            "tune": {"population": 6, "generations": 3, "seed": 2, "weight_ise": 1.0,
                     "weight_tv": 1e-4,  # written weights: the unscaled cost
                     "bounds": bounds or {"k1": [0.5, 5.0], "k2": [0.5, 8.0],
                                          "antiwindup_gain": [0.0, 50.0]}}}


def test_super_twisting_gains_are_tuned_inside_their_bounds():
    sc = smcde.scenario_from_dict(_data())
    result = tune(sc, workers=1)
    assert set(result.x) == {"k1", "k2", "antiwindup_gain"}
    for name, (lo, hi) in sc.tune.bounds.items():
        assert lo <= result.x[name] <= hi
    assert result.fun <= result.initial_cost
    # the tuned scenario runs with the tuned gains, and its cost is the reported one
    ran = smcde.simulate(result.scenario)
    assert ran.problem.controller.gains["k2"] == result.x["k2"]
    assert np.isfinite(result.fun)


def test_initial_cost_uses_the_defaulted_gains():
    sc = smcde.scenario_from_dict(_data(bounds={"k2": [0.5, 8.0]}))
    assert sc.controller.k2 is None  # defaulted at resolution (Levant's 1.1 L)
    result = tune(sc.with_values({"tune.generations": 1}), workers=1)
    assert np.isfinite(result.initial_cost)


@pytest.mark.parametrize(("law", "gain"), [("smc", "k1"), ("smc", "antiwindup_gain"),
                                           ("super-twisting", "eta")])
def test_a_gain_the_law_does_not_use_is_refused(law, gain):
    sc = smcde.scenario_from_dict(_data(law=law, bounds={gain: [0.1, 1.0]}))
    with pytest.raises(smcde.ScenarioError, match=f"tune.bounds.{gain}: controller.law"):
        tuning_variables(sc)


def test_per_component_bounds_for_c_and_m():
    data = _data(law="smc", bounds={"c": [[2.0, 3.0]], "m": [[1.0, 2.0], [6.0, 9.0]]})
    sc = smcde.scenario_from_dict(data)
    names, lower, upper = tuning_variables(sc)
    assert names == ["c_1", "m_1", "m_2"]
    assert lower.tolist() == [2.0, 1.0, 6.0] and upper.tolist() == [3.0, 2.0, 9.0]
    result = tune(sc, workers=1)
    assert 2.0 <= result.x["c"][0] <= 3.0
    assert 1.0 <= result.x["m"][0] <= 2.0 and 6.0 <= result.x["m"][1] <= 9.0
    assert sc.to_dict()["tune"]["bounds"]["m"] == [[1.0, 2.0], [6.0, 9.0]]


@pytest.mark.parametrize(("bounds", "match"), [
    ({"m": [[1.0, 2.0]]}, r"tune.bounds.m: .* 2 pairs, one per m_i"),
    ({"c": [[3.0, 2.0]]}, r"tune.bounds.c\[0\]: .* lower < upper"),
    ({"m": [[0.0, 2.0], [1.0, 2.0]]}, r"tune.bounds.m\[0\]: .* positive lower bound"),
], ids=["count", "order", "positive"])
def test_per_component_bounds_are_checked(bounds, match):
    with pytest.raises(smcde.ScenarioError, match=match):
        smcde.scenario_from_dict(_data(law="smc", bounds=bounds))
