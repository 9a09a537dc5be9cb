"""The top-level API (smcde.api): a scenario or its resolved problem, the same runs."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError

from .conftest import short

TRAJECTORIES = ("t", "x", "reference", "e", "s", "v", "u", "delta_u", "lambda_",
                "disturbance", "accumulators")


def _parameterised():
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-a*x2 + 0.3*sin(t)", "b": 4.0, "u_max": 1.0,
                  "x0": [0.3, 0.0], "params": {"a": 2.0}},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5, "params": {"a": 1.5}},
        "simulation": {"t_final": 1.0}})


SCENARIOS = {
    "third-order": lambda: short("third-order", 1.0),
    "liu-motor": lambda: short("liu-motor", 1.0),
    "parameterised": _parameterised,
}


@pytest.fixture(scope="module")
def feasible():
    """The resolve doc example: paper-motor-feasible resolved (b estimated by DE) once."""
    return smcde.resolve(smcde.load_scenario("paper-motor-feasible"))


def test_resolve_doc_example(feasible):
    # As in the docstring of smcde.resolve.
    assert (round(feasible.controller.b_hat, 6), feasible.controller.sources["b_hat"]) == \
        (23.0, "estimated (de)")
    assert isinstance(feasible, smcde.Problem)


def test_resolve_returns_a_problem_as_it_is(feasible):
    assert smcde.resolve(feasible) is feasible


def _assert_same_run(a, b):
    for name in TRAJECTORIES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.b_hat == b.b_hat
    assert a.scenario == b.scenario


@pytest.mark.parametrize("name", sorted(SCENARIOS), ids=sorted(SCENARIOS))
def test_simulate_problem_equals_simulate_scenario(name):
    scenario = SCENARIOS[name]()
    problem = smcde.resolve(scenario)
    from_problem = smcde.simulate(problem)
    assert from_problem.problem is problem
    _assert_same_run(from_problem, smcde.simulate(scenario))


def test_simulate_estimated_problem_equals_scenario_with_its_estimation(feasible):
    scenario = smcde.load_scenario("paper-motor-feasible")
    problem = smcde.resolve(scenario.with_values({"simulation.t_final": 1.0}),
                            estimation=feasible.controller.estimation)
    from_problem = smcde.simulate(problem)
    assert from_problem.x.shape == (1001, 2)  # the simulate doc example's shape
    _assert_same_run(from_problem,
                     smcde.simulate(scenario.with_values({"simulation.t_final": 1.0}),
                                    estimation=feasible.controller.estimation))


def test_simulate_problem_with_an_estimation_is_refused(feasible):
    with pytest.raises(ScenarioError, match="the problem is already resolved"):
        smcde.simulate(feasible, estimation=feasible.controller.estimation)


@pytest.mark.parametrize(
    ("name", "variants"),
    [
        ("liu-motor", {"plant.b": [100.0, 133.0, 160.0]}),
        ("third-order", {"plant.u_max": [1.0, 2.0], "controller.eta": [0.6, 0.8]}),
        ("parameterised", {"plant.x0": [[0.3, 0.0], [-0.2, 0.1]]}),
    ],
    ids=["liu-b", "third-u_max-eta", "parameterised-x0"],
)
def test_simulate_batch_problem_equals_simulate_batch_scenario(name, variants):
    scenario = SCENARIOS[name]()
    problem = smcde.resolve(scenario)
    from_problem = smcde.simulate_batch(problem, variants, workers=1)
    from_scenario = smcde.simulate_batch(scenario, variants, workers=1)
    assert from_problem.problem is problem
    assert set(from_problem.metrics) == set(from_scenario.metrics)
    for key in from_problem.metrics:
        np.testing.assert_array_equal(from_problem.metrics[key], from_scenario.metrics[key],
                                      err_msg=key)
    assert set(from_problem.variants) == set(from_scenario.variants)
    for key in from_problem.variants:
        np.testing.assert_array_equal(from_problem.variants[key], from_scenario.variants[key])
    assert (from_problem.b_hat, from_problem.params_hat) == \
        (from_scenario.b_hat, from_scenario.params_hat)
    assert from_problem.scenario == from_scenario.scenario
