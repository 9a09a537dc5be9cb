"""Tuning's fast path (kept ZOH rows, one BLAS thread, batches) changes no result: it
equals the straightforward path bit for bit, and its cost is one logged run's, summed
sample by sample here (an independent summation, not a pinned number)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

import smcde
from smcde.control.auxiliary import discretize
from smcde.engine import inputs
from smcde.studies.tune import tune

from ..conftest import short


def _scenario() -> smcde.Scenario:
    # m tuned too, so that every candidate needs its own ZOH step
    return short("paper-motor-feasible", 2.0, controller__b_hat=23.0, tune__population=10,
                 tune__generations=6,
                 tune__bounds={"c": [2.0, 30.0], "eta": [10.0, 16.0], "m": [0.5, 20.0]})


@pytest.fixture(scope="module")
def tuned():
    return tune(_scenario())


def test_the_fast_path_equals_the_straightforward_one(tuned, monkeypatch):
    # straightforward: every ZOH step computed afresh by discretize, BLAS threads as they are
    monkeypatch.setattr(inputs, "discretize_rows", discretize)
    monkeypatch.setattr(inputs, "one_blas_thread", contextlib.nullcontext)
    plain = tune(_scenario())
    assert plain.fun == tuned.fun and plain.initial_cost == tuned.initial_cost
    np.testing.assert_array_equal(plain.history, tuned.history)
    assert plain.x == tuned.x


def test_the_tuned_cost_is_that_of_one_run_summed_sample_by_sample(tuned):
    """The batch's cost of the best gains equals one logged run's, summed here in order."""
    run = smcde.simulate(tuned.scenario)
    ts = tuned.scenario.simulation.sample_time
    sum_sq = tv = 0.0
    for k in range(len(run.t)):
        err = run.x[k, 0] - run.reference[k, 0]
        sum_sq += err * err
        if k > 0:
            tv += abs(run.u[k] - run.u[k - 1])
    spec = tuned.scenario.tune
    assert spec.weight_ise * (sum_sq * ts) + spec.weight_tv * tv == tuned.fun
