"""Scenario.with_values and Scenario.with_controller: changed copies, validated again."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError


def _data(**plant):
    base = {"order": 2, "b": 4.0, "u_max": 0.5, "f": "-a*x2", "params": {"a": 2.0}}
    base.update(plant)
    return {"plant": base, "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5},
            "simulation": {"t_final": 1.0}}


@pytest.fixture
def symmetric():
    return smcde.scenario_from_dict(_data())


@pytest.fixture
def from_toml(tmp_path, symmetric):
    # to_toml writes u_min = -u_max explicitly: the actuator is still symmetric.
    path = tmp_path / "resolved.toml"
    path.write_text(symmetric.to_toml())
    loaded = smcde.load_scenario(path)
    assert "u_min = -0.5" in path.read_text()
    return loaded


@pytest.mark.parametrize("which", ["symmetric", "from_toml"], ids=["written", "to_toml"])
def test_new_u_max_of_a_symmetric_actuator_moves_u_min(request, which):
    scenario = request.getfixturevalue(which)
    changed = scenario.with_values({"plant.u_max": 0.6})
    assert (changed.plant.u_min, changed.plant.u_max) == (-0.6, 0.6)
    assert (scenario.plant.u_min, scenario.plant.u_max) == (-0.5, 0.5)  # original unchanged


@pytest.mark.parametrize("which", ["symmetric", "from_toml"], ids=["written", "to_toml"])
def test_u_min_given_with_u_max_is_taken_as_given(request, which):
    changed = request.getfixturevalue(which).with_values({"plant.u_max": 0.6,
                                                          "plant.u_min": -0.2})
    assert (changed.plant.u_min, changed.plant.u_max) == (-0.2, 0.6)


def test_asymmetric_actuator_keeps_its_u_min(tmp_path):
    scenario = smcde.scenario_from_dict(_data(u_min=-0.3))
    assert scenario.with_values({"plant.u_max": 0.6}).plant.u_min == -0.3
    path = tmp_path / "asym.toml"
    path.write_text(scenario.to_toml())
    assert smcde.load_scenario(path).with_values({"plant.u_max": 0.6}).plant.u_min == -0.3


def test_an_actuator_made_asymmetric_stays_so(symmetric):
    asym = symmetric.with_values({"plant.u_min": -0.2})
    assert asym.with_values({"plant.u_max": 0.9}).plant.u_min == -0.2


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("plant.x0", (0.1, 0.0), (0.1, 0.0)),
        ("plant.x0", np.array([0.1, -0.2]), (0.1, -0.2)),
        ("controller.c", np.array([5.0, 1.0]), (5.0, 1.0)),
        ("controller.m", (2.0, 3.0), (2.0, 3.0)),
        ("controller.m", np.array([2, 3]), (2.0, 3.0)),  # integer array
    ],
    ids=["x0-tuple", "x0-array", "c-array", "m-tuple", "m-int-array"],
)
def test_tuples_and_arrays_are_accepted_where_toml_has_lists(symmetric, key, value, expected):
    section, name = key.split(".")
    changed = symmetric.with_values({key: value})
    got = getattr(getattr(changed, section), name)
    assert got == expected
    assert all(type(v) is float for v in got)


def test_numpy_scalar_is_accepted(symmetric):
    assert symmetric.with_values({"plant.b": np.float64(7.0)}).plant.b == 7.0


def test_wrong_length_array_is_refused_with_the_key(symmetric):
    with pytest.raises(ScenarioError, match=r"plant.x0: = \[0.1, 0.0, 0.0\] is invalid: "
                       r"expected a list of 2 finite numbers"):
        symmetric.with_values({"plant.x0": np.zeros(3) + [0.1, 0, 0]})


@pytest.mark.parametrize(
    ("key", "match"),
    [("plantb", r"plantb: expected a dotted key like 'plant.b'"),
     ("solver.b", r"solver.b: expected a dotted key like 'plant.b'")],
    ids=["no-dot", "unknown-section"],
)
def test_bad_dotted_keys_are_refused(symmetric, key, match):
    with pytest.raises(ScenarioError, match=match):
        symmetric.with_values({key: 1.0})


def test_defaulted_b_hat_follows_a_new_b(symmetric):
    assert symmetric.with_values({"plant.b": -3.0}).controller.b_hat == -3.0


def test_with_controller_gives_numeric_b_hat_and_params(symmetric):
    ran = symmetric.with_controller(3.5, {"a": 1.5})
    assert ran.controller.b_hat == 3.5 and type(ran.controller.b_hat) is float
    assert ran.controller.params == {"a": 1.5}
    assert ran.raw["controller"]["b_hat"] == 3.5
    assert ran.raw["controller"]["params"] == {"a": 1.5}
    assert ran.parsed is symmetric.parsed  # not parsed again
    assert ran.plant == symmetric.plant  # the true plant is untouched
    assert symmetric.controller.b_hat == 4.0  # the original is unchanged


def test_with_controller_on_an_estimate_scenario_writes_the_number():
    scenario = smcde.load_scenario("paper-motor-feasible")
    assert scenario.controller.b_hat == "estimate"
    ran = scenario.with_controller(np.float64(22.9), {})
    assert ran.controller.b_hat == 22.9 and type(ran.controller.b_hat) is float
    assert "b_hat = 22.9" in ran.to_toml()


def test_with_controller_sorts_params_and_keeps_with_values_working(symmetric):
    two = smcde.scenario_from_dict(_data(f="-a*x2 - z*x1", params={"z": 1.0, "a": 2.0}))
    ran = two.with_controller(4.0, {"z": 0.5, "a": 1.0})
    assert list(ran.controller.params) == ["a", "z"]
    assert ran.with_values({"plant.b": 5.0}).controller.b_hat == 4.0  # b_hat now written


@pytest.mark.parametrize(
    "b_hat", [0.0, -0.0, math.nan, math.inf, -math.inf],
    ids=["zero", "minus-zero", "nan", "inf", "minus-inf"],
)
def test_with_controller_refuses_b_hat_that_is_zero_or_not_finite(symmetric, b_hat):
    with pytest.raises(ScenarioError, match=r"controller.b_hat: = .* is invalid: expected a "
                       r"finite nonzero number"):
        symmetric.with_controller(b_hat, {})


@pytest.mark.parametrize(
    ("params", "match"),
    [({"zz": 1.0}, r"controller.params: zz: not parameters of plant.f"),
     ({"b": 1.0, "a": 1.0}, r"controller.params: b: not parameters of plant.f"),
     ({"y": 1.0, "x": 2.0}, r"controller.params: x, y: not parameters of plant.f")],
    ids=["unknown", "b-is-not-a-param", "two-sorted"],
)
def test_with_controller_refuses_unknown_parameters_naming_them(symmetric, params, match):
    with pytest.raises(ScenarioError, match=match):
        symmetric.with_controller(4.0, params)


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [("plant.b", np.int64(5), 5.0), ("plant.x0", [np.int64(1), 0], (1.0, 0.0))],
    ids=["int64-scalar", "int64-in-list"],
)
def test_numpy_integer_scalars_are_accepted(symmetric, key, value, expected):
    section, name = key.split(".")
    assert getattr(getattr(symmetric.with_values({key: value}), section), name) == expected
