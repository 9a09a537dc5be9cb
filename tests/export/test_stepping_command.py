"""DiscreteController with reference.source = "command": fed the command, it replays simulate."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.export.stepping import DiscreteController

PLANT = {"order": 2, "f": "-x2", "b": 2.0, "u_max": 5.0, "x0": [0.1, 0.0]}


def _scenario(reference=None, sensor=None, **controller):
    data = {"plant": PLANT,
            "reference": reference or {"source": "command", "command": "0.5*sign(sin(3*t))",
                                       "filter_bandwidth": 25.0, "rate_limit": 3.0},
            "controller": {"eta": 0.5, "c": [10.0, 1.0], **controller},
            "simulation": {"t_final": 1.0, "sample_time": 0.001}}
    if sensor:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


CASES = {"paper-sat": {"compensation": "paper", "switching": "sat"},
         "st-back-calculation": {"law": "super-twisting", "compensation": "back-calculation"},
         "implicit": {"discretization": "implicit", "compensation": "paper"},
         # both blocks at the end of z: the disturbance estimate's, then the filter's
         "implicit-estimate": {"discretization": "implicit", "compensation": "paper",
                               "disturbance_estimate": "one-sample"},
         "chen-ge-ren-tanh": {"compensation": "chen-ge-ren", "switching": "tanh"}}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_fed_the_command_it_replays_simulate_bit_for_bit(case):
    result = smcde.simulate(_scenario(**CASES[case]))
    commands = result.problem.reference.commands
    ctrl = DiscreteController(result.problem)
    assert ctrl.commanded
    got = {"u": [], "v": [], "s": [], "lam": [], "yd": []}
    for k, t in enumerate(result.t):
        got["lam"].append(ctrl.state.lambda_)
        ctrl.step(float(t), result.x[k], command=float(commands[k]))
        state = ctrl.state
        for key in ("u", "v", "s"):
            got[key].append(getattr(state, key))
        got["yd"].append(state.reference)
    np.testing.assert_array_equal(got["u"], result.u)
    np.testing.assert_array_equal(got["v"], result.v)
    np.testing.assert_array_equal(got["s"], result.s)
    np.testing.assert_array_equal(np.array(got["lam"]), result.lambda_)
    np.testing.assert_array_equal(np.array(got["yd"]), result.reference)
    assert ctrl.faults == ctrl.command_faults == 0


def test_with_a_sensor_and_an_observer_it_replays_simulate_bit_for_bit():
    sc = _scenario(sensor={"measured": [1], "noise_std": [1e-4], "seed": 3},
                   observer="high-gain", switching="sat")
    result = smcde.simulate(sc)
    ctrl = DiscreteController(result.problem)
    u = [ctrl.step(float(t), result.measurement[k], command=result.problem.reference.commands[k])
         for k, t in enumerate(result.t)]
    np.testing.assert_array_equal(u, result.u)


def _plant_loop(ctrl, commands, ts, x0, substeps=10):
    """x'' = -x' + 2 u with u held, integrated here by RK4; the controller fed commands."""
    x, out = np.array(x0, dtype=float), []
    h = ts / substeps
    for k, r in enumerate(commands):
        out.append(x[0])
        u = ctrl.step(k * ts, x, command=r)

        def rhs(s, u=u):
            return np.array([s[1], -s[1] + 2.0 * u])
        for _ in range(substeps):
            k1 = rhs(x)
            k2 = rhs(x + h / 2 * k1)
            k3 = rhs(x + h / 2 * k2)
            k4 = rhs(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(out)


def test_a_square_wave_the_scenario_never_saw_is_tracked_after_each_step():
    # the scenario's command is a sine; the caller sends a square wave instead
    sc = smcde.scenario_from_dict({
        "plant": {**PLANT, "u_max": 50.0},
        "reference": {"source": "command", "command": "0.2*sin(t)", "filter_bandwidth": 20.0},
        "controller": {"eta": 3.0, "k": 5.0, "c": [10.0, 1.0], "switching": "sat"},
        "simulation": {"t_final": 1.0, "sample_time": 0.001}})
    ctrl = DiscreteController(sc)
    t = np.arange(4000) * 0.001
    square = np.where((t // 1.0) % 2 == 0, 0.3, -0.3)
    y = _plant_loop(ctrl, square, 0.001, [0.1, 0.0])  # beyond t_final: no table needed
    for edge in (0.0, 1.0, 2.0, 3.0):
        window = (t > edge + 0.8) & (t < edge + 0.999)
        assert np.max(np.abs(y[window] - square[window])) < 0.01


def test_bad_commands_are_held_and_counted():
    sc = _scenario(reference={"source": "command", "command": "0.5", "filter_bandwidth": 25.0,
                              "command_min": -1.0, "command_max": 1.0})
    good, bad = DiscreteController(sc), DiscreteController(sc)
    x = np.array([0.1, 0.0])
    sent = [0.5, np.nan, 2.0, np.inf, 0.5, -np.inf, 0.7]
    held = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.7]
    for k, (r_bad, r_good) in enumerate(zip(sent, held)):
        assert bad.step(k * 0.001, x, command=r_bad) == good.step(k * 0.001, x, command=r_good)
    assert bad.command_faults == bad.faults == 4 and good.faults == 0
    np.testing.assert_array_equal(bad.state.reference, good.state.reference)


def test_a_caller_may_pass_y_d_and_its_derivatives_instead():
    sc = smcde.scenario_from_dict({"plant": PLANT, "reference": {"y_d": "0.3*sin(2*t)"},
                                   "controller": {"eta": 0.5, "c": [10.0, 1.0]},
                                   "simulation": {"t_final": 0.2, "sample_time": 0.001}})
    result = smcde.simulate(sc)
    ctrl = DiscreteController(sc)
    u = [ctrl.step(float(t), result.x[k], reference=result.reference[k])
         for k, t in enumerate(result.t)]
    np.testing.assert_array_equal(u, result.u)
    commanded = DiscreteController(_scenario())
    before = commanded._z.copy()
    commanded.step(0.0, [0.1, 0.0], reference=[0.2, 0.0, 0.0])
    offset = commanded._filter.offset
    np.testing.assert_array_equal(commanded._z[offset:], before[offset:])  # filter unmoved


def test_a_bad_reference_uses_the_last_good_one_every_entry():
    sc = smcde.scenario_from_dict({"plant": PLANT, "reference": {"y_d": "0.3*sin(2*t)"},
                                   "controller": {"eta": 0.5, "c": [10.0, 1.0]},
                                   "simulation": {"t_final": 0.2, "sample_time": 0.001}})
    bad, good = DiscreteController(sc), DiscreteController(sc)
    x = [0.1, 0.0]
    first = np.array([0.2, 0.1, 0.0])
    sent = [[np.nan, 0.3, 0.1], first, [0.5, np.inf, 0.0], [0.5, 0.0, np.nan], [0.3, 0.0, 0.0]]
    held = [np.zeros(3), first, first, first, [0.3, 0.0, 0.0]]
    for k, (r_bad, r_good) in enumerate(zip(sent, held)):
        assert bad.step(k * 0.001, x, reference=r_bad) == \
            good.step(k * 0.001, x, reference=r_good), k
        np.testing.assert_array_equal(bad.state.reference, np.asarray(r_good, dtype=float))
    assert bad.reference_faults == bad.faults == 3 and good.faults == 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({}, r"command is required"),
    ({"command": "high"}, r"command = 'high' must be one number"),
    ({"command": [0.1, 0.2]}, r"must be one number"),
    ({"command": 0.1, "reference": [0.0, 0.0, 0.0]}, r"not both"),
    ({"reference": [0.0, 0.0]}, r"reference = \[0.0, 0.0\] must be 3 numbers"),
], ids=["missing", "text", "two", "both", "short-reference"])
def test_bad_commands_are_refused_with_one_line_errors(kwargs, match):
    with pytest.raises(smcde.ScenarioError, match=match):
        DiscreteController(_scenario()).step(0.0, [0.0, 0.0], **kwargs)


def test_a_command_is_refused_where_the_scenario_takes_none():
    sc = _scenario(reference={"y_d": "0"})
    with pytest.raises(smcde.ScenarioError, match=r"is for reference.source = \"command\""):
        DiscreteController(sc).step(0.0, [0.0, 0.0], command=0.1)


def test_evaluate_takes_the_command_and_changes_nothing():
    ctrl = DiscreteController(_scenario())
    ctrl.step(0.0, [0.1, 0.0], command=0.5)
    states = ctrl._z.copy()
    signals, after = ctrl.evaluate(1, [0.1, 0.01], states, command=0.5)
    np.testing.assert_array_equal(ctrl._z, states)  # the controller itself did not move
    u = ctrl.step(0.001, [0.1, 0.01], command=0.5)
    assert signals["u"] == u
    np.testing.assert_array_equal(after, ctrl._z)
    with pytest.raises(smcde.ScenarioError, match=r"then the reference filter's"):
        ctrl.evaluate(0, [0.0, 0.0], np.zeros(3), command=0.5)
