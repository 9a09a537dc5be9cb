"""Multi-input scenarios: the dispatch on plant.outputs, the per-channel keys and their
one-line errors, and the definitions."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.scenario.channels import ChannelsScenario, channels_from_dict, many_inputs
from smcde.scenario.expressions import state_symbols


def _data(**changes) -> dict:
    data = {"plant": {"outputs": 2, "order": [2, 1], "b": [["1 + 0.1*cos(x1)", "0.2"],
                                                          ["0", "k2"]],
                      "u_max": [1.0, 2.0], "f": ["-x2", "-x3"], "params": {"k2": 2.0}},
            "reference": {"y_d": ["sin(t)", "0.5"]},
            "controller": {"eta": [0.5, 0.4], "c": [[10.0, 1.0], [1.0]],
                           "params": {"k2": 1.8}}}
    for dotted, value in changes.items():
        section, _, key = dotted.partition(".")
        if value is None:
            data[section].pop(key)
        else:
            data[section][key] = value
    return data


def test_the_form_decides_the_path():
    assert isinstance(smcde.scenario_from_dict(_data()), ChannelsScenario)
    one = {"plant": {"outputs": 1, "order": [1], "b": [["2"]], "u_max": [1.0]},
           "reference": {"y_d": ["0"]}, "controller": {"eta": [0.1]}}
    assert isinstance(smcde.scenario_from_dict(one), ChannelsScenario)
    single = {"plant": {"order": 1, "b": 2.0, "u_max": 1.0}, "reference": {"y_d": "0"},
              "controller": {"eta": 0.1}}
    assert not many_inputs(single)
    marked = copy.deepcopy(single)
    marked["plant"]["outputs"] = 1  # the single-input form with outputs = 1: today's path
    a, b = smcde.scenario_from_dict(single), smcde.scenario_from_dict(marked)
    assert isinstance(b, smcde.Scenario) and (a.plant, a.controller) == (b.plant, b.controller)
    short = {"simulation.t_final": 0.05}
    np.testing.assert_array_equal(smcde.simulate(a.with_values(short)).x,
                                  smcde.simulate(b.with_values(short)).x)


def test_defaults_and_values():
    sc = smcde.scenario_from_dict(_data())
    assert sc.outputs == 2 and sc.order == (2, 1) and sc.states == 3
    assert sc.offsets == (0, 2)
    assert sc.u_min == (-1.0, -2.0) and sc.mu == (0.01, 0.01) and sc.k == (0.0, 0.0)
    assert sc.boundary_layer == (0.05, 0.05) and sc.m == ((5.0, 5.0), (5.0,))
    assert sc.b_hat == sc.b  # default: plant.b, evaluated at [controller.params]
    assert sc.x0 == (0.0, 0.0, 0.0)
    assert sc.switching == "sign" and sc.compensation == "paper"
    assert sc.controller_params == {"k2": 1.8}
    assert smcde.scenario_from_dict(sc.to_dict()) == sc


def test_definitions_are_substituted_in_order():
    data = _data()
    data["plant"]["definitions"] = {"q": "2*x1 + k2", "r": "q*x3"}
    data["plant"]["f"] = ["-r", "q"]
    data["plant"]["b"][0][1] = "0.1*r"
    sc = smcde.scenario_from_dict(data)
    x1, _, x3 = state_symbols(3)
    k2 = sp.Symbol("k2", real=True)
    assert sp.simplify(sc.parsed["f"][0] - (-(2 * x1 + k2) * x3)) == 0
    assert sp.simplify(sc.parsed["f"][1] - (2 * x1 + k2)) == 0
    assert sp.simplify(sc.parsed["b"][0][1] - 0.1 * (2 * x1 + k2) * x3) == 0


BAD = {
    "outputs zero": ({"plant.outputs": 0}, r"plant.outputs: = 0 is invalid: expected an "
                     r"integer from 1 to 12"),
    "order length": ({"plant.order": [2]}, r"plant.order: = \[2\] is invalid: expected a "
                     r"list of 2 integers from 1 to 12, one per channel \(plant.outputs = 2; "
                     r"got 1 value\)"),
    "u_max length": ({"plant.u_max": [1.0, 2.0, 3.0]}, r"plant.u_max: .* got 3 values"),
    "eta scalar": ({"controller.eta": 0.5}, r"controller.eta: = 0.5 is invalid: expected a "
                   r"list of 2 .*not a list"),
    "eta negative": ({"controller.eta": [0.5, -1.0]}, r"controller.eta\[1\]: = -1.0 is "
                     r"invalid: expected a number >= 0"),
    "b not square": ({"plant.b": [["1", "0"], ["0"]]}, r"plant.b: .* expected a 2 x 2 list "
                     r"of lists of expressions .*got 2 rows of lengths \[2, 1\]"),
    "b_hat not square": ({"controller.b_hat": [["1", "0", "0"], ["0", "1", "0"]]},
                         r"controller.b_hat: .*expected a 2 x 2 list"),
    "b of t": ({"plant.b": [["1", "t"], ["0", "1"]]}, r"plant.b\[0\]: .* expressions of the "
               r"states and \[plant.params\] \(not of t\)"),
    "c row length": ({"controller.c": [[10.0, 1.0], [2.0, 1.0]]}, r"controller.c\[1\]: .* "
                     r"expected a list of 1 positive numbers \(c_1..c_n of channel 2"),
    "c not hurwitz": ({"controller.c": [[-1.0, 1.0], [1.0]]}, r"controller.c\[0\]"),
    "x0 length": ({"plant.x0": [0.0, 0.0]}, r"plant.x0: .* a list of 3 finite numbers"),
    "super-twisting without k1": ({"controller.law": "super-twisting"}, r"controller.k1: is "
                                  r"required for super-twisting with many inputs"),
    "deadzone without its threshold": ({"controller.compensation": "deadzone"},
                                       r"controller.deadzone: is required for compensation "
                                       r"= \"deadzone\""),
    "clamping with smc": ({"controller.compensation": "clamping"}, r"controller.compensation:"
                          r" .*\(for law = \"smc\"\)"),
    "unknown f name": ({"plant.f": ["-y", "0"]}, r"plant.f\[0\]"),
    "limits crossed": ({"plant.u_min": [2.0, -1.0]}, r"plant.u_min\[0\]"),
}


@pytest.mark.parametrize(("changes", "message"), list(BAD.values()), ids=list(BAD))
def test_bad_values_are_named(changes, message):
    with pytest.raises(smcde.ScenarioError, match=message):
        channels_from_dict(_data(**changes))


@pytest.mark.parametrize("section", ["sensor", "actuator", "montecarlo"])
def test_tables_not_built_for_many_inputs_are_refused(section):
    data = _data()
    data[section] = {}
    with pytest.raises(smcde.ScenarioError, match=rf"^{section}: \[{section}\] is not built "
                       "for multi-input scenarios yet"):
        smcde.scenario_from_dict(data)


def test_a_definition_name_may_not_shadow_a_parameter():
    data = _data()
    data["plant"]["definitions"] = {"k2": "x1"}
    with pytest.raises(smcde.ScenarioError, match=r"plant.definitions.k2: .* a new name"):
        smcde.scenario_from_dict(data)


def test_single_input_outputs_must_be_one():
    data = {"plant": {"order": 1, "b": 2.0, "u_max": 1.0, "outputs": 1.0},
            "reference": {"y_d": "0"}, "controller": {"eta": 0.1}}
    with pytest.raises(smcde.ScenarioError, match=r"plant.outputs: = 1.0 is invalid"):
        smcde.scenario_from_dict(data)


def test_with_values_validates_again():
    sc = smcde.scenario_from_dict(_data())
    changed = sc.with_values({"plant.u_max": (3.0, 4.0), "plant.params.k2": 2.5,
                              "simulation.t_final": 1.0})
    assert changed.u_max == (3.0, 4.0) and changed.u_min == (-3.0, -4.0)
    assert changed.params == {"k2": 2.5} and changed.simulation.t_final == 1.0
    assert sc.u_max == (1.0, 2.0)  # the original is unchanged
    with pytest.raises(smcde.ScenarioError, match=r"plant.u_max: .*got 1 value"):
        sc.with_values({"plant.u_max": [1.0]})
    with pytest.raises(smcde.ScenarioError, match=r"sensor.noise_std: expected a dotted key"):
        sc.with_values({"sensor.noise_std": 0.1})


def test_a_matrix_b_without_outputs_asks_for_it():
    data = _data()
    del data["plant"]["outputs"]
    with pytest.raises(smcde.ScenarioError, match=r"^plant.outputs: is required with a "
                       r"matrix plant.b"):
        smcde.scenario_from_dict(data)


def test_the_state_limit_defaults_to_the_largest_channel_default():
    # the single-input rule per channel: 1e6 x max(mu_i, max |y_d_i^(j)|, j < n_i)
    data = _data()
    data["reference"] = {"y_d": ["2*sin(t)", "1e-3*sin(t)"], "mu": [0.01, 1e-5]}
    data["simulation"] = {"t_final": 2.0}
    sc = smcde.scenario_from_dict(data)
    assert sc.simulation.state_limit == pytest.approx(2e6)
    data["simulation"]["state_limit"] = 50.0
    assert smcde.scenario_from_dict(data).simulation.state_limit == 50.0


def test_a_reference_not_finite_on_the_grid_is_named_by_channel():
    data = _data()
    data["reference"]["y_d"] = ["sin(t)", "1/(t - 0.5)"]
    data["simulation"] = {"t_final": 1.0}
    with pytest.raises(smcde.ScenarioError, match=r"reference.y_d\[1\]"):
        smcde.scenario_from_dict(data)
