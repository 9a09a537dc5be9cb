"""Batch variants: the scenario's rules, derived u_min, one chunk's metrics, row slices."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest

import smcde
from smcde.engine.kernel import ACCUMULATORS, Variants, run_batch
from smcde.engine.summary import summarize
from smcde.engine.variants import BATCH_METRICS, VARIABLE_KEYS, prepare_batch, rows_of, run_chunk
from smcde.errors import ScenarioError
from smcde.scenario.rules import RULES

BASE = {
    "plant": {"order": 2, "f": "-x2", "b": 4.0, "u_max": 1.0, "disturbance": "0.5*sin(t)",
              "disturbance_bound": 0.5, "x0": [0.2, 0.0]},
    "reference": {"y_d": "sin(t)", "mu": 0.02},
    "controller": {"c": [5.0, 1.0], "eta": 0.6, "k": 1.0, "m": [4.0, 4.0],
                   "switching": "tanh", "boundary_layer": 0.02, "b_hat": 4.0},
    "simulation": {"t_final": 0.5, "sample_time": 0.001},
}
#: c = [10, 1, 1, 1]: s^3 + s^2 + s + 10 has positive coefficients but is not Hurwitz
#: (Routh: 1 * 1 < 10), so only an order-4 plant can show the eigenvalue rule at work.
ORDER_4 = {"plant": {"order": 4, "b": 2.0, "u_max": 5.0},
           "reference": {"y_d": "sin(t)"},
           "controller": {"eta": 0.1},
           "simulation": {"t_final": 0.1, "sample_time": 0.01}}


def _with(data, key, value):
    data = copy.deepcopy(data)
    section, name = key.split(".")
    data.setdefault(section, {})[name] = value
    return data


@pytest.fixture(scope="module")
def problem():
    return smcde.resolve(smcde.scenario_from_dict(BASE))


@pytest.fixture(scope="module")
def problem4():
    return smcde.resolve(smcde.scenario_from_dict(ORDER_4))


#: (key, value refused by the scenario schema, value accepted by it), per batch key with a
#: rule that a scenario file can also hold (plant.disturbance_scale exists in batches only).
CASES = [
    ("plant.b", 0.0, -3.0),
    ("plant.b", float("inf"), 3.0),
    ("controller.b_hat", 0.0, -2.0),
    ("plant.u_max", 0.0, 2.0),
    ("plant.u_max", -1.0, 0.5),
    ("plant.u_min", 1.0, -0.3),  # u_min < u_max = 1.0, zero inside the interval or not
    ("plant.u_min", 1.5, 0.5),
    ("controller.eta", -0.1, 0.0),
    ("controller.k", -1.0, 0.0),
    ("controller.boundary_layer", 0.0, 1e-3),
    ("controller.c", [-5.0, 1.0], [3.0, 1.0]),
    ("controller.c", [5.0, 2.0], [0.5, 1.0]),
    ("controller.m", [1.0, 0.0], [0.1, 30.0]),
    ("controller.m", [-1.0, 2.0], [2.0, 2.0]),
    ("plant.x0", [float("nan"), 0.0], [-1e3, 1e3]),
    ("controller.k1", -1.0, 0.0),
    ("controller.k2", -1.0, 3.0),
    ("controller.antiwindup_gain", -0.5, 0.0),
    ("controller.deadzone", -0.1, 0.0),
    ("controller.aux_gain", 0.0, 2.0),
    ("controller.aux_threshold", 0.0, 1e-4),
    ("sensor.noise_std", -1e-3, 2e-3),
    ("sensor.quantization", -0.5, 1e-3),
    ("sensor.bias", float("nan"), -0.02),  # well below a tenth of the signal (ScaleWarning)
]
#: observer gains: checked against a problem whose observer uses each (below)
OBSERVER_CASES = [("high-gain", "controller.observer_epsilon", 0.0, 0.02),
                  ("levant", "controller.observer_lipschitz", -1.0, 50.0),
                  ("extended-kalman", "controller.observer_process_noise", 0.0, 5.0),
                  ("extended-kalman", "controller.observer_measurement_noise", -1.0, 1e-3)]
IDS = [f"{k}={bad}" for k, bad, _ in CASES]


def test_every_batch_key_has_a_rule_and_a_case():
    assert set(VARIABLE_KEYS) <= set(RULES)
    assert {k for k, _, _ in CASES} | {k for _, k, _, _ in OBSERVER_CASES} == \
        set(VARIABLE_KEYS) - {"plant.disturbance_scale"}


@pytest.mark.parametrize(("observer", "key", "bad", "good"), OBSERVER_CASES,
                         ids=[k for _, k, _, _ in OBSERVER_CASES])
def test_an_observer_gain_is_ruled_alike_in_the_schema_and_a_batch(observer, key, bad, good):
    base = _with(_with(BASE, "sensor.measured", "y"), "controller.observer", observer)
    with pytest.raises(ScenarioError, match=re.escape(key)):
        smcde.scenario_from_dict(_with(base, key, bad))
    problem = smcde.resolve(smcde.scenario_from_dict(_with(base, key, good)))
    with pytest.raises(ScenarioError, match=re.escape(f"variants[{key!r}]")):
        prepare_batch(problem, {key: [good, bad]})
    assert prepare_batch(problem, {key: [good, good]}).size == 2


@pytest.mark.parametrize(("key", "bad", "good"), CASES, ids=IDS)
def test_a_value_the_schema_refuses_a_batch_refuses(problem, key, bad, good):
    with pytest.raises(ScenarioError, match=re.escape(key)):
        smcde.scenario_from_dict(_with(BASE, key, bad))
    with pytest.raises(ScenarioError, match=re.escape(f"variants[{key!r}]")):
        prepare_batch(problem, {key: [good, bad]})


@pytest.mark.parametrize(("key", "bad", "good"), CASES, ids=IDS)
def test_a_value_the_schema_accepts_a_batch_accepts(problem, key, bad, good):
    smcde.scenario_from_dict(_with(BASE, key, good))
    batch = prepare_batch(problem, {key: [good, good]})
    assert batch.size == 2


@pytest.mark.parametrize(("c", "accepted"), [([10.0, 1.0, 1.0, 1.0], False),
                                             ([6.0, 11.0, 6.0, 1.0], True)],
                         ids=["not-Hurwitz", "poles-1-2-3"])
def test_the_hurwitz_rule_is_the_same_in_both_places(problem4, c, accepted):
    if accepted:
        smcde.scenario_from_dict(_with(ORDER_4, "controller.c", c))
        assert prepare_batch(problem4, {"controller.c": [c]}).size == 1
        return
    with pytest.raises(ScenarioError, match=r"controller\.c: = .* is not Hurwitz"):
        smcde.scenario_from_dict(_with(ORDER_4, "controller.c", c))
    with pytest.raises(ScenarioError, match=r"variants\['controller\.c'\]: rows \[0\]"):
        prepare_batch(problem4, {"controller.c": [c]})


def test_disturbance_scale_takes_any_finite_number(problem):
    assert prepare_batch(problem, {"plant.disturbance_scale": [-3.0, 0.0, 2.0]}).size == 3
    with pytest.raises(ScenarioError, match=r"variants\['plant\.disturbance_scale'\]: "
                                            "non-finite values at rows \\[1\\]"):
        prepare_batch(problem, {"plant.disturbance_scale": [1.0, np.nan]})


@pytest.mark.parametrize(("u_min", "derived"), [(None, True), (-1.0, True), (-0.5, False)],
                         ids=["u_min-defaulted", "u_min-written-symmetric", "asymmetric"])
def test_a_varied_u_max_of_a_symmetric_actuator_moves_u_min(u_min, derived):
    data = BASE if u_min is None else _with(BASE, "plant.u_min", u_min)
    scenario = smcde.scenario_from_dict(data)
    batch = prepare_batch(smcde.resolve(scenario), {"plant.u_max": [0.8, 2.0]})
    if derived:
        np.testing.assert_array_equal(batch.derived["plant.u_min"], [-0.8, -2.0])
        np.testing.assert_array_equal(batch.variants.u_min, [-0.8, -2.0])
    else:
        assert batch.derived == {}
        np.testing.assert_array_equal(batch.variants.u_min, [-0.5, -0.5])
    # the same rule as a scenario whose u_max is changed
    assert scenario.with_values({"plant.u_max": 2.0}).plant.u_min == batch.variants.u_min[1]


def test_a_given_u_min_is_not_replaced(problem):
    batch = prepare_batch(problem, {"plant.u_max": [2.0], "plant.u_min": [-0.1]})
    assert batch.derived == {} and batch.variants.u_min.tolist() == [-0.1]


@pytest.fixture(scope="module")
def batch(problem):
    return prepare_batch(problem, {"plant.b": [2.0, 4.0, 8.0, 1.0, 4.0],
                                   "controller.eta": [0.6, 0.3, 0.6, 0.9, 0.6],
                                   "plant.disturbance_scale": [1.0, 1.0, -2.0, 1.0, 0.0]})


def test_run_chunk_metrics_are_summarize_of_the_kernel_accumulators(batch):
    sh, va = batch.shared, batch.variants
    acc = np.empty((batch.size, len(ACCUMULATORS)))
    final, status = np.empty((batch.size, 2)), np.empty(batch.size, dtype=np.int64)
    run_batch(sh, va, acc, final, status)
    expected = summarize(acc, status, sh.ts, sh.mu)
    got = run_chunk(sh, va, batch.disturbance_bound)
    assert tuple(got) == BATCH_METRICS
    for key in expected:
        np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
    # the two feasibility flags, from their definitions: |b| min(u_max, -u_min) > D |scale|
    # and eta >= D |scale|, D = 0.5
    scaled = 0.5 * np.array([1.0, 1.0, 2.0, 1.0, 0.0])
    np.testing.assert_array_equal(got["authority_exceeds_disturbance"],
                                  np.array([2.0, 4.0, 8.0, 1.0, 4.0]) * 1.0 > scaled)
    np.testing.assert_array_equal(got["eta_covers_disturbance"],
                                  np.array([0.6, 0.3, 0.6, 0.9, 0.6]) >= scaled)


def test_rows_of_slices_every_field(batch):
    part = rows_of(batch.variants, 1, 4)
    assert isinstance(part, Variants)
    for name, whole, piece in zip(Variants._fields, batch.variants, part):
        assert piece.flags.c_contiguous, name
        np.testing.assert_array_equal(piece, whole[1:4], err_msg=name)


def test_chunks_give_the_metrics_of_the_whole_batch(batch):
    whole = run_chunk(batch.shared, batch.variants, batch.disturbance_bound)
    parts = [run_chunk(batch.shared, rows_of(batch.variants, a, b), batch.disturbance_bound)
             for a, b in ((0, 2), (2, 3), (3, 5))]
    for key in BATCH_METRICS:
        np.testing.assert_array_equal(np.concatenate([p[key] for p in parts]), whole[key],
                                      err_msg=key)
