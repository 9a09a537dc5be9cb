"""The optimiser runners: bounds, settings, least squares, determinism for a seed."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.identification import OutputErrorData, run_experiment
from smcde.estimation.optimizers import (
    DESettings,
    at_bound,
    initial_population,
    minimize,
    streams,
)


def _scenario(**estimation):
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-a*x2", "b": 5.0, "u_max": 1.0, "x0": [0.1, -0.2],
                  "params": {"a": 2.0}},
        "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 0.5},
        "estimation": {"samples": 60, "sample_time": 0.02, "F": 0.8, "CR": 0.9,
                       "population": 8, "generations": 6, "tol": 1e-12,
                       "parameters": {"b": [1.0, 10.0], "a": [0.1, 10.0]}, **estimation},
        "tune": {"F": 0.5, "CR": 0.3, "population": 12, "generations": 4}})


@pytest.fixture(scope="module")
def linear():
    sc = _scenario()
    return build_criterion(sc, run_experiment(sc))


@pytest.mark.parametrize(
    ("x", "expected"),
    # box [0, 10]: "at a bound" means within 1e-6 of the width, i.e. 1e-5 (the documented
    # rule, written out here as numbers rather than from the module's constant)
    [(4e-6, ("p",)), (3e-5, ()), (10.0 - 4e-6, ("p",)), (10.0 - 3e-5, ()), (0.0, ("p",)),
     (10.0, ("p",)), (-1.0, ("p",)), (11.0, ("p",)), (5.0, ())],
    ids=["just-above-lower", "inside-lower", "just-below-upper", "inside-upper", "at-lower",
         "at-upper", "below", "above", "middle"],
)
def test_at_bound_is_within_1e_6_of_the_box_width(x, expected):
    assert at_bound(["p"], [x], [0.0], [10.0]) == expected


def test_at_bound_scales_with_each_box():
    # 1e-5 from a bound is "at" it in a box of width 100 (1e-4), not in one of width 1
    assert at_bound(["wide", "narrow"], [1e-5, 1e-5], [0.0, 0.0], [100.0, 1.0]) == ("wide",)


def test_de_settings_of_the_estimation_section():
    spec = _scenario().estimation
    settings = DESettings.of(spec)
    assert settings == DESettings(F=0.8, CR=0.9, population=8, generations=6, tol=1e-12)
    assert DESettings.of(settings) is settings


def test_de_settings_of_the_tune_section():
    settings = DESettings.of(_scenario().tune)
    assert settings == DESettings(F=0.5, CR=0.3, population=12, generations=4, tol=0.0)


def test_minimize_follows_the_tune_settings(linear):
    tune = _scenario().tune
    settings = DESettings(F=tune.F, CR=tune.CR, population=tune.population,
                          generations=tune.generations)
    run = minimize(linear, settings, "de", np.random.default_rng(1))
    assert run.nit == 4 and run.nfev == 12 * 5 and len(run.history) == 5
    assert run.message == "ran all 4 generations"


def test_lstsq_on_a_linear_criterion(linear):
    run = minimize(linear, DESettings.of(_scenario().estimation), "lstsq",
                   np.random.default_rng(0))
    np.testing.assert_allclose(run.x, [5.0, 2.0], rtol=1e-10, atol=0)  # clean data: the truth
    assert run.fun <= 1e-25 and (run.nfev, run.nit) == (1, 0)
    np.testing.assert_array_equal(run.history, [run.fun])
    assert run.message == "closed-form least squares"


def test_lstsq_refuses_a_criterion_that_is_not_linear():
    sc = _scenario()
    t = np.arange(20) * 0.02
    data = OutputErrorData(t=t, u=np.sin(t), y=np.zeros(20), x0=np.zeros(2), assumed_zero=(),
                           description="test")
    with pytest.raises(ScenarioError, match="'lstsq' needs J linear in the parameters; this "
                                            "output-error criterion is not"):
        minimize(build_criterion(sc, data), DESettings.of(sc.estimation), "lstsq",
                 np.random.default_rng(0))


@pytest.mark.parametrize("method", ["de", "pso"], ids=["de", "pso"])
def test_same_rng_gives_an_identical_history(linear, method):
    settings = DESettings(F=0.8, CR=0.9, population=8, generations=6)
    a = minimize(linear, settings, method, np.random.default_rng(42))
    b = minimize(linear, settings, method, np.random.default_rng(42))
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.nfev == b.nfev == 8 * 7 and len(a.history) == 7
    assert np.all(np.diff(a.history) <= 0)  # the best J never gets worse
    other = minimize(linear, settings, method, np.random.default_rng(43))
    assert not np.array_equal(other.history, a.history)


def test_the_initial_population_is_generation_0(linear):
    init = initial_population(linear, 8, np.random.default_rng(5))
    assert init.shape == (8, 2)
    assert np.all((init >= linear.lower) & (init <= linear.upper))
    run = minimize(linear, DESettings(F=0.8, CR=0.9, population=8, generations=2), "de",
                   np.random.default_rng(6), init=init)
    assert run.history[0] == np.min(linear.evaluate(init))


def test_tol_stops_de_early(linear):
    settings = DESettings(F=0.8, CR=0.9, population=20, generations=500, tol=1e-3)
    run = minimize(linear, settings, "de", np.random.default_rng(2))
    assert run.nit < 500 and run.fun <= 1e-3
    assert run.message.startswith(f"stopped at generation {run.nit}: best J = ")


def test_streams_are_independent_and_reproducible():
    exp_a, opt_a = streams(3)
    exp_b, opt_b = streams(3)
    first = exp_a.random(4)
    np.testing.assert_array_equal(first, exp_b.random(4))
    np.testing.assert_array_equal(opt_a.random(4), opt_b.random(4))
    assert not np.array_equal(first, streams(3)[1].random(4))
