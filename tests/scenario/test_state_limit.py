"""The default divergence limit follows the plant's scale (issue 28, point 3).

``simulation.state_limit``, when absent, is 1e6 times the largest of reference.mu and
max |y_d^(i-1)| over the run's grid (i = 1..n); written here from the derivatives
computed by hand, not by smcde's own grid code.
"""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.errors import SimulationError
from smcde.scenario.load import scenario_from_dict


def _data(y_d="sin(t)", mu=0.01, **simulation):
    return {"plant": {"order": 2, "b": 1.0, "u_max": 10.0, "x0": [0.0, 0.0]},
            "controller": {"eta": 1.0, "c": [5.0, 1.0]},
            "reference": {"y_d": y_d, "mu": mu},
            "simulation": {"t_final": 2.0, "sample_time": 0.001, **simulation}}


def test_a_unit_scale_reference_keeps_the_old_limit():
    assert scenario_from_dict(_data()).simulation.state_limit == 1e6


@pytest.mark.parametrize(("y_d", "mu"), [("2e-3*sin(3*t)", 1e-5), ("4e4*cos(0.5*t)", 10.0),
                                          ("1e-6", 1e-7)])
def test_the_default_is_a_million_times_the_signals_scale(y_d, mu):
    t = np.arange(2001) * 1e-3
    amplitude, rate = float(y_d.split("*")[0]), {"2e-3*sin(3*t)": 3.0, "4e4*cos(0.5*t)": 0.5,
                                                 "1e-6": 0.0}[y_d]
    if y_d == "1e-6":
        scale = max(mu, 1e-6)
    elif "sin" in y_d:
        scale = max(mu, np.max(np.abs(amplitude * np.sin(rate * t))),
                    np.max(np.abs(amplitude * rate * np.cos(rate * t))))
    else:
        scale = max(mu, np.max(np.abs(amplitude * np.cos(rate * t))),
                    np.max(np.abs(amplitude * rate * np.sin(rate * t))))
    sc = scenario_from_dict(_data(y_d, mu))
    assert sc.simulation.state_limit == pytest.approx(1e6 * scale, rel=1e-12)


def test_a_written_limit_is_kept():
    assert scenario_from_dict(_data("2e-3*sin(t)", 1e-5, state_limit=5.0)
                              ).simulation.state_limit == 5.0


def test_a_micrometre_plant_that_diverges_is_stopped_at_its_own_scale():
    # an unstable plant and b_hat of the wrong sign: the state runs away; a millimetre
    # reference is stopped near 1e6 x 2e-3 = 2e3, long before the absolute 1e6 stops it
    data = _data("2e-3*sin(t)", 1e-5)
    data["plant"]["f"] = "4*x1"
    data["controller"]["b_hat"] = -1.0
    data["simulation"]["t_final"] = 20.0
    scaled = scenario_from_dict(data)
    absolute = scenario_from_dict({**data, "simulation": {**data["simulation"],
                                                          "state_limit": 1e6}})
    with pytest.raises(SimulationError, match=r"simulation.state_limit = 2000\b") as s:
        smcde.simulate(scaled)
    with pytest.raises(SimulationError, match=r"simulation.state_limit = 1e\+06") as a:
        smcde.simulate(absolute)
    at = [float(str(e.value).split("t = ")[1].split(" s")[0]) for e in (s, a)]
    assert at[0] < at[1]


def test_the_stepping_controller_treats_a_reading_beyond_the_scaled_limit_as_a_fault():
    sc = scenario_from_dict(_data("2e-3*sin(t)", 1e-5))
    ctrl = smcde.DiscreteController(smcde.resolve(sc))
    ctrl.step(0.0, [0.0, 0.0])
    ctrl.step(1e-3, [1e4, 0.0])  # 1e4 m: beyond 2e3, below the absolute 1e6
    assert ctrl.faults == 1


def test_a_command_s_limit_follows_the_command_s_range():
    data = {"plant": {"order": 2, "f": "-x2", "b": 2.0, "u_max": 4.0, "x0": [0.0, 0.0]},
            "reference": {"source": "command", "command": "2e-3*sign(sin(3*t))",
                          "filter_bandwidth": 25.0, "mu": 1e-5},
            "controller": {"eta": 0.5, "c": [10.0, 1.0]},
            "simulation": {"t_final": 0.8, "sample_time": 0.001}}
    sc = scenario_from_dict(data)
    assert sc.simulation.state_limit == pytest.approx(1e6 * 2e-3, rel=1e-12)
    # and the command range a fault is judged by defaults to +-that limit
    problem = smcde.resolve(sc)
    assert problem.reference.filter.high == pytest.approx(2e3, rel=1e-12)
