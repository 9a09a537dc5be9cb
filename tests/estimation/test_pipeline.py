"""Resolving a scenario that needs an estimate first (smcde.estimation.pipeline)."""

from __future__ import annotations

import dataclasses

import pytest

import smcde
import smcde.estimation.pipeline as pipeline
from smcde.errors import EstimationError, ScenarioError
from smcde.estimation.pipeline import resolve
from smcde.model import resolution
from smcde.model.problem import build_problem

from ..conftest import short


@pytest.fixture(scope="module")
def estimated():
    """paper-motor-feasible cut to 1 s, with a small DE (the experiment is noise-free)."""
    scenario = short("paper-motor-feasible", 1.0, estimation__population=20,
                     estimation__generations=40)
    return scenario, resolve(scenario)


def test_a_problem_is_returned_unchanged():
    problem = build_problem(short("third-order", 0.5))
    assert resolve(problem) is problem


def test_a_problem_with_an_estimation_is_refused(estimated):
    _, problem = estimated
    with pytest.raises(ScenarioError, match=r"estimation: the problem is already resolved; "
                       r"pass the scenario"):
        resolve(problem, estimation=problem.controller.estimation)


def test_fixed_b_hat_scenario_is_resolved_without_estimating(monkeypatch):
    monkeypatch.setattr(pipeline, "estimate", _must_not_run)
    problem = resolve(short("third-order", 0.5))
    assert problem.controller.sources["b_hat"] == "controller.b_hat"
    assert problem.controller.estimation is None


def test_estimate_scenario_runs_the_estimation(estimated):
    scenario, problem = estimated
    est = problem.controller.estimation
    assert isinstance(est, smcde.EstimationResult)
    assert est.success and est.method == "de"
    assert problem.controller.b_hat == est.x["b"]
    assert problem.scenario.controller.b_hat == est.x["b"]  # written into the scenario
    assert problem.controller.sources["b_hat"] == "estimated (de)"
    assert scenario.controller.b_hat == "estimate"  # the input is not changed
    # The bounds of [estimation.parameters] hold the estimate.
    lo, hi = scenario.estimation.parameters["b"]
    assert lo <= problem.controller.b_hat <= hi


def _must_not_run(*args, **kwargs):
    raise AssertionError("estimate() was called although an estimation was given")


def test_a_given_estimation_is_used_without_running_one(estimated, monkeypatch):
    scenario, first = estimated
    est = dataclasses.replace(first.controller.estimation,
                              x={**first.controller.estimation.x, "b": 21.5})
    monkeypatch.setattr(pipeline, "estimate", _must_not_run)
    problem = resolve(scenario, estimation=est)
    assert problem.controller.estimation is est
    assert problem.controller.b_hat == 21.5
    assert smcde.resolve(scenario, estimation=est).controller.b_hat == 21.5  # public API too


def test_a_failed_estimation_is_refused(estimated, monkeypatch):
    scenario, first = estimated
    failed = dataclasses.replace(first.controller.estimation, success=False, fun=float("inf"),
                                 message="every candidate failed")
    monkeypatch.setattr(pipeline, "estimate", _must_not_run)
    with pytest.raises(EstimationError, match=r"controller.b_hat = 'estimate': the estimation "
                       r"failed \(J = inf; every candidate failed\); the controller is not "
                       r"built on it"):
        resolve(scenario, estimation=failed)
    # The same when the failed estimation is the one the pipeline runs (not the problem
    # kept from the fixture's resolve of this very scenario).
    monkeypatch.setattr(pipeline, "estimate", lambda sc: failed)
    resolution._RESOLVED.clear()  # the model's resolver keeps the problems
    with pytest.raises(EstimationError, match=r"the estimation failed \(J = inf"):
        resolve(scenario)


def test_an_estimation_without_b_is_refused(estimated):
    scenario, first = estimated
    no_b = dataclasses.replace(first.controller.estimation, x={})
    with pytest.raises(EstimationError, match=r"controller.b_hat = 'estimate' but the "
                       r"estimation has no b"):
        resolve(scenario, estimation=no_b)


def test_an_estimation_for_a_fixed_b_hat_is_refused(estimated):
    _, first = estimated
    scenario = short("third-order", 0.5)
    with pytest.raises(ScenarioError, match=r"estimation: controller.b_hat = 5 is fixed, so an "
                       r"estimate would be ignored; set controller.b_hat = \"estimate\""):
        resolve(scenario, estimation=first.controller.estimation)
