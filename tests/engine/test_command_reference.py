"""reference.source = "command": simulate and batches run the controller's reference filter."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.control.reference_filter import reference_filter, run_filter
from smcde.engine.batch import BATCH_METRICS
from smcde.scenario.serialise import scenario_dict

PLANT = {"order": 2, "f": "-x2", "b": 2.0, "u_max": 5.0, "x0": [0.0, 0.0]}
SIM = {"t_final": 1.0, "sample_time": 0.001}


def _scenario(reference, **controller):
    return smcde.scenario_from_dict({"plant": PLANT, "reference": reference,
                                     "controller": {"eta": 0.5, "c": [10.0, 1.0], **controller},
                                     "simulation": SIM})


def _equal(a, b):
    for name in ("x", "reference", "e", "s", "v", "u", "delta_u", "lambda_", "w", "xi"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_source_expression_written_out_is_the_default_bit_for_bit():
    default = smcde.simulate(_scenario({"y_d": "0.5*sin(3*t)"}, compensation="paper"))
    written = smcde.simulate(_scenario({"y_d": "0.5*sin(3*t)", "source": "expression"},
                                       compensation="paper"))
    _equal(default, written)
    assert scenario_dict(written.scenario)["reference"] == {"y_d": "0.5*sin(3*t)",
                                                                 "mu": 0.01}


def test_command_runs_the_filter_inside_the_loop():
    sc = _scenario({"source": "command", "command": "0.5*sign(sin(4*t))",
                    "filter_bandwidth": 30.0}, compensation="none")
    result = smcde.simulate(sc)
    problem = result.problem
    t = np.arange(1001) * 0.001
    table, faults = run_filter(reference_filter(2, 30.0, 0.001, low=-1e6, high=1e6),
                               0.5 * np.sign(np.sin(4 * t)))
    np.testing.assert_array_equal(result.reference, table)
    assert faults == problem.reference.faults == 0
    # no compensation: e = y - y_d with the y_d the law computed inside the loop, so the
    # loop's filter gave the table's numbers to the bit
    np.testing.assert_array_equal(result.e, result.y - result.y_d)
    assert scenario_dict(sc)["reference"] == {
        "mu": 0.01, "source": "command", "command": "0.5*sign(sin(4*t))",
        "filter_bandwidth": 30.0}


def test_a_square_wave_command_is_tracked_after_each_step():
    sc = smcde.scenario_from_dict({
        "plant": {**PLANT, "u_max": 50.0}, "reference": {"source": "command",
                                                        "filter_bandwidth": 20.0,
                                      "command": "0.3*sign(sin(pi*t))", "mu": 0.01},
        "controller": {"eta": 3.0, "k": 5.0, "c": [10.0, 1.0], "switching": "sat"},
        "simulation": {"t_final": 4.0, "sample_time": 0.001}})
    result = smcde.simulate(sc)
    t, y = result.t, result.y
    command = 0.3 * np.sign(np.sin(np.pi * t))
    for edge in (1.0, 2.0, 3.0):  # settled 0.8 s after each step of the command
        window = (t > edge + 0.8) & (t < edge + 0.999)
        assert np.max(np.abs(y[window] - command[window])) < 0.01


def test_a_batch_runs_the_command_path_as_simulate_does():
    sc = _scenario({"source": "command", "command": "0.4*sin(2*t)", "filter_bandwidth": 15.0,
                    "rate_limit": 0.5}, compensation="paper")
    etas = np.array([0.3, 0.5, 0.8])
    batch = smcde.simulate_batch(sc, {"controller.eta": etas})
    for i, eta in enumerate(etas):
        one = smcde.compute_metrics(smcde.simulate(sc.with_values({"controller.eta": eta})))
        for name in ("rms_tracking_error", "max_abs_tracking_error",
                     "control_total_variation"):
            assert name in BATCH_METRICS
            assert batch.metrics[name][i] == getattr(one, name), name


def test_bad_commands_are_held_and_counted_in_the_run():
    sc = _scenario({"source": "command", "command": "log(0.5 - t) + 1", "filter_bandwidth": 20.0,
                    "command_min": -2.0, "command_max": 2.0})
    result = smcde.simulate(sc)
    with np.errstate(all="ignore"):
        commands = np.log(0.5 - result.t) + 1
    bad = ~(np.abs(commands) <= 2.0)  # below -2 from t = 0.5 - e^-3, then NaN
    assert result.problem.reference.faults == np.count_nonzero(bad) > 500
    assert np.all(np.isfinite(result.x))
    first = np.flatnonzero(bad)[0]
    held = commands.copy()
    held[first:] = commands[first - 1]  # the last good command, held
    table, _ = run_filter(reference_filter(2, 20.0, 0.001, low=-2.0, high=2.0), held)
    np.testing.assert_array_equal(result.reference, table)


@pytest.mark.parametrize(("reference", "match"), [
    ({"source": "commanded", "y_d": "0"}, r"reference.source: = 'commanded' is invalid: "
                                          r"expected \"expression\" or \"command\""),
    ({"y_d": "0", "filter_bandwidth": 3.0}, r"reference.filter_bandwidth: is used only with "
                                             r"reference.source = \"command\""),
    ({"source": "command", "command": "1"}, r"reference.filter_bandwidth: is required"),
    ({"source": "command", "filter_bandwidth": 3.0}, r"reference.command: is required"),
    ({"source": "command", "command": "1", "filter_bandwidth": -3.0},
     r"reference.filter_bandwidth: = -3.0 is invalid: expected a positive number of rad/s"),
    ({"source": "command", "command": "1", "filter_bandwidth": 3.0, "rate_limit": 0},
     r"reference.rate_limit: = 0 is invalid: expected a positive number"),
    ({"source": "command", "command": "1", "filter_bandwidth": 3.0, "command_min": 2.0,
      "command_max": 1.0}, r"reference.command_max: = 1.0 is invalid: expected a number "
                           r"above reference.command_min = 2.0"),
    ({"source": "command", "command": "x1", "filter_bandwidth": 3.0}, r"reference.command"),
    ({"source": "command", "command": "1", "filter_bandwidth": 3.0, "y_d": "t"},
     r"reference.y_d: is not used with reference.source = \"command\""),
], ids=["source", "key-without-command", "no-bandwidth", "no-command", "bandwidth",
        "rate", "range", "state-in-command", "y_d-with-command"])
def test_bad_reference_keys_are_one_line_errors(reference, match):
    with pytest.raises(smcde.ScenarioError, match=match):
        _scenario(reference)
