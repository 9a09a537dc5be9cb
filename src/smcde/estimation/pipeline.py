"""Resolving a scenario whose controller needs an estimate first.

``controller.b_hat = "estimate"`` means: run the identification of
``[estimation]`` (Section 3.2), then let the controller use the estimates (b_hat,
and the estimated parameters of f in f-hat). This module does that orchestration,
above the single run: :func:`resolve_scenario` estimates when needed and returns
the resolved :class:`~smcde.model.problem.Problem`, which the engine runs.
"""

from __future__ import annotations

from ..engine.resources import check_memory, simulation_bytes
from ..errors import EstimationError, ScenarioError
from ..model.problem import Problem, resolve
from ..scenario.spec import Scenario
from .estimate import EstimationResult, estimate

__all__ = ["resolve_scenario"]


def resolve_scenario(scenario: Scenario | Problem, *,
                     estimation: EstimationResult | None = None) -> Problem:
    """The resolved problem of a scenario, estimating first if ``b_hat = "estimate"``.

    Parameters
    ----------
    scenario : Scenario or Problem
        A problem is returned as it is (``estimation`` must then be None).
    estimation : EstimationResult, optional
        Use this estimate instead of running one (``b_hat = "estimate"`` only).

    Returns
    -------
    Problem

    Raises
    ------
    ScenarioError
        An ``estimation`` for a scenario whose b_hat is fixed (it would be ignored).
    EstimationError
        The estimation failed (J not finite, or no finite candidate): a controller
        built on it would act on garbage.
    """
    if isinstance(scenario, Problem):
        if estimation is not None:
            raise ScenarioError("estimation: the problem is already resolved; pass the "
                                "scenario to use another estimate")
        return scenario
    check_memory(simulation_bytes(scenario))  # the grid and the run, before either exists
    if scenario.controller.b_hat != "estimate":
        if estimation is not None:
            raise ScenarioError(f"estimation: controller.b_hat = {scenario.controller.b_hat:g} "
                                "is fixed, so an estimate would be ignored; set "
                                "controller.b_hat = \"estimate\" to use it")
        return resolve(scenario)
    estimation = estimation or estimate(scenario)
    if not estimation.success:
        raise EstimationError(f"controller.b_hat = 'estimate': the estimation failed "
                              f"(J = {estimation.fun:.3g}; {estimation.message}); the "
                              "controller is not built on it")
    values = dict(estimation.x)
    b_hat = values.pop("b", None)
    if b_hat is None:
        raise EstimationError("controller.b_hat = 'estimate' but the estimation has no b")
    return resolve(scenario, b_hat=b_hat, params_hat=values, estimation=estimation)
