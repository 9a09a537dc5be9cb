"""The one resolver: a scenario -> the :class:`~smcde.model.problem.Problem` that runs.

``controller.b_hat = "estimate"`` means: run the identification of
``[estimation]`` (Section 3.2), then let the controller use the estimates (b_hat,
and the estimated parameters of f in f-hat). :func:`resolve` (``smcde.resolve``)
estimates when needed (with ``plant.b`` an expression of the parameters, estimating
them in place of b gives b_hat = the expression at the estimates), then builds the problem
(:func:`smcde.model.problem.build_problem`); every command, study and export
resolves through it.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict

from ..errors import EstimationError, ScenarioError
from ..model.problem import Problem, build_problem
from ..runtime.arguments import ESTIMATION, SCENARIO_OR_PROBLEM, instance
from ..runtime.resources import check_memory, simulation_bytes
from ..scenario.spec import Scenario
from .estimate import EstimationResult, estimate

__all__ = ["resolve"]

#: Scenarios whose problem is kept: a scenario is immutable and its resolution is
#: deterministic (the estimation is seeded), so resolving the same scenario object
#: again is a look-up (``simulate(scenario)`` in a loop costs ``simulate(problem)``).
#: At most this many (the least recently resolved go first), each only while the
#: scenario itself is alive.
KEPT_PROBLEMS = 8
_RESOLVED: OrderedDict[int, tuple[weakref.ref, Problem]] = OrderedDict()


def _remembered(scenario: Scenario) -> Problem | None:
    entry = _RESOLVED.get(id(scenario))
    if entry is None or entry[0]() is not scenario:  # another object that had this id
        return None
    _RESOLVED.move_to_end(id(scenario))
    return entry[1]


def _forget(key: int, ref: weakref.ref) -> None:
    """A kept scenario was collected: its problem goes too."""
    entry = _RESOLVED.get(key)
    if entry is not None and entry[0] is ref:
        del _RESOLVED[key]


def _remember(scenario: Scenario, problem: Problem) -> Problem:
    key = id(scenario)
    _RESOLVED[key] = (weakref.ref(scenario, lambda ref: _forget(key, ref)), problem)
    _RESOLVED.move_to_end(id(scenario))
    while len(_RESOLVED) > KEPT_PROBLEMS:
        _RESOLVED.popitem(last=False)
    return problem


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
    instance("scenario", scenario, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
    instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
    if isinstance(scenario, Problem):
        if estimation is not None:
            raise ScenarioError("estimation: the problem is already resolved; pass the "
                                "scenario to use another estimate")
        return scenario
    if estimation is None:
        known = _remembered(scenario)
        if known is not None:
            return known
        return _remember(scenario, _resolve(scenario, None))
    return _resolve(scenario, estimation)


def _resolve(scenario: Scenario, estimation: EstimationResult | None) -> Problem:
    check_memory(simulation_bytes(scenario))  # the grid and the run, before either exists
    if scenario.controller.b_hat != "estimate":
        if estimation is not None:
            raise ScenarioError(f"estimation: controller.b_hat = {scenario.controller.b_hat:g} "
                                "is fixed, so an estimate would be ignored; set "
                                "controller.b_hat = \"estimate\" to use it")
        return build_problem(scenario)
    estimation = estimation or estimate(scenario)
    if not estimation.success:
        raise EstimationError(f"controller.b_hat = 'estimate': the estimation failed "
                              f"(J = {estimation.fun:.3g}; {estimation.message}); the "
                              "controller is not built on it")
    values = dict(estimation.x)
    b_hat = values.pop("b", None)
    if b_hat is None and not scenario.plant.b_expression:
        raise EstimationError("controller.b_hat = 'estimate' but the estimation has no b")
    return build_problem(scenario, b_hat=b_hat, params_hat=values, estimation=estimation)
