"""The named choices of [controller] and their codes (smcde.scenario.codes)."""

from __future__ import annotations

import pytest

import smcde
from smcde.scenario.codes import Compensation, Law, Switching, allowed_compensations


@pytest.mark.parametrize("enum", [Law, Compensation, Switching], ids=lambda e: e.__name__)
def test_each_scenario_value_maps_to_one_code_and_back(enum):
    codes = [int(m) for m in enum]
    assert codes == list(range(len(codes)))  # dense: the C template and kernel branch on them
    for member in enum:
        assert enum.of(member.key) is member
    with pytest.raises(ValueError, match="expected one of"):
        enum.of("no-such-choice")


def test_the_spellings_are_the_documented_scenario_values():
    assert Law.keys() == ("smc", "super-twisting")
    assert Switching.keys() == ("sign", "sat", "tanh")
    assert Compensation.keys() == ("none", "paper", "deadzone", "chen-ge-ren",
                                   "back-calculation", "clamping")


@pytest.mark.parametrize("comp", ["back-calculation", "clamping"])
def test_integral_compensations_need_the_super_twisting_law(comp):
    assert comp not in allowed_compensations(Law.SMC)
    assert comp in allowed_compensations(Law.SUPER_TWISTING)
    with pytest.raises(smcde.ScenarioError, match="controller.compensation"):
        smcde.scenario_from_dict({"plant": {"order": 1, "b": 1.0, "u_max": 1.0},
                                  "reference": {"y_d": "sin(t)"},
                                  "controller": {"eta": 1.0, "compensation": comp}})
