"""Batches of variants: equal to one-by-one simulate, validation, Dask."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.batch import BATCH_METRICS
from smcde.errors import ScenarioError

from ..conftest import short

COMPARED = ("rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
            "max_abs_tracking_error_second_half", "saturated_fraction",
            "control_total_variation", "max_abs_lambda_1")


def _random_variants(rng, size):
    c1 = rng.uniform(3.0, 20.0, size)
    return {
        "plant.b": rng.uniform(15.0, 30.0, size),
        "controller.b_hat": rng.uniform(18.0, 28.0, size),
        "plant.u_max": rng.uniform(0.4, 0.7, size),
        "controller.eta": rng.uniform(8.0, 14.0, size),
        "controller.k": rng.uniform(0.0, 3.0, size),
        "controller.c": np.column_stack([c1, np.ones(size)]),
        "controller.m": rng.uniform(1.0, 10.0, (size, 2)),
        "controller.boundary_layer": rng.uniform(0.01, 0.1, size),
        "plant.x0": rng.normal(0.0, 0.2, (size, 2)),
    }


@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
def test_batch_equals_one_by_one_simulate(switching):
    sc = short("paper-motor-feasible", 3.0, controller__b_hat=23.0,
               controller__switching=switching)
    rng = np.random.default_rng({"sign": 1, "sat": 2, "tanh": 3}[switching])
    variants = _random_variants(rng, 6)
    res = smcde.simulate_batch(sc, variants)
    assert set(res.metrics) == set(BATCH_METRICS) and res.size == 6
    for i in range(6):
        r = smcde.simulate(res.scenario_of(i))
        m = smcde.compute_metrics(r)
        for key in COMPARED:
            assert res.metrics[key][i] == pytest.approx(getattr(m, key), rel=1e-12, abs=1e-15)
        expected = np.nan if m.time_to_accuracy is None else m.time_to_accuracy
        np.testing.assert_equal(res.metrics["time_to_accuracy"][i], expected)
        assert bool(res.metrics["settled"][i]) is m.settled  # one settling rule for both
        assert res.metrics["integral_squared_error"][i] == pytest.approx(
            np.sum(r.tracking_error**2) * 1e-3, rel=1e-12)


def test_disturbance_scale_multiplies_d():
    sc = short("paper-motor-feasible", 2.0, controller__b_hat=23.0)
    zero = smcde.simulate(sc.with_values({"plant.disturbance": "0"}))
    res = smcde.simulate_batch(sc, {"plant.disturbance_scale": [0.0, 1.0]})
    assert res.metrics["max_abs_tracking_error"][0] == pytest.approx(
        np.max(np.abs(zero.tracking_error)), rel=1e-12)
    assert res.metrics["authority_exceeds_disturbance"].tolist() == [True, True]


def test_diverging_variants_are_flagged_not_raised():
    sc = short("paper-motor-feasible", 5.0, controller__b_hat=23.0,
               simulation__state_limit=50.0)
    res = smcde.simulate_batch(sc, {"controller.b_hat": [23.0, -23.0]})
    assert res.metrics["diverged"].tolist() == [False, True]
    assert res.metrics["success"].tolist() == [True, False]
    assert np.isfinite(res.metrics["diverged_at"][1])


def test_symmetric_actuator_stays_symmetric():
    sc = short("paper-motor-feasible", 1.0, controller__b_hat=23.0)
    res = smcde.simulate_batch(sc, {"plant.u_max": [0.3]})
    assert res.variants["plant.u_min"].tolist() == [-0.3]
    assert res.scenario_of(0).plant.u_min == -0.3
    r = smcde.simulate(res.scenario_of(0))
    assert res.metrics["saturated_fraction"][0] == pytest.approx(
        smcde.compute_metrics(r).saturated_fraction)


@pytest.mark.parametrize(
    ("variants", "match"),
    [({"plant.bb": [1.0]}, "not a batch key; did you mean 'plant.b'"),
     ({"plant.b": [1.0, 0.0]}, r"rows \[1\] .* expected nonzero"),
     ({"plant.b": [1.0], "controller.eta": [1.0, 2.0]}, "2 rows, expected 1"),
     ({"controller.c": [[-1.0, 1.0]]}, "Hurwitz"),
     ({"controller.m": [1.0, 2.0]}, r"shape \(2,\), expected \(B, 2\)"),
     ({"plant.u_max": [float("nan")]}, "non-finite"),
     ({}, "at least one key"),
     # before: cast to float with a ComplexWarning (the imaginary part dropped), or True = 1
     ({"plant.b": np.array([20.0 + 3j, 23.0])}, r"variants\['plant.b'\] = array\(\[20.\+3.j, "
                                                r"23.\+0.j\]\) \(ndarray\): expected real "
                                                r"numbers, not complex numbers"),
     ({"controller.eta": [True, False]}, "expected real numbers, not booleans")],
    ids=["unknown", "b=0", "rows", "hurwitz", "shape", "nan", "empty", "complex", "bool"],
)
def test_bad_variants_are_refused(variants, match):
    with pytest.raises(ScenarioError, match=match):
        smcde.simulate_batch(short("paper-motor-feasible", 0.5, controller__b_hat=23.0),
                             variants)


def test_one_and_two_threads_give_identical_results():
    sc = short("liu-motor", 1.0)
    variants = {"plant.b": np.linspace(100.0, 160.0, 40)}
    one = smcde.simulate_batch(sc, variants, workers=1, chunk_size=16)
    two = smcde.simulate_batch(sc, variants, workers=2)
    for key in BATCH_METRICS:
        np.testing.assert_array_equal(one.metrics[key], two.metrics[key])


def test_scenario_of_pins_the_controller_that_ran():
    # no b_hat in the file (it defaults to b): varying plant.b must not move b_hat
    base = smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 133.0, "u_max": 0.3, "f": "-a*x2", "params": {"a": 25.0},
                  "disturbance": "10*sin(t)", "x0": [0.5, 0.0]},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 10.5},
        "simulation": {"t_final": 1.0}})
    res = smcde.simulate_batch(base, {"plant.b": [60.0]})
    again = smcde.compute_metrics(smcde.simulate(res.scenario_of(0)))
    assert res.scenario_of(0).controller.b_hat == 133.0
    assert res.metrics["rms_tracking_error"][0] == pytest.approx(again.rms_tracking_error,
                                                                  rel=1e-12)


def test_scenario_of_keeps_estimated_f_parameters():
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 1.0, "controller.b_hat": "estimate",
        "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]}})
    res = smcde.simulate_batch(sc, {"controller.eta": [10.5]})
    assert set(res.params_hat) == {"a"}
    again = smcde.compute_metrics(smcde.simulate(res.scenario_of(0)))
    assert res.metrics["rms_tracking_error"][0] == pytest.approx(again.rms_tracking_error,
                                                                  rel=1e-12)


@pytest.mark.parametrize(("variants", "chunk", "match"),
                         [({"plant.b": []}, 10, "no rows"), ({"plant.b": [1.0]}, 0, "chunk_size")],
                         ids=["empty", "chunk-0"])
def test_empty_batches_and_bad_chunks_are_refused(variants, chunk, match):
    with pytest.raises(ScenarioError, match=match):
        smcde.simulate_batch(short("liu-motor", 0.1), variants, chunk_size=chunk)
