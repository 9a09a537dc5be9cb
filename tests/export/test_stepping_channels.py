"""The multi-input stepping controller (smcde.export.stepping_channels) against simulate:
fed simulate's states it returns simulate's u bit for bit (the arm, with its payload);
its faults against a second controller fed what the rule says it uses."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.export.stepping_channels import ChannelsController
from smcde.model.channels import resolve_channels

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


def _arm(t_final: float = 1.0):
    data = tomllib.loads(ARM_FILE.read_text())
    data["simulation"]["t_final"] = t_final
    return smcde.scenario_from_dict(data).with_values(
        {"plant.params.m2": 1.3, "controller.params": {"m2": 1.0}})


def _two(**controller):
    return smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 2], "b": [["1", "0.2"], ["0.1", "2"]],
                  "u_max": [1.0, 1.5], "x0": [0.0, 0.0, 0.0]},
        "reference": {"y_d": ["1", "sin(t)"]},
        "controller": {"eta": [0.5, 0.5], "c": [[1.0], [4.0, 1.0]], **controller},
        "simulation": {"t_final": 0.2}})


@pytest.mark.parametrize("given", ["scenario", "problem"])
def test_the_arm_replays_simulate_bit_for_bit(given):
    sc = _arm()
    result = smcde.simulate(sc)
    ctrl = smcde.DiscreteController(sc if given == "scenario" else result.problem)
    assert isinstance(ctrl, ChannelsController)
    assert (ctrl.outputs, ctrl.order, ctrl.sample_time) == (2, (2, 2), 0.001)
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated.any(axis=0).all()  # the replay crosses both saturations
    for k, (t, x) in enumerate(zip(result.t, result.x)):
        np.testing.assert_array_equal(ctrl.state.lambda_, result.lambda_[k])
        u = ctrl.step(float(t), x)
        np.testing.assert_array_equal(u, result.u[k])
        state = ctrl.state
        for name, logged in (("v", result.v), ("s", result.s), ("e", result.e),
                             ("delta_u", result.delta_u)):
            np.testing.assert_array_equal(getattr(state, name), logged[k])
        assert state.samples == k + 1 and state.rcond >= 1e-10
    assert ctrl.faults == 0
    ctrl.reset()
    assert ctrl.state.samples == 0 and np.all(ctrl.state.lambda_ == 0.0)
    np.testing.assert_array_equal(ctrl.step(0.0, result.x[0]), result.u[0])


def test_past_t_final_the_reference_is_evaluated_as_on_the_grid():
    short, long = _two(), _two().with_values({"simulation.t_final": 0.3})
    run = smcde.simulate(long)
    a, b = smcde.DiscreteController(short), smcde.DiscreteController(long)
    for t, x in zip(run.t, run.x):  # 0.2 s of grid, then 0.1 s past it for ``a``
        np.testing.assert_allclose(a.step(float(t), x), b.step(float(t), x), rtol=1e-13,
                                   atol=1e-15)
    np.testing.assert_allclose(a.state.lambda_, b.state.lambda_, rtol=1e-12, atol=1e-15)


def test_a_bad_reading_uses_the_last_good_one():
    run = smcde.simulate(_two())
    a, b = smcde.DiscreteController(_two()), smcde.DiscreteController(_two())
    for k, (t, x) in enumerate(zip(run.t[:60], run.x[:60])):
        bad, held = x.copy(), x.copy()
        if k == 0:  # before any good reading: y_d_i^(j) at the place of y_i^(j)
            bad[2] = np.nan
            held[2] = np.cos(0.0)
        elif k in (20, 21):  # NaN, inf, beyond the state limit
            bad[[0, 1, 2]] = np.nan, np.inf, 1e300
            held[[0, 1, 2]] = run.x[19][[0, 1, 2]]
        ua, ub = a.step(float(t), bad), b.step(float(t), held)
        np.testing.assert_array_equal(ua, ub)
        np.testing.assert_array_equal(a.state.lambda_, b.state.lambda_)
    assert (a.faults, b.faults) == (3, 0)


def test_a_singular_b_hat_holds_the_last_u_and_the_states():
    # b_hat_22 = 0.3 - min(x1, 0.3) reaches 0 once y_1 passes 0.3
    sc = _two(b_hat=[["1", "0"], ["0", "0.3 - min(x1, 0.3)"]])
    ctrl = smcde.DiscreteController(sc)
    x = np.zeros(3)
    first = ctrl.step(0.0, x)
    lam = ctrl.state.lambda_
    x[0] = 0.5
    held = ctrl.step(0.001, x)
    np.testing.assert_array_equal(held, first)
    np.testing.assert_array_equal(ctrl.state.lambda_, lam)
    assert ctrl.faults == 1 and ctrl.state.rcond < 1e-10
    assert np.all(np.isnan(ctrl.state.v))
    assert np.all(np.abs(held) <= np.array([1.0, 1.5]))
    x[0] = 0.1
    assert np.all(np.isfinite(ctrl.step(0.002, x))) and ctrl.faults == 1


@pytest.mark.parametrize(("call", "message"), [
    (lambda c: c.step(0.5, [0.0, 0.0, 0.0]), r"t = 0.5 is not the next sample t_k = k Ts = 0 s"),
    (lambda c: c.step(0.0, [0.0, 0.0]), r"measurement = \[0.0, 0.0\] must be 3 numbers "
                                        r"\(x_1..x_3, channel by channel\)"),
    (lambda c: c.step(0.0, "abc"), r"measurement = 'abc' must be 3 numbers"),
], ids=["time", "length", "not numbers"])
def test_bad_calls_are_one_line_errors(call, message):
    with pytest.raises(smcde.ScenarioError, match=message) as caught:
        call(smcde.DiscreteController(_two()))
    assert "\n" not in str(caught.value)


def test_the_stream_log_is_refused_for_many_inputs():
    with pytest.raises(smcde.ScenarioError, match=r"^log = 't.csv': the stream log "
                       r"of smcde.DiscreteController is not built for multi-input scenarios "
                       r"\(plant.outputs = 2\)"):
        smcde.DiscreteController(_two(), log=Path("t.csv"))


def test_a_single_input_problem_still_gets_the_single_input_controller():
    sc = smcde.load_scenario("paper-motor").with_values({"controller.b_hat": 23.0})
    assert type(smcde.DiscreteController(sc)) is smcde.DiscreteController
    assert isinstance(smcde.DiscreteController(resolve_channels(_two())), ChannelsController)
