"""The top-level API: scenario in, results out, each layer called once in order.

``smcde.simulate(scenario)`` is :func:`resolve` (estimating first when
``controller.b_hat = "estimate"``, :mod:`smcde.estimation.pipeline`), then one run
of the engine (:func:`smcde.engine.simulate.run_problem`). A resolved
:class:`~smcde.model.problem.Problem` can be passed instead of a scenario, so
repeated runs of one problem parse and estimate nothing again.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from numpy.typing import ArrayLike

from .engine.batch import BatchResult
from .engine.batch import simulate_batch as _simulate_batch
from .engine.checkpoint import Checkpoint
from .engine.simulate import SimulationResult, run_problem
from .estimation.estimate import EstimationResult
from .estimation.pipeline import resolve_scenario
from .model.problem import Problem
from .scenario.spec import Scenario

__all__ = ["resolve", "simulate", "simulate_batch"]


def resolve(scenario: Scenario | Problem, *, estimation: EstimationResult | None = None
            ) -> Problem:
    """Resolve a scenario once (see :class:`smcde.model.problem.Problem`).

    With ``controller.b_hat = "estimate"`` the parameters of ``[estimation.parameters]``
    are estimated first (:func:`smcde.estimate`), or taken from ``estimation``.

    Examples
    --------
    >>> import smcde
    >>> problem = smcde.resolve(smcde.load_scenario("paper-motor-feasible"))
    >>> round(problem.controller.b_hat, 6), problem.controller.sources["b_hat"]
    (23.0, 'estimated (de)')
    """
    return resolve_scenario(scenario, estimation=estimation)


def simulate(scenario: Scenario | Problem, *, estimation: EstimationResult | None = None
             ) -> SimulationResult:
    """Run the closed loop of a scenario (or of a resolved problem).

    With ``controller.b_hat = "estimate"`` the parameters of
    ``[estimation.parameters]`` are first estimated (:func:`smcde.estimate`) and the
    controller uses the estimates: b_hat for b, and the estimated parameters of f
    in f_hat.

    Parameters
    ----------
    scenario : Scenario or Problem
        From :func:`smcde.load_scenario`, or :func:`smcde.resolve`.
    estimation : EstimationResult, optional
        Use this estimate instead of running one (b_hat = "estimate" only; an
        error otherwise).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        If the state leaves ``simulation.state_limit`` or becomes non-finite, or f
        cannot be evaluated; the message gives the time, the state and likely causes.
    EstimationError
        If the estimation for ``b_hat = "estimate"`` failed.

    References
    ----------
    Eq. 1 (plant), Eq. 2 (surface), Eq. 11 (auxiliary system), Eq. 14 (control law).

    Examples
    --------
    >>> from smcde import load_scenario
    >>> sc = load_scenario("paper-motor-feasible").with_values({"simulation.t_final": 1.0})
    >>> result = simulate(sc)
    >>> result.x.shape
    (1001, 2)
    """
    return run_problem(resolve_scenario(scenario, estimation=estimation))


def simulate_batch(scenario: Scenario | Problem, variants: Mapping[str, ArrayLike], *,
                   workers: int | None = None, chunk_size: int = 8192,
                   progress: Callable[[int, int], None] | None = None,
                   scheduler: object | None = None,
                   checkpoint: Checkpoint | None = None) -> BatchResult:
    """Run B variants of a scenario and return their metrics.

    With ``controller.b_hat = "estimate"`` the estimate is made once, on the nominal
    scenario, and every variant's controller uses it. The variants and options are
    those of :func:`smcde.engine.batch.simulate_batch`.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("liu-motor").with_values({"simulation.t_final": 5.0})
    >>> res = smcde.simulate_batch(sc, {"plant.b": [100.0, 133.0, 160.0]})
    >>> res.metrics["success"].tolist()   # b_hat = 133 overestimates b = 100 by a third
    [False, True, True]
    """
    return _simulate_batch(resolve_scenario(scenario), variants, workers=workers,
                           chunk_size=chunk_size, progress=progress, scheduler=scheduler,
                           checkpoint=checkpoint)


