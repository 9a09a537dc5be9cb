"""Scenario loading and validation: defaults, built-ins, and error messages."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError

from ..conftest import MINIMAL


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_builtin_loads_and_describes_itself():
    names = smcde.builtin_scenarios()
    assert {"paper-motor", "paper-motor-feasible", "liu-motor", "third-order"} <= set(names)
    for name, description in names.items():
        scenario = smcde.load_scenario(name)
        assert scenario.name == name
        assert description


def test_paper_motor_is_section_4_as_printed():
    p = smcde.load_scenario("paper-motor").plant
    assert (p.b, p.u_max, p.u_min, p.disturbance, p.f) == (23.0, 0.43, -0.43, "10*sin(t)", "0")


def test_defaults_are_resolved(tmp_path):
    sc = smcde.load_scenario(write(tmp_path, MINIMAL))
    assert sc.plant.u_min == -1.0
    assert sc.plant.x0 == (0.0, 0.0)
    assert sc.plant.disturbance_bound is None
    assert sc.controller.c == (10.0, 1.0)
    assert sc.controller.m == (5.0, 5.0)
    assert sc.controller.b_hat == 4.0  # default: the estimate equals b
    assert sc.controller.switching == "sign" and sc.controller.compensation == "paper"
    assert sc.simulation.n_samples == 20001


def test_resolved_toml_round_trips(tmp_path):
    original = smcde.load_scenario("liu-motor")
    again = smcde.load_scenario(write(tmp_path, original.to_toml()))
    assert again.to_dict() == original.to_dict()


def test_with_values_rederives_defaults(tmp_path):
    sc = smcde.load_scenario(write(tmp_path, MINIMAL))  # b_hat and u_min defaulted
    changed = sc.with_values({"plant.b": -5.0, "plant.u_max": 2.0})
    assert changed.controller.b_hat == -5.0 and changed.plant.u_min == -2.0
    with pytest.raises(ScenarioError, match="plant.b.x"):
        sc.with_values({"plant.b.x": 1.0})


def test_with_values_revalidates():
    sc = smcde.load_scenario("paper-motor")
    assert sc.with_values({"plant.b": 20.0}).plant.b == 20.0
    with pytest.raises(ScenarioError, match="plant.b"):
        sc.with_values({"plant.b": 0.0})


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"plant": {"uMax": 1}}, r"plant.uMax: unknown key; did you mean 'u_max'\?"),
        ({"controler": {}}, r"controler: unknown top-level key; did you mean 'controller'\?"),
        ({"plant": {"b": "big"}}, r"plant.b: = 'big' is invalid: expected a finite nonzero"),
        ({"plant": {"b": 0}}, r"plant.b: = 0 is invalid"),
        ({"plant": {"u_max": -1}}, r"plant.u_max: = -1 needs plant.u_min: without it the "
                                   r"actuator is symmetric, \[-u_max, u_max\]"),
        ({"plant": {"u_min": 1.5}}, "plant.u_min: = 1.5 is not below plant.u_max = 1: "
                                    "expected u_min < u_max"),
        ({"plant": {"u_min": 1.0}}, "plant.u_min: = 1 is not below plant.u_max = 1"),
        ({"plant": {"x0": [0, 0, 0]}}, "plant.x0: .* expected a list of 2 .*plant.order = 2"),
        ({"plant": {"order": 0}}, "plant.order: = 0 is invalid: expected an integer from 1"),
        ({"plant": {"f": "x1.real"}}, "plant.f: attribute access"),
        ({"reference": {"y_d": "x1"}}, "reference.y_d: state 'x1' is not allowed"),
        ({"controller": {"c": [1.0, 2.0]}}, "last coefficient c_n must be 1"),
        ({"controller": {"m": [5.0, -1.0]}}, "controller.m: .* positive numbers"),
        ({"controller": {"switching": "sgn"}}, r"controller.switching: .*did you mean 'sign'"),
        ({"controller": {"auxiliary": True}},
         "controller.auxiliary: was replaced by controller.compensation"),
        ({"controller": {"compensation": "yes"}},
         'controller.compensation: .* "none" \\| "paper"'),
        ({"controller": {"law": "smc", "compensation": "clamping"}},
         'controller.compensation: .*for law = "smc"'),
        ({"controller": {"law": "twisting"}}, "controller.law: .*did you mean 'super-twisting'"),
        ({"controller": {"law": "super-twisting", "compensation": "back-calculation",
                         "antiwindup_gain": 0}}, "controller.antiwindup_gain: .*positive"),
        ({"controller": {"k2": -1.0}}, "controller.k2: .* >= 0"),
        ({"simulation": {"sample_time": 0.003}}, r"whole multiple \(at least 1\) of sample_time"),
        ({"simulation": {"t_final": 100.00005}}, "whole multiple"),
        ({"simulation": {"sample_time": 1e19}}, "whole multiple"),
        ({"plant": {"b": 10**400}}, "plant.b: .* expected a finite nonzero"),
        ({"plant": {"params": {"b": 1.0}}}, "plant.params.b"),
        ({"simulation": {"substeps": 0}}, "simulation.substeps"),
    ],
    ids=lambda v: str(v)[:30],
)
def test_bad_values_name_key_value_and_expectation(patch, match):
    import tomllib
    data = tomllib.loads(MINIMAL)
    for section, values in patch.items():
        data.setdefault(section, {}).update(values)
    with pytest.raises(ScenarioError, match=match):
        smcde.scenario_from_dict(data)


def test_non_hurwitz_surface_is_rejected_with_roots():
    # c = [10, 1, 1, 1]: s^3 + s^2 + s + 10 has a right-half-plane pair (numpy.roots).
    roots = np.roots([1.0, 1.0, 1.0, 10.0])
    assert np.sum(roots.real > 0) == 2
    data = {"plant": {"order": 4, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "0"},
            "controller": {"eta": 1.0, "c": [10.0, 1.0, 1.0, 1.0]}}
    with pytest.raises(ScenarioError, match=r"controller.c: = \[10.0, 1.0, 1.0, 1.0\] is not "
                       r"Hurwitz: roots .*must have a negative real part") as info:
        smcde.scenario_from_dict(data)
    assert f"{roots.real.max():.4g}" in str(info.value)


def test_all_problems_are_reported_together():
    data = {"plant": {"order": 2, "b": 0, "u_max": -1, "oops": 1},
            "reference": {"y_d": "foo(t)"}, "controller": {}}
    with pytest.raises(ScenarioError) as info:
        smcde.scenario_from_dict(data, source="mine.toml")
    keys = {p.key for p in info.value.problems}
    assert {"plant.b", "plant.u_max", "plant.oops", "reference.y_d", "controller.eta"} <= keys
    assert str(info.value).startswith("invalid scenario mine.toml:")


def test_missing_file_or_name_is_explained():
    with pytest.raises(ScenarioError, match="neither a file nor a built-in.*did you mean "
                       "'paper-motor'"):
        smcde.load_scenario("paper-moter")


def test_invalid_toml_is_explained(tmp_path):
    with pytest.raises(ScenarioError, match="not valid TOML"):
        smcde.load_scenario(write(tmp_path, "[plant\norder = 2"))


def test_parameters_are_declared_in_plant_params(tmp_path):
    text = MINIMAL.replace("b = 4.0", 'b = 4.0\nf = "-a*x2"') + "[plant.params]\na = 2.0\n"
    assert smcde.load_scenario(write(tmp_path, text)).plant.params == {"a": 2.0}
    undeclared = MINIMAL.replace("b = 4.0", 'b = 4.0\nf = "-a*x2"')
    with pytest.raises(ScenarioError, match="plant.f: unknown name 'a'"):
        smcde.load_scenario(write(tmp_path, undeclared, "u.toml"))
    reserved = MINIMAL + "[plant.params]\nsin = 1.0\n"
    with pytest.raises(ScenarioError, match="plant.params.sin"):
        smcde.load_scenario(write(tmp_path, reserved, "r.toml"))
