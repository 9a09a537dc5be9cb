"""Sensor and observer keys as batch keys: each row runs as its own scenario would."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import smcde
from smcde.errors import ScenarioError

from ..conftest import short

_KEYS = ("rms_tracking_error", "max_abs_tracking_error_second_half", "control_total_variation",
         "saturated_fraction")


def _single(scenario) -> dict:
    metrics = smcde.compute_metrics(smcde.simulate(scenario)).to_dict()
    return {k: metrics[k] for k in _KEYS}


def _encoder(observer: str):
    # quantisation only: the measurement is deterministic, so every row of a batch can
    # be compared with a single run of its own scenario (noise streams differ per row)
    return short("liu-motor", 0.6, sensor__measured="y", sensor__quantization=2e-3,
                 controller__observer=observer)


@pytest.mark.parametrize(("observer", "gain", "values"), [
    ("high-gain", "observer_epsilon", [0.01, 0.03]),
    ("levant", "observer_lipschitz", [200.0, 900.0]),
    ("extended-kalman", "observer_process_noise", [5.0, 400.0]),
    ("extended-kalman", "observer_measurement_noise", [1e-4, 3e-3]),
])
def test_an_observer_gain_as_a_batch_key_is_the_scenario_with_that_gain(observer, gain,
                                                                        values):
    sc = _encoder(observer)
    batch = smcde.simulate_batch(sc, {f"controller.{gain}": values})
    for row, value in enumerate(values):
        expected = _single(sc.with_values({f"controller.{gain}": value}))
        for key, number in expected.items():
            assert batch.metrics[key][row] == number, (gain, value, key)
    assert batch.metrics["rms_tracking_error"][0] != batch.metrics["rms_tracking_error"][1]


def test_a_sensor_column_is_the_scenario_with_that_sensor_row_for_row():
    # exact: no sensor model; the observer "none" uses the (noisy) measurement as the state
    plain = short("liu-motor", 0.6, sensor__measured="state", controller__observer="none")
    noisy = plain.with_values({"sensor.noise_std": [2e-3, 5e-2], "sensor.quantization": 1e-3})
    b = plain.plant.b
    via_scenario = smcde.simulate_batch(noisy, {"plant.b": [b, b, b]})
    via_columns = smcde.simulate_batch(plain, {
        "sensor.noise_std": [[2e-3, 5e-2]] * 3, "sensor.quantization": [1e-3] * 3})
    for key in _KEYS:
        np.testing.assert_array_equal(via_columns.metrics[key], via_scenario.metrics[key])
    # each row its own noise stream; row 0 is the single run of the scenario
    assert len(set(via_columns.metrics["control_total_variation"].tolist())) == 3
    assert via_columns.metrics["rms_tracking_error"][0] == _single(noisy)["rms_tracking_error"]
    # zero columns keep the exact sensor: the runs without a sensor, bit for bit
    zero = smcde.simulate_batch(plain, {"sensor.noise_std": [0.0, 0.0]})
    exact = smcde.simulate_batch(plain, {"plant.b": [b, b]})
    for key in _KEYS:
        np.testing.assert_array_equal(zero.metrics[key], exact.metrics[key])


@pytest.mark.parametrize(("variants", "words"), [
    ({"controller.observer_epsilon": [0.01]}, ["'extended-kalman'", "observer_epsilon",
                                               "'high-gain'"]),
    ({"controller.observer_epsilon": [-1.0]}, ["positive"]),
    ({"sensor.noise_std": [[1e-3, 1e-3]]}, ["(B,) or (B, 1)"]),
    ({"sensor.noise_std": [-1e-3]}, ["sensor.noise_std", ">= 0"]),
])
def test_bad_sensor_and_observer_columns_are_named(variants, words):
    sc = short("liu-motor", 0.2, sensor__measured="y", controller__observer="extended-kalman")
    with pytest.raises(ScenarioError) as info:
        smcde.simulate_batch(sc, variants)
    for word in words:
        assert word in str(info.value)


def test_the_scenario_of_a_noisy_variant_reruns_its_very_noise():
    sc = short("liu-motor", 0.5, sensor__measured="y", sensor__noise_std=3e-3)
    batch = smcde.simulate_batch(sc, {"sensor.noise_std": [1e-3, 4e-3, 4e-3],
                                      "plant.b": [130.0, 140.0, 150.0]})
    for i in range(3):
        again = _single(batch.scenario_of(i))
        assert again["rms_tracking_error"] == batch.metrics["rms_tracking_error"][i]
        assert again["control_total_variation"] == batch.metrics["control_total_variation"][i]
    # the controller stays the one designed for the nominal sensor
    used = ("observer_process_noise", "observer_measurement_noise")  # the filter's
    for name in used:
        assert smcde.resolve(batch.scenario_of(2)).observer.gains[name] == \
            smcde.resolve(sc).observer.gains[name]
    # a sensor column on a scenario without [sensor] keeps every state measured
    plain = short("liu-motor", 0.5)
    of = smcde.simulate_batch(plain, {"sensor.noise_std": [[1e-3, 1e-3]]}).scenario_of(0)
    assert of.sensor.measured == (1, 2) and of.sensor.stream == 0


@pytest.mark.parametrize("nominal", ["exact y", "no sensor"])
def test_the_scenario_of_a_variant_that_adds_noise_reruns_that_variant(nominal):
    """A batch that adds noise to an exactly measured nominal keeps the nominal's
    controller (its boundary layer, its observer); the scenario of the variant must
    too, or re-running it gives another run (the layer was widened, or the EKF chosen)."""
    values = {"simulation.t_final": 1.0, "controller.switching": "sat"}
    columns = {"sensor.noise_std": [0.0, 1e-2]}
    if nominal == "exact y":
        values["sensor.measured"] = "y"
        columns["controller.observer_measurement_noise"] = [1e-3, 1e-2]
    batch = smcde.simulate_batch(smcde.load_scenario("liu-motor").with_values(values),
                                 columns)
    again = smcde.compute_metrics(smcde.simulate(batch.scenario_of(1))).to_dict()
    for key in ("rms_tracking_error", "control_total_variation"):
        assert again[key] == batch.metrics[key][1], key


_CHANNEL = st.tuples(st.sampled_from([0.0, 1e-3, 2e-2]), st.sampled_from([0.0, 1e-3]),
                     st.sampled_from([0.0, -2e-3]))


@settings(max_examples=8, deadline=None)
@example(measured="state", first=(1e-3, 0.0, 0.0), second=(2e-2, 0.0, 0.0), delay=0,
         observer="extended-kalman")  # the case: two noise levels
@given(measured=st.sampled_from(["y", "state"]), first=_CHANNEL, second=_CHANNEL,
       delay=st.integers(0, 2),
       observer=st.sampled_from(["auto", "none", "finite-difference", "levant", "high-gain",
                                 "extended-kalman"]))
def test_the_written_scenario_and_scenario_of_rerun_their_run_bit_for_bit(
        measured, first, second, delay, observer):
    """The scenario.toml of an output folder, and ``scenario_of(i)``, pin every value the
    run used per channel (a per-channel noise level too: it used to be pinned as the
    largest channel's), so running them again gives the same u and x."""
    channels = [first] if measured == "y" else [first, second]
    if observer == "none" and measured == "y":
        observer = "auto"
    sc = short("liu-motor", 0.25, sensor__measured=measured,
               sensor__noise_std=[c[0] for c in channels],
               sensor__quantization=[c[1] for c in channels],
               sensor__bias=[c[2] for c in channels], sensor__delay=delay,
               controller__observer=observer)
    run = smcde.simulate(sc)
    written = smcde.scenario_from_dict(tomllib.loads(run.scenario.to_toml()))
    again = smcde.simulate(written)
    np.testing.assert_array_equal(again.u, run.u)
    np.testing.assert_array_equal(again.x, run.x)
    b = sc.plant.b
    batch = smcde.simulate_batch(sc, {"plant.b": [b, 1.05 * b]})
    for i in range(2):
        rerun = smcde.compute_metrics(smcde.simulate(batch.scenario_of(i))).to_dict()
        for key in _KEYS:
            np.testing.assert_array_equal(rerun[key], batch.metrics[key][i], err_msg=key)


def test_a_per_channel_measurement_noise_is_pinned_as_a_list_and_read_back():
    sc = short("liu-motor", 0.25, sensor__measured="state", sensor__noise_std=[1e-3, 5e-2])
    pinned = smcde.resolve(sc).scenario
    assert pinned.controller.observer_measurement_noise == (1e-3, 5e-2)
    table = tomllib.loads(pinned.to_toml())["controller"]
    assert table["observer_measurement_noise"] == [1e-3, 5e-2]
    # equal channels keep one number, as before
    same = smcde.resolve(sc.with_values({"sensor.noise_std": [2e-3, 2e-3]})).scenario
    assert same.controller.observer_measurement_noise == 2e-3
    with pytest.raises(ScenarioError, match=r"controller.observer_measurement_noise: = "
                       r"\[0.001, 0.05, 0.1\] has 3 values: expected one number, or one per "
                       r"measured channel \(2: states \[1, 2\]\)"):
        sc.with_values({"controller.observer_measurement_noise": [1e-3, 5e-2, 0.1]})
    with pytest.raises(ScenarioError, match=r"observer_measurement_noise: = \[0.001, -1\] "
                       r"is invalid: expected a list of numbers > 0"):
        sc.with_values({"controller.observer_measurement_noise": [1e-3, -1]})
