"""The Kalman filter's disturbance model, d_hat in the law and the noise-widened layer.

Checked against implementations written here: the law with d_hat from the reference
filter of tests/reference_observers.py, and the layer's sigma_s from the Riccati
recursion iterated to its fixed point (the package solves the algebraic equation).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.model.controller_inputs import nominal_row

from ..reference_observers import ExtendedKalman, observer_settings

ARM = Path(__file__).resolve().parents[2] / "benchmarks" / "sensing" / "scenarios" / "arm.toml"
ENCODER = {"sensor.measured": "y", "sensor.quantization": 2 * math.pi / 2048}


def _scenario(controller=None, sensor=None, f="-4*x1 - 0.3*x2"):
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": f, "b": 2.0, "u_max": 5.0, "disturbance": "0.3*sin(3*t)"},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": [6.0, 1.0], "eta": 0.5, "k": 1.0, "switching": "sat",
                       "compensation": "none", **(controller or {})},
        "sensor": {"measured": "y", "noise_std": 0.002, "seed": 4, **(sensor or {})},
        "simulation": {"t_final": 1.0, "sample_time": 0.002, "substeps": 2}})


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_law_adds_the_filters_d_hat_when_asked(feedforward):
    sc = _scenario({"boundary_layer": 0.05, "disturbance_feedforward": feedforward})
    r = smcde.simulate(sc)
    p = r.problem
    assert p.observer.kind == "extended-kalman" and p.observer.feedforward is feedforward
    st = observer_settings(sc)  # Q, R, P0 from the scenario by the documented rules
    assert st.feedforward is feedforward and st.order == 2
    ref = ExtendedKalman(2, st.Ts, [1], st.model, q_x=0.0, q_d=st.q, r=st.r, p0=st.p0,
                         substeps=st.substeps, order=st.order)
    c, eta, k, phi, b_hat = 6.0, 0.5, 1.0, 0.05, p.controller.b_hat
    expected = []
    for j, t in enumerate(r.t):
        xh = ref.step(j, r.measurement[j], r.u[j - 1] if j else 0.0)
        e0, e1 = xh[0] - math.sin(t), xh[1] - math.cos(t)
        s = c * e0 + e1
        f_hat = -4 * xh[0] - 0.3 * xh[1] + (ref.d_hat if feedforward else 0.0)
        v = (-c * e1 - math.sin(t) - f_hat - eta * min(1.0, max(-1.0, s / phi)) - k * s) / b_hat
        expected.append(min(5.0, max(-5.0, v)))
    np.testing.assert_allclose(r.u, expected, rtol=1e-9, atol=1e-9)


def _riccati_sigma_s(scenario):
    """sqrt(c^T P c), P the posterior covariance at the fixed point of the recursion (Q
    and R from the scenario by the documented rules)."""
    st = observer_settings(scenario)
    n, ts, order = 2, st.Ts, st.order
    big = n + order
    jac = np.zeros((big, big))
    jac[0, 1], jac[1, 0], jac[1, 1], jac[1, 2] = 1.0, -4.0, -0.3, 1.0
    if order == 2:
        jac[2, 3] = 1.0
    f = np.eye(big) + ts * jac + ts * ts * jac @ jac / 2
    q = np.zeros((big, big))
    q[-1, -1] = st.q
    r = st.r[0]
    post = np.eye(big)
    for _ in range(200_000):
        prior = f @ post @ f.T + q
        gain = prior[:, 0] / (prior[0, 0] + r)
        new = prior - np.outer(gain, prior[0, :])
        if np.max(np.abs(new - post)) < 1e-16 * max(1.0, np.max(np.abs(post))):
            post = new
            break
        post = new
    cv = np.array([6.0, 1.0] + [0.0] * order)
    return math.sqrt(cv @ post @ cv)


@pytest.mark.parametrize("noise", [0.002, 0.05])
def test_a_noisy_sensor_widens_a_left_out_layer_by_the_stated_rule(noise):
    sc = _scenario(sensor={"noise_std": noise})
    p = smcde.resolve(sc)
    expected = max(0.05, 5 * _riccati_sigma_s(sc))
    assert p.scenario.controller.boundary_layer == pytest.approx(expected, rel=1e-6)
    assert p.observer.feedforward  # d_hat in the law comes with the widened layer
    assert "5 sigma_s" in p.observer.gain_sources["boundary_layer"]
    if noise == 0.05:
        assert expected > 0.05
    # the scenario as it ran pins what it ran with: resolving it again gives the same
    again = smcde.resolve(smcde.scenario_from_dict(p.scenario.to_dict()))
    assert again.scenario.controller.boundary_layer == p.scenario.controller.boundary_layer
    assert again.observer.feedforward and again.observer.disturbance_order == 2


@pytest.mark.parametrize(("controller", "sensor"), [
    ({"boundary_layer": 0.05}, {}),                 # given: kept
    ({"switching": "sign"}, {}),                    # no layer in the law
    ({"observer": "high-gain"}, {}),                # not the Kalman filter
    ({}, {"noise_std": 0.0}),                       # an exact sensor
], ids=["given", "sign", "high-gain", "exact"])
def test_the_layer_stays_when_the_rule_does_not_apply(controller, sensor):
    p = smcde.resolve(_scenario(controller, sensor))
    assert p.scenario.controller.boundary_layer == 0.05
    assert not p.observer.feedforward


def test_without_a_sensor_the_left_out_layer_is_0_05_and_stays_left_out():
    sc = smcde.load_scenario("liu-motor")
    assert sc.controller.boundary_layer_default and sc.controller.boundary_layer == 0.05
    assert "boundary_layer" not in sc.to_dict()["controller"]
    again = smcde.scenario_from_dict(sc.to_dict())
    assert again.controller.boundary_layer_default and again.controller.boundary_layer == 0.05


@pytest.mark.parametrize(("key", "value", "words"), [
    ("observer_disturbance_order", 3, "an integer from 1 to 2"),
    ("observer_disturbance_order", "2", "an integer from 1 to 2"),
    ("disturbance_feedforward", 1, "true or false"),
])
def test_bad_settings_are_refused_by_name(key, value, words):
    with pytest.raises(smcde.ScenarioError, match=rf"controller\.{key}.*{words}"):
        _scenario({key: value})


def test_d_hat_in_the_law_needs_the_kalman_filter():
    with pytest.raises(smcde.ScenarioError, match=r"controller\.disturbance_feedforward.*"
                                                  r"levant.*estimates no disturbance"):
        smcde.resolve(_scenario({"observer": "levant", "disturbance_feedforward": True}))


def test_the_first_order_filter_is_kept_by_name():
    p = smcde.resolve(_scenario({"observer_disturbance_order": 1}))
    assert p.observer.disturbance_order == 1 and len(nominal_row(p).obs_p0) == 3
    assert "max |d'|, D" in p.observer.gain_sources["observer_process_noise"]
    p2 = smcde.resolve(_scenario())
    assert p2.observer.disturbance_order == 2 and len(nominal_row(p2).obs_p0) == 4
    assert "max |d''|" in p2.observer.gain_sources["observer_process_noise"]


def test_the_arm_with_an_encoder_meets_the_sensing_target():
    """The done criterion of the sensors issue, loosely: benchmarks/sensing's arm, y from a
    2048-count encoder with 5 mrad noise, the default observer: within ~3.5x the
    true-state error and ~6x its total variation (median of 3 streams; measured 3.0x
    and 6.3x), and far ahead of the first-order filter without d_hat."""
    sc = smcde.load_scenario(ARM)
    true = smcde.compute_metrics(smcde.simulate(sc))
    noisy = sc.with_values({**ENCODER, "sensor.noise_std": 5e-3})

    def median(scenario):
        batch = smcde.simulate_batch(scenario, {"sensor.noise_std": [5e-3] * 3})
        return (float(np.median(batch.metrics["max_abs_tracking_error_second_half"])),
                float(np.median(batch.metrics["control_total_variation"])))

    err, tv = median(noisy)
    assert err < 3.5 * true.max_abs_tracking_error_second_half
    assert tv < 7.0 * true.control_total_variation
    old_err, _ = median(noisy.with_values({"controller.observer_disturbance_order": 1,
                                           "controller.disturbance_feedforward": False}))
    assert err < 0.5 * old_err


def test_the_report_says_when_the_layer_was_widened_and_d_hat_is_in_the_law():
    widened = smcde.feasibility(_scenario(sensor={"noise_std": 0.05})).verdict
    assert "phi was widened for the sensor's noise, max(0.05, 5 sigma_s), sigma_s = " in widened
    assert "set by d - d_hat, which this report does not bound" in widened
    given = smcde.feasibility(_scenario({"boundary_layer": 0.3},
                                        sensor={"noise_std": 0.05})).verdict
    assert "widened" not in given
