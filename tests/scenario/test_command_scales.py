"""The scale checks of a reference.source = "command" scenario: the sensor's refusals and
the ScaleWarnings an expression reference gets, against the command's range (max |r| on
the run's grid, or the stated command_min/max) and the filter's derivative estimates."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.errors import ScaleWarning, ScenarioError
from smcde.scenario.value_checks import command_scales

T = sp.Symbol("t", real=True)


def commanded(reference=None, sensor=None, plant=None):
    """A maglev-like loop in metres: the command a 1e-4 m square wave, w = 20 rad/s."""
    data = {"plant": {"order": 2, "f": "1960*x1", "b": 20.0, "u_min": -3.0, "u_max": 3.0,
                      "x0": [0.0, 0.0], **(plant or {})},
            "reference": {"source": "command", "command": "1e-4*sign(sin(2*t))",
                          "filter_bandwidth": 20.0, "mu": 1e-5, **(reference or {})},
            "controller": {"c": [100.0, 1.0], "eta": 1.0, "switching": "sat"},
            "simulation": {"t_final": 1.0, "sample_time": 1e-3}}
    if sensor is not None:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


def _warned(**parts):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        commanded(**parts)
    return [str(w.message) for w in caught if issubclass(w.category, ScaleWarning)]


def test_the_scales_are_the_command_range_and_the_filter_estimates():
    # written here: y's scale max |r|, then w D, w^2 D (D the span), the limits capping
    # y_d' (rate) and y_d'' (acceleration), w x the previous one above
    r = 0.3 * sp.sin(T) + 0.1  # on [0, 5]: about 0.4 at pi/2, -0.2 at 3 pi/2
    t = np.round(np.linspace(0, 500, 501)) * 0.01
    values = 0.3 * np.sin(t) + 0.1
    reach, span = np.max(np.abs(values)), np.ptp(values)
    got = command_scales(r, 5.0, 0.01, 3, 8.0)
    np.testing.assert_allclose(got.scales, [reach, 8 * span, 64 * span, 512 * span],
                               rtol=1e-12)
    limited = command_scales(r, 5.0, 0.01, 3, 8.0, rate_limit=0.5, accel_limit=2.0)
    np.testing.assert_allclose(limited.scales, [reach, 0.5, 2.0, 16.0], rtol=1e-12)
    assert "reference.rate_limit" in limited.sources[1]
    assert "reference.accel_limit" in limited.sources[2]
    stated = command_scales(r, 5.0, 0.01, 1, 8.0, low=-2.0, high=1.0)
    np.testing.assert_allclose(stated.scales, [2.0, 8 * 3.0], rtol=1e-12)
    assert "stated range" in stated.sources[0]
    assert command_scales(1 / T, 5.0, 0.01, 1, 8.0) is None  # not finite at t = 0


def test_the_command_scenario_as_written_warns_of_nothing():
    assert _warned(sensor={"measured": "y", "noise_std": 1e-6}) == []


@pytest.mark.parametrize(("key", "bad", "fine"), [
    ("quantization", 4.88e-5, 4.88e-6),  # 0.49 and 0.049 of the 1e-4 m command
    ("noise_std", 2e-5, 5e-6),
    ("bias", -3e-5, 5e-6)], ids=["quantization", "noise", "bias"])
def test_a_sensor_error_large_against_the_command_range_is_warned_of(key, bad, fine):
    shown = _warned(sensor={"measured": "y", key: bad})
    assert len(shown) == 1 and shown[0].startswith(f"sensor.{key} = {bad!r}")
    assert "max |r| = 0.0001 on the run's grid" in shown[0]
    assert _warned(sensor={"measured": "y", key: fine}) == []


def test_the_stated_command_range_is_the_signal_range_when_wider():
    sensor = {"measured": "y", "noise_std": 2e-5}
    assert _warned(sensor=sensor, reference={"command_min": -1e-3, "command_max": 1e-3}) == []
    shown = _warned(sensor=sensor, reference={"command_min": -1.5e-4, "command_max": 1.5e-4})
    assert len(shown) == 1 and "the stated range of the command" in shown[0]


def test_a_derivative_channel_is_measured_against_the_filter_estimate():
    # x_2 ~ y_d': w D = 20 x 2e-4 = 4e-3 m/s, or the rate limit when smaller
    sensor = {"measured": "state", "noise_std": [1e-6, 2e-4]}
    assert _warned(sensor=sensor) == []
    shown = _warned(sensor=sensor, reference={"rate_limit": 1e-3})
    assert len(shown) == 1 and shown[0].startswith("sensor.noise_std")
    assert "x_2" in shown[0] and "reference.rate_limit" in shown[0]


def test_mu_off_the_command_range_is_warned_of():
    shown = _warned(reference={"mu": 0.01})
    assert len(shown) == 1 and shown[0].startswith("reference.mu = 0.01")
    assert "max |r| = 0.0001" in shown[0]


def test_a_limit_far_beyond_what_the_filtered_command_needs_is_warned_of():
    shown = _warned(plant={"u_min": -3e5, "u_max": 3e5})
    assert len(shown) == 1 and shown[0].startswith("plant.u_max = 300000")
    assert "y_d^(2)" in shown[0] and "w x the estimate of y_d^(1)" in shown[0]


def test_an_absurd_sensor_value_is_refused_against_the_command_range():
    with pytest.raises(ScenarioError, match=r"sensor\.noise_std: = 1\.0 is invalid: expected "
                                            r"at most 1000 x the scale of the measured x_1, "
                                            r"i\.e\. <= 0\.1 \(its scale 0\.0001 is the "
                                            r"largest of max \|r\| = 0\.0001"):
        commanded(sensor={"measured": "y", "noise_std": 1.0})


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_a_step_through_the_filter_stays_within_the_derivative_estimates(n):
    # the claim behind w^i D: the filter's own arithmetic (sampled exactly) fed a step
    from smcde.control.reference_filter import reference_filter, run_filter
    w, span = 10.0, 2.0
    commands = np.r_[np.full(5, -1.0), np.full(3000, 1.0)]
    table, _ = run_filter(reference_filter(n, w, 1e-3), commands)
    peaks = np.max(np.abs(table), axis=0)
    for i in range(1, n + 1):
        assert peaks[i] <= w**i * span * (1 + 1e-9), (i, peaks[i] / (w**i * span))
    # and not far above: y_d' peaks at w D max h, h = (w t)^n e^(-w t) / n! (0.11 at n = 12)
    assert peaks[1] >= 0.1 * w * span
