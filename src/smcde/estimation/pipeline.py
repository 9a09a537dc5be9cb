"""The public resolver: the model's resolution with the estimation this layer can run.

``controller.b_hat = "estimate"`` means: run the identification of ``[estimation]``
(Section 3.2), then let the controller use the estimates (b_hat, and the estimated
parameters of f in f-hat). The resolution itself is the model's
(:func:`smcde.model.resolution.resolve`); :func:`resolve` (``smcde.resolve``) checks
its arguments and passes :func:`smcde.estimate` in, to run when the scenario asks for
it. The layers above (the API, the studies, the exports, the command line) resolve
through it.
"""

from __future__ import annotations

from ..model import resolution
from ..model.problem import Problem
from ..runtime.arguments import ESTIMATION, SCENARIO_OR_PROBLEM, instance
from ..scenario.channels import refuse_many_inputs
from ..scenario.spec import Scenario
from .estimate import EstimationResult, estimate

__all__ = ["resolve"]


def resolve(scenario: Scenario | Problem, *, estimation: EstimationResult | None = None
            ) -> Problem:
    """Resolve a scenario once: parsed, differentiated, estimated and defaulted.

    With ``controller.b_hat = "estimate"`` the parameters of ``[estimation.parameters]``
    are estimated first (:func:`smcde.estimate`), or taken from ``estimation``.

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

    Examples
    --------
    >>> import smcde
    >>> problem = smcde.resolve(smcde.load_scenario("paper-motor-feasible"))
    >>> round(problem.controller.b_hat, 6), problem.controller.sources["b_hat"]
    (23.0, 'estimated (de)')
    """
    refuse_many_inputs(scenario, "smcde.resolve")
    instance("scenario", scenario, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
    instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
    return resolution.resolve(scenario, estimation=estimation, estimate=estimate)
