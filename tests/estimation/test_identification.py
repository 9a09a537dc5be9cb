"""The identification experiment: open-loop integration, stage times, the recorded data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.estimation.identification import (
    Integrator,
    excitation_signal,
    run_experiment,
    stage_times,
)
from smcde.estimation.optimizers import streams
from smcde.model.plant import Plant

LINEAR = {"plant": {"order": 2, "f": "-a*x2", "b": 5.0, "u_max": 1.0, "x0": [0.1, -0.2],
                    "disturbance": "0.2*sin(4*t)", "params": {"a": 2.0}},
          "reference": {"y_d": "sin(t)"},
          "controller": {"eta": 0.5},
          "simulation": {"substeps": 4},
          "estimation": {"samples": 60, "sample_time": 0.02, "seed": 11,
                         "parameters": {"b": [1.0, 10.0], "a": [0.1, 10.0]}}}


@pytest.fixture(scope="module")
def scenario():
    return smcde.scenario_from_dict(LINEAR)


def _solve_ivp(a, b, t, u, x0, d=lambda t: 0.0):
    """x1' = x2, x2' = -a x2 + b u_i + d(t) on each [t_i, t_i+1), by DOP853 (independent)."""
    x = np.empty((len(t), 2))
    x[0] = x0
    for i in range(len(t) - 1):
        sol = solve_ivp(lambda s, z, ui=u[i]: [z[1], -a * z[1] + b * ui + d(s)],
                        (t[i], t[i + 1]), x[i], method="DOP853", rtol=1e-12, atol=1e-14)
        x[i + 1] = sol.y[:, -1]
    return x


def test_integrator_agrees_with_solve_ivp_under_a_held_input(scenario):
    plant = Plant.from_scenario(scenario)
    t = np.arange(51) * 0.02
    u = 0.8 * np.sign(np.sin(9 * t)) + 0.1
    a, b = np.array([2.0, 0.5, 4.0]), np.array([5.0, -1.0, 8.0])
    # RK4 with h = 2.5e-3: |a| h <= 0.01 keeps its error ~1e-9 of the solution's size
    x = Integrator(plant).run({"a": a}, b, t, u, plant.x0, substeps=8)
    assert x.shape == (3, 51, 2)
    for m in range(3):
        np.testing.assert_allclose(x[m], _solve_ivp(a[m], b[m], t, u, plant.x0), rtol=1e-8,
                                   atol=1e-12, err_msg=f"member {m}")


def test_integrator_adds_the_disturbance_only_when_asked(scenario):
    plant = Plant.from_scenario(scenario)
    t = np.arange(31) * 0.02
    u = np.cos(5 * t)
    with_d = Integrator(plant).run({}, np.array([5.0]), t, u, plant.x0, substeps=4,
                                   disturbance=True)[0]
    expected = _solve_ivp(2.0, 5.0, t, u, plant.x0, d=lambda s: 0.2 * np.sin(4 * s))
    np.testing.assert_allclose(with_d, expected, rtol=1e-8, atol=1e-12)
    without = Integrator(plant).run({}, np.array([5.0]), t, u, plant.x0, substeps=4)[0]
    assert np.max(np.abs(with_d - without)) > 1e-5


def test_integrator_takes_a_parameter_matrix_like_a_mapping(scenario):
    plant = Plant.from_scenario(scenario)
    t, u = np.arange(11) * 0.05, np.linspace(-1, 1, 11)
    integrator = Integrator(plant)
    by_name = integrator.run({"a": np.array([3.0, 4.0])}, np.array([1.0, 2.0]), t, u, plant.x0)
    by_matrix = integrator.run(np.array([[3.0], [4.0]]), np.array([1.0, 2.0]), t, u, plant.x0)
    np.testing.assert_array_equal(by_name, by_matrix)


@pytest.mark.parametrize("substeps", [1, 3], ids=["S1", "S3"])
def test_stage_times_on_a_uniform_grid(substeps):
    ts, count = 0.01, 21
    t = np.arange(count) * ts
    got = stage_times(t, substeps)
    assert got.shape == (2 * substeps * (count - 1) + 1,)
    # entry 2 S i + 2 j + q is t_i + j h + q h / 2: a uniform grid of spacing h / 2
    np.testing.assert_allclose(got, np.arange(len(got)) * ts / (2 * substeps), rtol=1e-13,
                               atol=1e-16)
    np.testing.assert_array_equal(got[:: 2 * substeps], t)  # interval ends are exact


def test_stage_times_on_a_non_uniform_grid():
    t = np.array([0.0, 0.1, 0.3, 0.6])
    # S = 2: each interval of width w has h = w / 2 and stage times t_i + (0, 1, 2, 3) h / 2
    expected = [0.0, 0.025, 0.05, 0.075,
                0.1, 0.15, 0.2, 0.25,
                0.3, 0.375, 0.45, 0.525,
                0.6]
    np.testing.assert_allclose(stage_times(t, 2), expected, rtol=1e-14, atol=1e-16)


def test_stage_times_of_a_single_sample_is_the_sample():
    np.testing.assert_array_equal(stage_times(np.array([0.5]), 3), [0.5])


def test_the_experiment_draws_from_the_experiment_stream_of_the_seed(scenario):
    # (determinism for a seed is checked once for the estimation layer, test_optimizers)
    assert not np.array_equal(run_experiment(scenario, rng=8).u,
                              run_experiment(scenario, rng=7).u)
    # the default is the experiment stream of estimation.seed
    np.testing.assert_array_equal(run_experiment(scenario).u,
                                  run_experiment(scenario, streams(11)[0]).u)


def test_clean_data_give_y_equal_to_b_u(scenario):
    data = run_experiment(scenario)
    t = np.arange(60) * 0.02
    np.testing.assert_array_equal(data.t, t)
    assert np.max(np.abs(data.u)) == pytest.approx(0.8, rel=1e-12)  # amplitude x limit
    # the state is the plant's response to u, and Y = x2' - f(x) = b u (no d, no noise)
    np.testing.assert_allclose(data.x, _solve_ivp(2.0, 5.0, t, data.u, [0.1, -0.2]),
                               rtol=1e-8, atol=1e-12)
    y = data.target - (-2.0 * data.x[:, 1])
    np.testing.assert_allclose(y, 5.0 * data.u, rtol=1e-12, atol=1e-14)
    assert "noise-free" in data.description and "disturbance off" in data.description


def test_paper_motor_data_are_b_u_exactly():
    sc = smcde.load_scenario("paper-motor")  # f = 0: x2' = 23 u, exactly
    data = run_experiment(sc)
    np.testing.assert_array_equal(data.target, 23.0 * data.u)


def test_noise_is_added_to_the_target_only(scenario):
    clean = run_experiment(scenario.with_values({"estimation.noise": 0.0}), rng=3)
    noisy = run_experiment(scenario.with_values({"estimation.noise": 0.05}), rng=3)
    np.testing.assert_array_equal(noisy.x, clean.x)
    residual = noisy.target - clean.target
    assert 0.02 < np.std(residual) < 0.08 and "noise std 0.05" in noisy.description


@pytest.mark.parametrize("kind", ["multisine", "prbs"], ids=["multisine", "prbs"])
def test_excitation_stays_within_its_amplitude(kind):
    t = np.arange(200) * 0.01
    u = excitation_signal(kind, t, 0.3, np.random.default_rng(0))
    assert u.shape == t.shape and np.max(np.abs(u)) == pytest.approx(0.3, rel=1e-12)
    np.testing.assert_array_equal(u, excitation_signal(kind, t, 0.3, np.random.default_rng(0)))
