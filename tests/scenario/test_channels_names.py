"""``[names]`` of a multi-input scenario: lists per channel, validated in one line each."""

from __future__ import annotations

import copy

import pytest

import smcde
from smcde.scenario.channels import channels_from_dict
from smcde.scenario.channels_names import ChannelsNamesSpec

BASE = {"plant": {"outputs": 2, "order": [2, 1], "b": [["1", "0.2"], ["0", "2"]],
                  "u_max": [1.0, 2.0]},
        "reference": {"y_d": ["sin(t)", "0.5"]},
        "controller": {"eta": [0.5, 0.4], "c": [[10.0, 1.0], [1.0]]}}
NAMES = {"states": [["q1", "q1 rate"], ["z"]], "units": [["rad", "rad/s"], ["m"]],
         "input": ["tau1", "F"], "input_unit": ["N m", "N"], "time_unit": "ms"}


def _with(names):
    data = copy.deepcopy(BASE)
    data["names"] = names
    return data


def test_names_are_read_per_channel_and_label_the_signals():
    sc = channels_from_dict(_with(NAMES))
    n = sc.names
    assert n.states == (("q1", "q1 rate"), ("z",)) and n.inputs == ("tau1", "F")
    assert n.state(0, 1, sc.offsets) == "x_2 (q1 rate) [rad/s]"
    assert n.state(1, 0, sc.offsets) == "x_3 (z) [m]"
    assert n.output_label(1) == "y_2 (z) [m]"
    assert n.input_label(0) == "u_1 (tau1) [N m]"
    assert n.time_label == "t [ms]"
    assert n.to_dict() == NAMES
    again = channels_from_dict(smcde.scenario.channels.channels_from_dict(
        _with(NAMES)).to_dict())  # the TOML round trip keeps the table
    assert again.names == n


def test_without_names_nothing_is_invented():
    sc = channels_from_dict(BASE)
    assert sc.names == ChannelsNamesSpec()
    assert sc.names.output_label(0) == "y_1" and sc.names.input_label(1) == "u_2"
    assert sc.names.state(1, 0, sc.offsets) == "x_3"


@pytest.mark.parametrize(("names", "message"), [
    ({"states": [["q1"], ["z"]]}, r"^names.states: = \[\['q1'\], \['z'\]\] is invalid: "
                                  r"expected a list of 2 lists \(one per channel\) of 2, 1 "
                                  r"strings"),
    ({"units": ["rad", "m"]}, r"^names.units: .* expected a list of 2 lists"),
    ({"input": ["tau1"]}, r"^names.input: = \['tau1'\] is invalid: expected a list of 2 "
                          r"strings, one per input u_j"),
    ({"input_unit": "N m"}, r"^names.input_unit: .* one per input u_j"),
    ({"states": [["q1", "$x"], ["z"]]}, r"^names.states\[0\]\[1\]: .*mathtext"),
    ({"time_unit": 3}, r"^names.time_unit: = 3 is invalid: expected a printable string"),
    ({"inputs": ["a", "b"]}, r"^names.inputs: unknown key; known keys: states, units"),
], ids=["states-length", "units-flat", "input-length", "input-unit-scalar", "mathtext",
        "time-unit", "unknown"])
def test_bad_names_are_one_line_errors_naming_the_key(names, message):
    with pytest.raises(smcde.ScenarioError, match=message) as caught:
        channels_from_dict(_with(names))
    assert "\n" not in str(caught.value)
