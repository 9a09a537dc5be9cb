"""The resolution of a scenario: the model's own step, with the estimation passed in.

:func:`resolve` turns a :class:`~smcde.scenario.spec.Scenario` into the
:class:`~smcde.model.problem.Problem` that runs (every expression parsed, every
derivative and default computed, the controller's b_hat and f-hat fixed), once.
With ``controller.b_hat = "estimate"`` the controller uses the estimates of
``[estimation]`` (Section 3.2): b_hat, and the estimated parameters of f in f-hat
(with ``plant.b`` an expression of the parameters, b_hat is the expression at the
estimates). The model does not run the identification: the caller passes its result
(``estimation``) or the function that runs it (``estimate``); the public
:func:`smcde.resolve` (:mod:`smcde.estimation.pipeline`) passes
:func:`smcde.estimate`. The engine, the analysis and every study resolve through
this one function.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from ..errors import EstimationError, ScenarioError
from ..runtime.resources import check_memory, simulation_bytes
from ..scenario.spec import Scenario
from .problem import Problem, build_problem

__all__ = ["resolve", "KEPT_PROBLEMS"]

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


def resolve(scenario: Scenario | Problem, *, estimation: Any = None,
            estimate: Callable[[Scenario], Any] | None = None, keep: bool = True) -> Problem:
    """Resolve a scenario once: parsed, differentiated, estimated and defaulted.

    Parameters
    ----------
    scenario : Scenario or Problem
        A problem is returned as it is (``estimation`` must then be None).
    estimation : EstimationResult, optional
        The estimate the controller uses (``b_hat = "estimate"`` only); its ``x``
        maps parameter names (and ``"b"``) to values.
    estimate : callable, optional
        ``estimate(scenario) -> EstimationResult``, called when ``b_hat =
        "estimate"`` and no ``estimation`` is given.
    keep : bool
        Keep the problem for the scenario object (and look it up): False for a scenario
        made for one use (a calibration run), which would push a user's out.

    Returns
    -------
    Problem
        Kept for the scenario object when no ``estimation`` was given and ``keep``
        (:data:`KEPT_PROBLEMS`).

    Raises
    ------
    ScenarioError
        An ``estimation`` for a problem, or for a scenario whose b_hat is fixed (it
        would be ignored); ``b_hat = "estimate"`` with neither an estimation nor a
        way to run one.
    EstimationError
        The estimation failed (J not finite, or no finite candidate): a controller
        built on it would act on garbage.

    Examples
    --------
    >>> from smcde.scenario.load import load_scenario
    >>> problem = resolve(load_scenario("paper-motor").with_values({"controller.b_hat": 23.0}))
    >>> problem.controller.b_hat, problem.controller.sources["b_hat"]
    (23.0, 'controller.b_hat')
    """
    if isinstance(scenario, Problem):
        if estimation is not None:
            raise ScenarioError("estimation: the problem is already resolved; pass the "
                                "scenario to use another estimate")
        return scenario
    if estimation is None and keep:
        known = _remembered(scenario)
        if known is not None:
            return known
        return _remember(scenario, _resolve(scenario, None, estimate))
    return _resolve(scenario, estimation, estimate)


def _resolve(scenario: Scenario, estimation: Any, estimate: Callable | None) -> Problem:
    check_memory(simulation_bytes(scenario))  # the grid and the run, before either exists
    if scenario.controller.b_hat != "estimate":
        if estimation is not None:
            raise ScenarioError(f"estimation: controller.b_hat = {scenario.controller.b_hat:g} "
                                "is fixed, so an estimate would be ignored; set "
                                "controller.b_hat = \"estimate\" to use it")
        return build_problem(scenario)
    if estimation is None:
        if estimate is None:
            raise ScenarioError("controller.b_hat = 'estimate': no estimation was given and "
                                "none can be run here; resolve with smcde.resolve, which "
                                "estimates first")
        estimation = estimate(scenario)
    if not estimation.success:
        raise EstimationError(f"controller.b_hat = 'estimate': the estimation failed "
                              f"(J = {estimation.fun:.3g}; {estimation.message}); the "
                              "controller is not built on it")
    values = dict(estimation.x)
    b_hat = values.pop("b", None)
    if b_hat is None and not scenario.plant.b_expression:
        raise EstimationError("controller.b_hat = 'estimate' but the estimation has no b")
    return build_problem(scenario, b_hat=b_hat, params_hat=values, estimation=estimation)
