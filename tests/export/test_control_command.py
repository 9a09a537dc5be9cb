"""python-control with reference.source = "command": the command is the loop's input."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.export.control_interop import to_control

control = pytest.importorskip("control")


def _scenario(sensor=None):
    data = {"plant": {"order": 2, "f": "-x2", "b": 2.0, "u_max": 4.0, "x0": [0.1, 0.0]},
            "reference": {"source": "command", "command": "0.5*sign(sin(6*t))",
                          "filter_bandwidth": 25.0, "rate_limit": 3.0},
            "controller": {"eta": 0.8, "c": [8.0, 1.0], "switching": "tanh",
                           "compensation": "paper"},
            "simulation": {"t_final": 0.3, "sample_time": 0.001}}
    if sensor:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


@pytest.mark.parametrize("sensor", [None, {"measured": [1], "noise_std": [1e-4], "seed": 1}],
                         ids=["exact", "high-gain"])
def test_the_closed_loop_fed_the_command_reproduces_simulate(sensor):
    sc = _scenario(sensor)
    if sensor:
        sc = sc.with_values({"controller.observer": "high-gain"})
    r = smcde.simulate(sc)
    m = to_control(r.problem)
    assert m.command_names == ("command_1",)
    assert m.controller.input_labels[-1] == "command_1"
    assert m.controller_states[-5:] == ("command_held", "command_faults", "filter_started",
                                        "limiter_p", "limiter_q")
    out = control.input_output_response(m.closed_loop, T=m.problem.t,
                                        U=m.problem.reference.commands[None, :], X0=m.x0)
    y = np.asarray(out.outputs)
    n = r.problem.order
    np.testing.assert_array_equal(y[n], r.u)
    np.testing.assert_array_equal(y[:n].T, r.x)
