"""Condition 8: the held linear loop at Ts (smcde.analysis.feasibility_sampled).

Issue 19 point 1 (b): c_1 Ts = 3 gives an unstable held loop that the continuous
analysis called FEASIBLE; the run diverges.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.analysis.feasibility_sampled import held_surface_radius
from smcde.errors import SimulationError


def _fast_surface(c1, **values):
    data = {"plant": {"order": 2, "b": 1.0, "u_max": 5.0},
            "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5, "c": [c1, 1.0]},
            "simulation": {"t_final": 10.0, "sample_time": 0.001}}
    for dotted, value in values.items():
        section, key = dotted.split("__")
        data[section][key] = value
    return smcde.scenario_from_dict(data)


@pytest.mark.parametrize("a", [0.3, 1.0, 1.9, 2.5, 3.0], ids=str)
def test_radius_is_analytic_for_the_double_integrator(a):
    # n = 2, f = f_hat = 0, k = 0: M_zz = 1 - a + a^2 / 2 with a = c_1 Ts (module docstring)
    z = np.zeros(2)
    rho = held_surface_radius(np.array([a, 1.0]), z, z, 1.0, 1.0, 0.0, 1.0)
    assert rho == pytest.approx(abs(1 - a + a * a / 2), rel=1e-12)


def test_radius_against_a_hand_written_held_loop():
    # Independent: e'' = u held over Ts with u_k = -c_1 e'_k - k s_k, integrated by
    # solve_ivp, with s put back to 0 at each sample (the switching's job): the growth of
    # e per sample is the radius.
    c1, k, ts = 2500.0, 30.0, 1e-3
    e = 1.0
    for _ in range(30):
        state = np.array([e, -c1 * e])  # s = c_1 e + e' = 0 at the sample
        held = -c1 * state[1] - k * 0.0

        def rhs(t, x, u=held):
            return [x[1], u]

        sol = solve_ivp(rhs, (0, ts), state, rtol=1e-12, atol=1e-14)
        ratio, e = sol.y[0, -1] / state[0], sol.y[0, -1]
    z = np.zeros(2)
    rho = held_surface_radius(np.array([c1, 1.0]), z, z, 1.0, 1.0, k, ts)
    assert abs(ratio) == pytest.approx(rho, rel=1e-6)


def test_unstable_held_loop_is_not_feasible_and_the_run_diverges():
    sc = _fast_surface(3000.0)
    rep = smcde.feasibility(sc)
    assert rep.c1_sample_time == pytest.approx(3.0)
    assert rep.sampled_loop_radius == pytest.approx(2.5, rel=1e-6)
    assert not rep.sampled_loop_stable and rep.classification == "NOT GUARANTEED"
    # c_1 Ts = 2 is the boundary: half of it, Ts = 1 / c_1, and c_1 = 1000 at Ts = 1 ms
    assert rep.suggested_sample_time == pytest.approx(1 / 3000, rel=1e-4)
    assert rep.suggested_c[0] == pytest.approx(1000.0, rel=1e-4)
    assert "c_1 Ts = 3" in rep.verdict and "spectral radius 2.5 >= 1" in rep.verdict
    with pytest.raises(SimulationError, match="diverged"):
        smcde.simulate(sc)
    # the suggested surface tracks, and is then stable
    fixed = _fast_surface(rep.suggested_c[0])
    assert smcde.feasibility(fixed).sampled_loop_stable
    m = smcde.compute_metrics(smcde.simulate(fixed))
    assert m.max_abs_tracking_error_second_half < m.mu


def test_builtins_keep_a_stable_held_loop():
    for name in ("liu-motor", "third-order", "paper-motor-feasible"):
        sc = smcde.load_scenario(name)
        if name.startswith("paper"):
            sc = sc.with_values({"controller.b_hat": 23.0})
        rep = smcde.feasibility(sc)
        assert rep.sampled_loop_stable and rep.sampled_loop_radius < 1
        assert rep.suggested_sample_time is None
