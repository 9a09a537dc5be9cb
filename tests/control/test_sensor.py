"""The sensor of [sensor] in the loop: exactness, noise, bias, quantisation, delay, streams."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.control.sensor import gaussian, noise_keys

from ..conftest import short


def _noisy(**sensor):
    return short("liu-motor", 2.0, **{f"sensor__{k}": v for k, v in sensor.items()})


@pytest.mark.parametrize("name", ["paper-motor-feasible", "third-order"])
def test_an_exact_full_state_sensor_is_the_run_without_one(name):
    plain = short(name, 1.0, controller__b_hat=23.0) if name.startswith("paper") \
        else short(name, 1.0)
    sensed = plain.with_values({"sensor.measured": "state"})
    a, b = smcde.simulate(plain), smcde.simulate(sensed)
    assert b.problem.observer.kind == "none" and a.measurement is None
    for key in ("x", "u", "v", "s", "e", "lambda_", "w", "xi"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    np.testing.assert_array_equal(b.measurement, a.x)
    np.testing.assert_array_equal(b.x_hat, a.x)


def test_noise_and_bias_follow_the_sensor_model():
    sigma, bias = 0.01, 0.05
    r = smcde.simulate(_noisy(measured="y", noise_std=sigma, bias=bias, seed=11))
    residual = r.measurement[:, 0] - r.x[:, 0] - bias
    count = len(residual)
    assert abs(residual.mean()) < 4 * sigma / np.sqrt(count)
    assert residual.std() == pytest.approx(sigma, rel=0.05)
    # consecutive samples are independent draws
    assert abs(np.corrcoef(residual[1:], residual[:-1])[0, 1]) < 4 / np.sqrt(count)


def test_quantization_rounds_to_the_step():
    q = 2 * np.pi / 2048  # a 2048-count encoder
    r = smcde.simulate(_noisy(measured="y", quantization=q))
    expected = q * np.floor(r.x[:, 0] / q + 0.5)
    np.testing.assert_array_equal(r.measurement[:, 0], expected)
    assert np.max(np.abs(r.measurement[:, 0] - r.x[:, 0])) <= q / 2 + 1e-15


def test_delay_delivers_the_value_taken_delay_samples_earlier():
    r = smcde.simulate(_noisy(measured="state", delay=3))
    assert r.problem.observer.kind == "extended-kalman"  # "auto": not exact any more
    np.testing.assert_array_equal(r.measurement[3:], r.x[:-3])
    np.testing.assert_array_equal(r.measurement[:3], np.repeat(r.x[:1], 3, axis=0))


def test_the_noise_is_a_stream_of_the_seed_and_the_variant():
    a = smcde.simulate(_noisy(noise_std=1e-3, seed=5))
    b = smcde.simulate(_noisy(noise_std=1e-3, seed=5))
    c = smcde.simulate(_noisy(noise_std=1e-3, seed=6))
    np.testing.assert_array_equal(a.measurement, b.measurement)
    assert not np.array_equal(a.measurement, c.measurement)
    keys = noise_keys(5, 1000)
    assert len(set(keys.tolist())) == 1000 and keys.dtype == np.uint64
    assert int(keys[0]) == int(noise_keys(5, 1)[0])  # a run is variant 0 of its batch
    # a batch of identical plants: each variant its own stream, variant 0 the single run's
    batch = smcde.simulate_batch(a.problem, {"plant.b": np.full(4, a.problem.plant.b)})
    rms = batch.metrics["rms_tracking_error"]
    assert rms[0] == pytest.approx(smcde.compute_metrics(a).rms_tracking_error, rel=1e-12)
    assert len(set(rms.tolist())) == 4


def test_the_counter_gaussian_is_standard_normal():
    key = noise_keys(1, 1)[0]
    values = np.array([gaussian(key, k, c) for k in range(5000) for c in range(4)])
    assert abs(values.mean()) < 4 / np.sqrt(values.size)
    assert values.std() == pytest.approx(1.0, rel=0.03)
    assert np.mean(values ** 4) == pytest.approx(3.0, rel=0.1)  # Gaussian tails


def test_trajectory_csv_and_metrics_carry_the_sensor(tmp_path):
    r = smcde.simulate(_noisy(measured="y", noise_std=1e-3, quantization=1e-3))
    r.to_csv(tmp_path / "trajectory.csv")
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[-3:] == ["meas_1", "xhat_1", "xhat_2"]
    sensing = smcde.compute_metrics(r).to_dict()["sensing"]
    assert sensing["measured"] == [1] and sensing["observer"] == "extended-kalman"
    assert len(sensing["max_abs_estimation_error_second_half"]) == 2
    assert "sensing" not in smcde.compute_metrics(smcde.simulate(short("liu-motor"))).to_dict()


def test_the_stepping_controller_fed_the_logged_measurements_computes_the_same_u():
    r = smcde.simulate(_noisy(measured="y", noise_std=2e-3, quantization=1e-3, delay=1))
    ctrl = smcde.DiscreteController(r.problem)
    assert ctrl.measured == (1,)
    u = [ctrl.step(k * ctrl.sample_time, meas) for k, meas in enumerate(r.measurement)]
    np.testing.assert_array_equal(u, r.u)


def test_the_default_observer_beats_finite_differences_widely_with_an_encoder():
    """The benchmark's ordering on one case, loosely: liu-motor (n = 2), y only, a
    2048-count encoder with 5 mrad noise."""
    base = short("liu-motor", 6.0)
    encoder = {"sensor.measured": "y", "sensor.noise_std": 5e-3,
               "sensor.quantization": 2 * np.pi / 2048}
    metrics = {}
    for observer in ("auto", "finite-difference"):
        r = smcde.simulate(base.with_values({**encoder, "controller.observer": observer}))
        metrics[observer] = smcde.compute_metrics(r)
    auto, fd = metrics["auto"], metrics["finite-difference"]
    assert auto.sensing["observer"] == "extended-kalman"
    assert auto.max_abs_tracking_error_second_half < 0.1 * fd.max_abs_tracking_error_second_half
    assert auto.control_total_variation < 0.5 * fd.control_total_variation
    true = smcde.compute_metrics(smcde.simulate(base))
    assert auto.max_abs_tracking_error_second_half < 6 * true.max_abs_tracking_error_second_half
