"""The model's resolver (smcde.model.resolution): the estimation is passed in, never run
by the model itself."""

from __future__ import annotations

import numpy as np
import pytest

from smcde.errors import ScenarioError
from smcde.model.problem import build_problem
from smcde.model.resolution import resolve

from ..conftest import short


def test_a_fixed_b_hat_resolves_without_an_estimation():
    sc = short("third-order", 0.5)
    problem = resolve(sc)
    assert resolve(sc) is problem  # kept for the scenario object
    assert np.array_equal(problem.yd, build_problem(sc).yd)


def test_an_estimated_b_hat_needs_an_estimation_or_the_way_to_run_one():
    sc = short("paper-motor", 0.5)
    assert sc.controller.b_hat == "estimate"
    with pytest.raises(ScenarioError, match=r"controller.b_hat = 'estimate': no estimation "
                                            r"was given"):
        resolve(sc)


def test_the_estimate_passed_in_is_the_one_used():
    class Estimate:  # the fields the resolver reads of an EstimationResult
        success, fun, message, x = True, 0.0, "given", {"b": 21.5}

    calls = []
    sc = short("paper-motor", 0.5)
    problem = resolve(sc, estimate=lambda s: calls.append(s) or Estimate())
    assert calls == [sc] and problem.controller.b_hat == 21.5
    again = resolve(sc.with_values({"simulation.t_final": 0.4}), estimation=Estimate())
    assert again.controller.b_hat == 21.5


def test_a_problem_not_kept_is_resolved_afresh_and_leaves_the_kept_ones():
    from smcde.model import resolution

    sc = short("third-order", 0.3)
    before = dict(resolution._RESOLVED)
    first = resolve(sc, keep=False)
    assert resolve(sc, keep=False) is not first and id(sc) not in resolution._RESOLVED
    assert dict(resolution._RESOLVED) == before
    assert np.array_equal(first.yd, resolve(sc).yd)
