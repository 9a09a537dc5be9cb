"""Step-response metrics (smcde.engine.step_response) against analytic responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.engine.step_response import constant_from, step_metrics

T = np.linspace(0.0, 20.0, 200001)


def test_first_order_response():
    m = step_metrics(T, 2.0 * (1 - np.exp(-T)), np.full_like(T, 2.0), 0.02)
    # 10 % -> 90 %: ln 9; |y - 2| <= 0.02 from t = ln(100)
    assert m["rise_time"] == pytest.approx(math.log(9.0), abs=2e-4)
    assert m["settling_time"] == pytest.approx(math.log(100.0), abs=2e-4)
    assert m["overshoot"] == 0.0 and m["target"] == 2.0 and m["start"] == 0.0


def test_underdamped_second_order_overshoot():
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta**2)
                                      * np.sin(wd * T))
    m = step_metrics(T, y, np.ones_like(T), 0.01)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m["overshoot"] == pytest.approx(expected, rel=1e-4)


def test_a_step_later_in_the_run_and_a_negative_step():
    yd = np.where(T < 5.0, 1.0, -1.0)
    y = np.where(T < 5.0, 1.0, -1.0 + 2.0 * np.exp(-(T - 5.0)))
    m = step_metrics(T, y, yd, 0.01)
    assert m["start"] == pytest.approx(5.0, abs=1e-4) and m["target"] == -1.0
    assert m["rise_time"] == pytest.approx(math.log(9.0), abs=2e-4)


def test_no_step_metrics_without_a_constant_reference_or_a_step():
    assert step_metrics(T, np.sin(T), np.sin(T), 0.01) is None
    assert step_metrics(T, np.ones_like(T), np.ones_like(T), 0.01) is None  # no step
    late = np.where(T < 19.0, np.sin(T), 0.5)  # constant only in the last 5 %
    assert constant_from(late) is not None and step_metrics(T, late, late, 0.01) is None


def test_metrics_json_has_them_for_a_constant_reference():
    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 2.0, "u_max": 5.0},
        "reference": {"y_d": "1", "mu": 0.01},
        "controller": {"c": [3.0, 1.0], "eta": 3.0, "switching": "tanh"},
        "simulation": {"t_final": 6.0}})
    r = smcde.simulate(sc)
    m = smcde.compute_metrics(r)
    step = m.to_dict()["step_response"]
    assert step is not None and step["target"] == 1.0
    # independently: the first sample within mu for good, and the 10/90 % crossings
    err = np.abs(r.y - 1.0)
    last_out = np.flatnonzero(err > 0.01)[-1]
    assert step["settling_time"] == pytest.approx(r.t[last_out + 1])
    t10, t90 = r.t[np.argmax(r.y >= 0.1)], r.t[np.argmax(r.y >= 0.9)]
    assert step["rise_time"] == pytest.approx(t90 - t10)
    assert "overshoot" in repr(m)
    plain = smcde.compute_metrics(smcde.simulate(smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 1.0})))
    assert plain.step_response is None and "step_response" not in plain.to_dict()
