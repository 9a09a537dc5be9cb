"""Sensor outliers (``sensor.outlier_probability``, ``sensor.outlier_std``).

The samples hit and the errors added are predicted here from the rule the module
docstring of smcde.control.sensor states, with SplitMix64 written in plain Python.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde

MASK = (1 << 64) - 1


def _splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def _key(seed: int, stream: int) -> int:
    return _splitmix64(_splitmix64(seed) ^ _splitmix64(stream))


def _hash(key: int, sample: int, channel: int) -> int:
    return _splitmix64(key ^ _splitmix64(sample * 64 + channel))


def _uniform(key, sample, channel):
    return (_hash(key, sample, channel) >> 11) * 2.0 ** -53


def _gaussian(key, sample, channel):
    h1 = _hash(key, sample, channel)
    h2 = _splitmix64(h1)
    u1 = ((h1 >> 11) + 1.0) * 2.0 ** -53
    u2 = (h2 >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def _scenario(**sensor):
    values = {"simulation.t_final": 2.0, "sensor.measured": "state",
              "controller.observer": "finite-difference",
              **{f"sensor.{k}": v for k, v in sensor.items()}}
    return smcde.load_scenario("liu-motor").with_values(values)


def test_the_outliers_are_the_samples_and_errors_of_the_stated_rule():
    p, std, seed = 0.03, 0.4, 7
    r = smcde.simulate(_scenario(outlier_probability=p, outlier_std=std, seed=seed))
    key = _key(seed, 0)
    expected = np.array(r.x, copy=True)
    hits = 0
    for k in range(len(r.t)):
        for c in range(2):
            if _uniform(key, k, c + 16) < p:
                expected[k, c] = r.x[k, c] + std * _gaussian(key, k, c + 32)
                hits += 1
    np.testing.assert_array_equal(r.measurement, expected)
    count = 2 * len(r.t)
    assert abs(hits - p * count) < 4 * math.sqrt(p * (1 - p) * count)
    errors = (r.measurement - r.x)[r.measurement != r.x]
    assert len(errors) == hits and 0.7 * std < np.std(errors) < 1.3 * std


def test_outliers_hurt_and_the_report_does_not_bound_them():
    clean = smcde.simulate(_scenario(noise_std=1e-4))
    dirty = smcde.simulate(_scenario(noise_std=1e-4, outlier_probability=0.01,
                                     outlier_std=0.5))
    assert np.array_equal(clean.x[0], dirty.x[0])
    m = [smcde.compute_metrics(r) for r in (clean, dirty)]
    assert m[1].max_abs_tracking_error_second_half > m[0].max_abs_tracking_error_second_half
    text = smcde.feasibility(dirty.problem.scenario).verdict
    assert "does not bound outliers (probability 0.01, std 0.5)" in text


@pytest.mark.parametrize(("values", "words"), [
    ({"outlier_probability": 1.5, "outlier_std": 1.0}, r"sensor\.outlier_probability.*"
                                                       r"a probability from 0 to 1"),
    ({"outlier_probability": 0.1}, r"sensor\.outlier_std.*a number > 0 for "
                                   r"outlier_probability = 0\.1"),
    ({"outlier_std": -1.0}, r"sensor\.outlier_std.*a number >= 0"),
])
def test_bad_outlier_keys_are_refused_by_name(values, words):
    with pytest.raises(smcde.ScenarioError, match=words):
        _scenario(**values)


def test_an_outlier_makes_the_sensor_inexact_and_the_default_observer_a_filter():
    sc = smcde.load_scenario("liu-motor").with_values(
        {"sensor.measured": "state", "sensor.outlier_probability": 0.01,
         "sensor.outlier_std": 1.0})
    assert not sc.sensor.exact
    assert smcde.resolve(sc).observer.kind == "extended-kalman"
