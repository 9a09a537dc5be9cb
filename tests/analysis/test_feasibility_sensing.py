"""The feasibility report with a [sensor]: what it bounds, and what it says it does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde

from ..conftest import short

Q = 2 * math.pi / 2048  # a 2048-count encoder


def _liu(**sensor) -> smcde.Scenario:
    return short("liu-motor", 20.0, **{f"sensor__{k}": v for k, v in sensor.items()})


def test_without_a_sensor_the_report_is_the_exact_state_one():
    rep = smcde.feasibility(short("liu-motor", 20.0))
    assert rep.sensing_exact and rep.sensing_fits and rep.classification == "FEASIBLE"
    assert rep.sensed_band_error_bound == rep.band_error_bound
    assert "[sensor]" not in rep.verdict


@pytest.mark.parametrize(("order", "c", "weights"), [
    # n = 2, y only: x_hat_2 = (y_k - y_{k-1}) / Ts
    (2, [10.0, 1.0], lambda ts: [10.0 + 1 / ts, -1 / ts]),
    # n = 3, y only: x_hat_3 = (y_k - 2 y_{k-1} + y_{k-2}) / Ts^2
    (3, [25.0, 10.0, 1.0], lambda ts: [25 + 10 / ts + 1 / ts**2, -10 / ts - 2 / ts**2,
                                       1 / ts**2]),
])
def test_finite_differences_of_a_quantised_y_give_the_written_out_bound(order, c, weights):
    name = "liu-motor" if order == 2 else "third-order"
    sc = short(name, 5.0, sensor__measured="y", sensor__quantization=Q,
               sensor__bias=0.01, controller__observer="finite-difference",
               controller__c=c)
    rep = smcde.feasibility(sc)
    w = np.array(weights(sc.simulation.sample_time))
    # rounding: q / 2 per sample; the bias reaches s through the lag-0 sum only
    assert rep.sensing_s_error == pytest.approx(Q / 2 * np.sum(np.abs(w)) + 0.01 * abs(w.sum()),
                                                rel=1e-12)
    assert rep.sensing_s_error_bounded


@pytest.mark.parametrize("observer", ["none", "finite-difference"])
def test_the_sensor_bound_holds_along_a_run(observer):
    measured = "state" if observer == "none" else "y"
    sc = short("liu-motor", 4.0, sensor__measured=measured, sensor__quantization=Q,
               sensor__bias=2e-3, controller__observer=observer)
    rep, run = smcde.feasibility(sc), smcde.simulate(sc)
    c = np.array(sc.controller.c)
    gap = np.abs((run.x_hat - run.x) @ c)[2:]  # after the differences' first samples
    assert gap.max() <= rep.sensing_s_error * (1 + 1e-9)
    assert gap.max() > 0.2 * rep.sensing_s_error  # and the bound is not loose by orders


def test_gaussian_noise_is_counted_at_three_sigma_and_guarantees_nothing():
    sc = _liu(measured="state", noise_std=1e-3)
    sc = sc.with_values({"controller.observer": "none"})
    rep = smcde.feasibility(sc)
    c = np.array(sc.controller.c)
    assert rep.sensing_s_error == pytest.approx(3 * 1e-3 * np.linalg.norm(c), rel=1e-12)
    assert not rep.sensing_s_error_bounded and not rep.sensing_fits
    assert rep.classification == "NOT GUARANTEED" and "99.7 %" in rep.verdict
    run = smcde.simulate(sc.with_values({"simulation.t_final": 4.0}))
    gap = np.abs((run.x_hat - run.x) @ c)
    assert np.mean(gap > rep.sensing_s_error) < 0.01


@pytest.mark.parametrize(("sensor", "says"), [
    ({"measured": "y", "noise_std": 5e-3}, "an estimation error of a model-based observer"),
    ({"measured": "y", "quantization": Q, "delay": 2}, "a delay of 2 samples"),
])
def test_what_the_report_cannot_bound_it_says(sensor, says):
    sc = _liu(**sensor)
    if "delay" in sensor:
        sc = sc.with_values({"controller.observer": "finite-difference"})
    rep = smcde.feasibility(sc)
    assert rep.sensing_s_error is None and not rep.sensing_fits
    assert rep.classification == "NOT GUARANTEED"
    assert f"this report does not bound {says}" in rep.verdict
    assert rep.to_dict()["sensing_fits"] is False
