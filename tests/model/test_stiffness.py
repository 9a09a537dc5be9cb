"""RK4 steps per sample from the plant's stiffness (``simulation.substeps = "auto"``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.model.stiffness import AUTO_TARGET, choose_substeps, spectral_radius
from smcde.scenario.expressions import state_symbols

STIFF = {"plant": {"order": 2, "f": "-2800*x2", "b": 2800.0, "u_max": 2.0,
                   "disturbance": "0.5*sin(3*t)"},
         "reference": {"y_d": "sin(t)"},
         "controller": {"eta": 2.0, "switching": "tanh", "boundary_layer": 0.05},
         "simulation": {"t_final": 2.0}}


def _exact_step(x, t0, ts, u, a=2800.0, amp=0.5, w=3.0):
    """x1' = x2, x2' = -a x2 + a u + amp sin(w t) over [t0, t0 + ts], solved in closed form."""
    c, den = a * u, a * a + w * w

    def x2p(t):
        return c / a + amp * (a * np.sin(w * t) - w * np.cos(w * t)) / den

    def x2p_integral(t):
        return c / a * t + amp * (-a * np.cos(w * t) / w - np.sin(w * t)) / den

    t1 = t0 + ts
    free = x[1] - x2p(t0)
    decay = np.exp(-a * ts)
    x2 = x2p(t1) + free * decay
    x1 = x[0] + x2p_integral(t1) - x2p_integral(t0) + free * (1 - decay) / a
    return np.array([x1, x2])


def test_stiff_plant_with_default_settings_agrees_with_an_exact_solution_at_t_2():
    """x2' = -2800 x2 + b u + d at Ts = 1 ms: one RK4 step (h rho = 2.8) is unstable."""
    r = smcde.simulate(smcde.scenario_from_dict(STIFF))
    assert r.problem.substeps == 12 and r.problem.stiffness.chosen == "auto"
    x, ts = np.zeros(2), 1e-3
    for k in range(len(r.t) - 1):  # the logged, held u through the closed-form solution
        x = _exact_step(x, k * ts, ts, r.u[k])
    assert abs(r.x[-1, 0] - x[0]) < 1e-6
    assert abs(r.x[-1, 0] - np.sin(2.0)) < 0.1  # and it tracks
    one = smcde.simulate(smcde.scenario_from_dict(STIFF).with_values(
        {"simulation.substeps": 1, "simulation.allow_unstable_step": True}))
    assert abs(one.x[-1, 0] - np.sin(2.0)) > 0.5  # what a single step gave: wrong


def test_exact_step_against_solve_ivp():
    """The closed form of the test against an independent numerical solution."""
    x0 = np.array([0.1, -0.2])
    ref = solve_ivp(lambda t, z: [z[1], -2800 * z[1] + 2800 * 0.3 + 0.5 * np.sin(3 * t)],
                    (0.2, 0.201), x0, method="Radau", rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(_exact_step(x0, 0.2, 1e-3, 0.3), ref, rtol=0, atol=1e-10)


def test_an_explicit_step_that_is_too_long_is_refused_naming_the_key():
    sc = smcde.scenario_from_dict(STIFF)
    with pytest.raises(smcde.ScenarioError, match=r"simulation.substeps: = 1 is too small: .*"
                       r"rho = 2800 .*h rho = 2.8 .*unstable.*substeps = 12"):
        smcde.resolve(sc.with_values({"simulation.substeps": 1}))
    allowed = sc.with_values({"simulation.substeps": 1, "simulation.allow_unstable_step": True})
    assert smcde.resolve(allowed).substeps == 1


def test_auto_refuses_beyond_1000_substeps():
    sc = smcde.scenario_from_dict(STIFF).with_values({"plant.f": "-3e6*x2"})
    with pytest.raises(smcde.ScenarioError, match=r"simulation.substeps: = 'auto' cannot .*"
                       r"more than 1000"):
        smcde.resolve(sc)


@pytest.mark.parametrize("name", ["paper-motor", "paper-motor-feasible", "liu-motor",
                                  "third-order"], ids=str)
def test_builtins_need_one_step(name):
    sc = smcde.load_scenario(name)
    radius, _ = spectral_radius(smcde.model.plant.Plant.from_scenario(sc).f_true, sc.plant.order,
                                np.zeros((2, sc.plant.order + 1)), np.zeros(2),
                                np.array(sc.plant.x0))
    assert radius * sc.simulation.sample_time <= AUTO_TARGET


def test_spectral_radius_of_a_companion_matrix_against_numpy():
    # f = -6 x1 - 11 x2 - 6 x3: eigenvalues -1, -2, -3 (s^3 + 6 s^2 + 11 s + 6)
    x1, x2, x3 = state_symbols(3)
    radius, _ = spectral_radius(-6 * x1 - 11 * x2 - 6 * x3, 3, np.zeros((4, 4)), np.arange(4.0),
                                np.zeros(3))
    assert radius == pytest.approx(3.0, rel=1e-12)


def test_radius_found_along_the_reference():
    # f = -x2**3 / 3: df/dx2 = -x2**2, largest where |y_d'| is (y_d = 3 sin t: t = 0)
    x1, x2 = state_symbols(2)
    t = np.linspace(0, np.pi, 201)
    yd = np.column_stack([3 * np.sin(t), 3 * np.cos(t), -3 * np.sin(t)])
    radius, at = spectral_radius(-x2**3 / 3, 2, yd, t, np.zeros(2))
    assert radius == pytest.approx(9.0, rel=1e-12) and at == 0.0


def test_choose_substeps_rule():
    assert choose_substeps("auto", 1e-3, 0.0, 0.0).substeps == 1
    assert choose_substeps("auto", 1e-3, 250.0, 0.0).substeps == 1  # h rho = 0.25 exactly
    assert choose_substeps("auto", 1e-3, 251.0, 0.0).substeps == 2
    assert choose_substeps(3, 1e-3, 2900.0, 0.0).step_product == pytest.approx(2.9 / 3)


def test_a_switch_in_f_resolves_and_simulates():
    import smcde

    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-2*sign(x2) - abs(x1) - max(x1, 0.5)", "b": 1.0,
                  "u_max": 5.0},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 3.0},
        "simulation": {"t_final": 1.0}})
    problem = smcde.resolve(sc)  # d sign(x2)/dx2 = DiracDelta: NameError before
    assert problem.stiffness.spectral_radius > 0
    metrics = smcde.compute_metrics(smcde.simulate(problem))
    assert metrics.feasibility.classification in ("NOT GUARANTEED", "FEASIBLE")
