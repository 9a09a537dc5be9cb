"""The speed work on tuning changes no result: same gains, costs and history, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine import inputs
from smcde.model.auxiliary import discretize
from smcde.studies.tune import tune

from ..conftest import short

#: Recorded with the code before the speed work (commit 264111f: no kept ZOH rows, SciPy's
#: expm on OpenBLAS's default threads, command() called, not inlined), as float.hex().
BEFORE = {
    "fun": "0x1.2ebcf8e653662p-8",
    "initial_cost": "0x1.7470a7edb9cffp-8",
    "history": ["0x1.420bc4df1b374p-8", "0x1.406a4cf9a22cfp-8", "0x1.3f0405962127dp-8",
                "0x1.3eaf526b8e6b0p-8", "0x1.2ebcf8e653662p-8", "0x1.2ebcf8e653662p-8",
                "0x1.2ebcf8e653662p-8"],
    "c_1": 11.138656557252359, "m": [18.929066536473258, 8.072579492134123],
    "eta": 10.023245336246623,
}


def _scenario() -> smcde.Scenario:
    # m tuned too, so that every candidate needs its own ZOH step
    return short("paper-motor-feasible", 2.0, controller__b_hat=23.0, tune__population=10,
                 tune__generations=6,
                 tune__bounds={"c": [2.0, 30.0], "eta": [10.0, 16.0], "m": [0.5, 20.0]})


@pytest.fixture(scope="module")
def tuned():
    return tune(_scenario())


def test_the_tuned_result_is_the_one_before_the_speed_work(tuned):
    assert tuned.fun.hex() == BEFORE["fun"]
    assert tuned.initial_cost.hex() == BEFORE["initial_cost"]
    assert [float(h).hex() for h in tuned.history] == BEFORE["history"]
    assert tuned.x == {"c": [BEFORE["c_1"], 1.0], "m": BEFORE["m"], "eta": BEFORE["eta"]}


def test_the_fast_path_equals_the_straightforward_one(tuned, monkeypatch):
    # straightforward: every ZOH step computed afresh by discretize, BLAS threads as they are
    monkeypatch.setattr(inputs, "discretize_rows", discretize)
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
