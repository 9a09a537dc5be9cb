"""The observer's numbers from the scenario as written, against the resolved controller row.

tests/reference_observers.py derives the settings of every observer from the scenario's
own keys (sensor noise and quantisation, ``observer_process_noise``,
``observer_measurement_noise``, the disturbance order, the limits) by the rules the
documentation states; here they are compared with what smcde resolved and hands to the
compiled filter (``nominal_row``), so a change of any conversion (Q = (L_d Ts)^2,
R = std^2, P0, epsilon, L) fails by name (a batch's columns: tests/engine/test_inputs.py).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.control.observers.high_gain import high_gain_vector
from smcde.model.controller_inputs import nominal_row

from ..reference_observers import high_gain_K, observer_settings


def _scenario(observer, sensor, controller=None, plant=None):
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-4*x1 - 0.3*x2 + 0.2*sin(x1)", "b": 2.0, "u_max": 0.4,
                  "u_min": -0.9, "disturbance": "0.3*sin(3*t) + 0.1*cos(7*t)",
                  **(plant or {})},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": [6.0, 1.0], "eta": 0.5, "switching": "sat",
                       "observer": observer, **(controller or {})},
        "sensor": {"seed": 4, **sensor},
        "simulation": {"t_final": 1.0, "sample_time": 0.002, "substeps": 2}})


NOISE = {"measured": "y", "noise_std": 2e-3}
CASES = {
    "ekf-noise": ("extended-kalman", NOISE, {}, {}),
    "ekf-quantized": ("extended-kalman", {"measured": "y", "noise_std": 1e-3,
                                          "quantization": 2e-3}, {}, {}),
    "ekf-quantized-only": ("extended-kalman", {"measured": "y", "quantization": 5e-3}, {}, {}),
    "ekf-r1": ("extended-kalman", NOISE, {"observer_disturbance_order": 1}, {}),
    "ekf-two-channels": ("extended-kalman", {"measured": "state", "noise_std": [1e-3, 4e-2],
                                             "quantization": [1e-3, 0.0]}, {}, {}),
    "ekf-given": ("extended-kalman", NOISE, {"observer_process_noise": 7.5,
                                             "observer_measurement_noise": 3e-3}, {}),
    "ekf-bound-given": ("extended-kalman", NOISE, {}, {"disturbance_bound": 0.6}),
    "ekf-no-disturbance": ("extended-kalman", NOISE, {}, {"disturbance": "0"}),
    "ekf-exact-y": ("extended-kalman", {"measured": "y"}, {}, {}),
    "ekf-auto": ("auto", NOISE, {"boundary_layer": 0.05}, {}),
    "high-gain": ("high-gain", NOISE, {}, {}),
    "high-gain-given": ("high-gain", NOISE, {"observer_epsilon": 0.03}, {}),
    "levant": ("levant", NOISE, {}, {}),
    "levant-given": ("levant", NOISE, {"observer_lipschitz": 42.0}, {}),
    "levant-upper-limit-larger": ("levant", NOISE, {}, {"u_max": 1.2}),
}


@pytest.mark.parametrize("name", CASES)
def test_the_resolved_row_follows_the_documented_rules(name):
    observer, sensor, controller, plant = CASES[name]
    sc = _scenario(observer, sensor, controller, plant)
    st = observer_settings(sc)
    p = smcde.resolve(sc)
    row = nominal_row(p)
    assert p.observer.kind == st.kind and p.substeps == st.substeps
    if st.kind == "extended-kalman":
        assert p.observer.disturbance_order == st.order
        assert float(row.obs_q) == pytest.approx(st.q, rel=1e-9)  # (L_d Ts)^2
        np.testing.assert_allclose(row.obs_r, st.r, rtol=1e-12)   # std^2 per channel
        np.testing.assert_allclose(row.obs_p0, st.p0, rtol=1e-9)
        assert p.observer.feedforward is st.feedforward
    elif st.kind == "high-gain":
        assert p.observer.gains["observer_epsilon"] == pytest.approx(st.epsilon, rel=1e-12)
        np.testing.assert_allclose(row.obs_gain, high_gain_K(st.n, st.Ts, st.epsilon),
                                   rtol=1e-9)
    else:
        assert float(row.obs_lipschitz) == pytest.approx(st.lipschitz, rel=1e-9)


def test_the_grid_rates_are_the_documented_maxima():
    """max |d'| and max |d''| are taken by differences on the RK4 stage grid; they are the
    analytic maxima to the grid's accuracy (so the rule is what its text says)."""
    sc = _scenario("extended-kalman", NOISE, {"observer_disturbance_order": 2})
    st = observer_settings(sc)
    t = sp.Symbol("t", real=True)
    d = 0.3 * sp.sin(3 * t) + 0.1 * sp.cos(7 * t)
    grid = np.linspace(0.0, 1.0, 200_001)
    d2 = np.max(np.abs(sp.lambdify(t, sp.diff(d, t, 2), "numpy")(grid)))
    d1 = np.max(np.abs(sp.lambdify(t, sp.diff(d, t), "numpy")(grid)))
    assert st.process_noise == pytest.approx(10 * max(d2, d1, 0.4), rel=1e-4)
    # the differences are d' at the midpoints of the stage grid: this d' is largest at the
    # end of the run, t = 1, where the last midpoint is h / 4 away (h / 4 |d''| = 1e-3)
    assert st.p0[-1] == pytest.approx(max(d1, 1.0) ** 2, rel=2e-3)


def test_the_high_gain_vector_is_the_references():
    for n, eps in ((1, 0.01), (2, 0.02), (3, 0.05)):
        np.testing.assert_allclose(high_gain_vector(n, 0.002, eps), high_gain_K(n, 0.002, eps),
                                   rtol=1e-9)
