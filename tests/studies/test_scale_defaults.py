"""Defaults that follow the plant's scale (issue 28, point 3), on a maglev in metres and
amperes and a quadrotor altitude loop with a thrust-only actuator (u in [0, 2 m g] N):
the noise layer's floor min(0.05, c_1 mu), tune's cost normalised by the untuned run's
ISE and TV, and the warnings of values off their signal's scale."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import smcde
from smcde.control.noise_layer import LAYER_FACTOR, layer_floor
from smcde.errors import ScaleWarning
from smcde.studies.tune import tune, tune_cost

MASS = 0.03  # kg, a Crazyflie-class quadrotor


def maglev(**values):
    """x'' = a x + b u linearised about the gap: x in metres (100 um reference), u in A."""
    data = {"name": "maglev", "plant": {
        "order": 2, "f": "a*x1", "b": 20.0, "u_min": -3.0, "u_max": 3.0,
        "disturbance": "0.5*sin(3*t)", "disturbance_bound": 0.5, "x0": [2e-5, 0.0],
        "params": {"a": 1960.0}},
        "reference": {"y_d": "1e-4*sin(2*t)", "mu": 1e-5},
        "controller": {"c": [100.0, 1.0], "eta": 1.0, "k": 20.0, "switching": "sat",
                       "b_hat": 20.0},
        "simulation": {"t_final": 1.0, "sample_time": 1e-3},
        "sensor": {"measured": "y", "noise_std": 1e-6},
        "tune": {"population": 5, "generations": 2, "bounds": {"eta": [0.2, 5.0],
                                                               "k": [5.0, 80.0]}}}
    sc = smcde.scenario_from_dict(data)
    return sc.with_values(values) if values else sc


def quadrotor(**values):
    """z'' = -9.81 + u / m, thrust u in [0, 2 m g] N, a 0.1 m barometer at 50 Hz."""
    data = {"name": "quadrotor", "plant": {
        "order": 2, "f": "-9.81", "b": 1 / MASS, "u_min": 0.0, "u_max": 2 * MASS * 9.81,
        "x0": [1.0, 0.0]},
        "reference": {"y_d": "1 + 0.5*sin(0.5*t)", "mu": 0.05},
        "controller": {"c": [2.0, 1.0], "eta": 1.0, "k": 2.0, "switching": "sat",
                       "b_hat": 1 / MASS},
        "simulation": {"t_final": 4.0, "sample_time": 0.02},
        "sensor": {"measured": "y", "noise_std": 0.1},
        "tune": {"population": 5, "generations": 2, "bounds": {"eta": [0.2, 5.0],
                                                               "k": [0.5, 8.0]}}}
    sc = smcde.scenario_from_dict(data)
    return sc.with_values(values) if values else sc


def _terms(scenario):
    """(ISE, TV(u), max |e| over the second half) of one run, computed here."""
    r = smcde.simulate(scenario)
    e = r.y - r.y_d
    half = r.t >= scenario.simulation.t_final / 2
    return (float(np.sum(e ** 2) * scenario.simulation.sample_time),
            float(np.sum(np.abs(np.diff(r.u)))), float(np.max(np.abs(e[half]))))


# --- the boundary layer's floor -------------------------------------------------------

def test_the_floor_is_the_layer_whose_error_bound_is_mu():
    assert layer_floor([10.0, 1.0], 0.01) == 0.05      # the paper's motor: as before
    assert layer_floor([25.0, 10.0, 1.0], 0.01) == 0.05
    assert layer_floor([100.0, 1.0], 1e-5) == pytest.approx(1e-3, rel=1e-15)
    assert layer_floor([2.0, 1.0], 0.01) == pytest.approx(0.02, rel=1e-15)


def test_the_maglev_layer_is_in_its_own_units():
    problem = smcde.resolve(maglev())
    phi = problem.scenario.controller.boundary_layer
    rule = problem.observer.gain_sources["boundary_layer"]
    assert "min(0.05, c_1 mu) = 0.001" in rule
    sigma = float(rule.split("sigma_s = ")[1].split()[0])
    assert phi == pytest.approx(max(100.0 * 1e-5, LAYER_FACTOR * sigma), rel=1e-3)
    assert phi < 0.05 / 10  # the old floor was 50 x wider than c_1 mu
    # the error stays well inside mu's order: |e| <= phi / c_1 once in the layer
    assert _terms(maglev())[2] < 10 * 1e-5


def test_a_plant_on_the_motors_scale_keeps_the_old_floor():
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 0.5, "sensor.measured": "y", "sensor.noise_std": 1e-5,
        "controller.switching": "sat"})
    problem = smcde.resolve(sc)
    assert problem.scenario.controller.boundary_layer >= 0.05
    assert "max(0.05, 5 sigma_s)" in problem.observer.gain_sources["boundary_layer"]


# --- tune's cost normalised -------------------------------------------------------------

@pytest.mark.parametrize("make", [maglev, quadrotor])
def test_the_untuned_cost_is_half_ise_half_tv(make):
    sc = make()
    assert sc.tune.normalise and sc.tune.weight_ise == 1.0 and sc.tune.weight_tv == 1.0
    assert tune_cost(sc).fun == pytest.approx(2.0, rel=1e-12)
    # the unscaled cost the weights 1 and 1e-4 give is nearly all TV on the maglev
    raw = make(**{"tune.weight_ise": 1.0, "tune.weight_tv": 1e-4})
    assert not raw.tune.normalise
    ise, tv, _ = _terms(raw)
    assert tune_cost(raw).fun == pytest.approx(ise + 1e-4 * tv, rel=1e-9)


@pytest.mark.parametrize("make", [maglev, quadrotor])
def test_tune_reports_what_the_tuned_scenario_gives(make):
    sc = make()
    ise0, tv0, half0 = _terms(sc)
    result = tune(sc, workers=1)
    assert result.initial_cost == pytest.approx(2.0, rel=1e-12)
    tuned = result.scenario
    assert tuned.tune.ise_scale == pytest.approx(ise0, rel=1e-12)
    assert tuned.tune.tv_scale == pytest.approx(tv0, rel=1e-12)
    ise, tv, half = _terms(tuned)
    assert result.fun == pytest.approx(ise / ise0 + tv / tv0, rel=1e-9)
    assert tune_cost(tuned).fun == pytest.approx(result.fun, rel=1e-9)
    assert tune_cost(smcde.scenario_from_dict(tuned.to_dict())).fun == \
        pytest.approx(result.fun, rel=1e-9)
    assert half <= half0 * (1 + 1e-12)  # "no-worse" on the second half
    r = smcde.simulate(tuned)
    assert r.u.min() >= tuned.plant.u_min and r.u.max() <= tuned.plant.u_max


def test_scales_need_the_normalised_cost():
    with pytest.raises(smcde.ScenarioError, match="tune.ise_scale.*needs tune.normalise"):
        maglev(**{"tune.weight_tv": 1e-4, "tune.ise_scale": 1e-9})
    with pytest.raises(smcde.ScenarioError, match="tune.tv_scale"):
        maglev(**{"tune.tv_scale": -1.0})
    given = maglev(**{"tune.ise_scale": 2.0, "tune.tv_scale": 4.0})
    ise, tv, _ = _terms(given)
    assert tune_cost(given).fun == pytest.approx(ise / 2.0 + tv / 4.0, rel=1e-9)


# --- warnings of values off their signal's scale ----------------------------------------

def _warned(make, name=None, **values):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make(name) if name else make(**values)
    return [str(w.message) for w in caught if issubclass(w.category, ScaleWarning)]


def test_the_scenarios_as_written_warn_of_nothing():
    assert _warned(maglev) == [] and _warned(quadrotor) == []
    for name in ("liu-motor", "paper-motor", "paper-motor-feasible", "third-order"):
        assert _warned(smcde.load_scenario, name=name) == []


@pytest.mark.parametrize(("key", "bad", "fine"), [
    ("sensor.quantization", 4.88e-5, 4.88e-6),  # 0.49 and 0.049 of the 1e-4 m signal
    ("sensor.noise_std", 2e-5, 5e-6),
    ("sensor.bias", -3e-5, 5e-6)])
def test_a_sensor_error_large_against_the_signal_is_warned_of(key, bad, fine):
    shown = _warned(maglev, **{key: bad})
    assert len(shown) == 1 and shown[0].startswith(f"{key} = {bad!r}")
    assert "1e-04" in shown[0].replace("0.0001", "1e-04")  # the signal's range
    assert _warned(maglev, **{key: fine}) == []


def test_a_mu_beyond_the_reference_range_is_warned_of():
    shown = _warned(quadrotor, **{"reference.mu": 20.0})  # more than 10 x the range 1.5
    assert len(shown) == 1 and shown[0].startswith("reference.mu = 20.0")
    assert "range 1.5" in shown[0]
    assert _warned(quadrotor, **{"reference.mu": 14.0}) == []


def test_a_limit_far_beyond_what_the_reference_needs_is_warned_of():
    # max |y_d''| = 4e-4 m/s^2: |b| u_max = 20 x 10 A is 5e5 x that; 30 kA is 1.5e9 x
    shown = _warned(maglev, **{"plant.u_max": 3e4, "plant.u_min": -3e4})
    assert len(shown) == 1 and shown[0].startswith("plant.u_max = 30000.0")
    assert "max |y_d^(2)| = 0.0004" in shown[0]
    assert _warned(maglev, **{"plant.u_max": 10.0, "plant.u_min": -10.0}) == []
