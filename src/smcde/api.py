"""The top-level API: scenario in, results out, each layer called once in order.

``smcde.simulate(scenario)`` is :func:`smcde.resolve` (estimating first when
``controller.b_hat = "estimate"``, :mod:`smcde.estimation.pipeline`), then one run
of the engine (:func:`smcde.engine.simulate.run_problem`). A resolved
:class:`~smcde.model.problem.Problem` can be passed instead of a scenario, so
repeated runs of one problem parse and estimate nothing again.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from numpy.typing import ArrayLike

from .analysis.channels_feasibility import ChannelsFeasibilityReport, channels_feasibility_report
from .analysis.feasibility import FeasibilityReport, feasibility_report
from .engine.batch import BatchResult, run_variants
from .engine.channels_batch import ChannelsBatchResult, run_channels_variants
from .engine.channels_simulate import ChannelsResult, run_channels_problem
from .engine.simulate import SimulationResult, run_problem
from .estimation.estimate import EstimationResult
from .estimation.pipeline import resolve
from .model.channels import ChannelsProblem, resolve_channels
from .model.problem import Problem
from .runtime.arguments import ESTIMATION, SCENARIO_OR_PROBLEM, instance
from .runtime.checkpoint import Checkpoint
from .scenario.channels import ChannelsScenario, refuse_many_inputs
from .scenario.spec import Scenario

__all__ = ["simulate", "simulate_batch", "feasibility"]


def simulate(scenario: Scenario | Problem | ChannelsScenario | ChannelsProblem, *,
             estimation: EstimationResult | None = None
             ) -> SimulationResult | ChannelsResult:
    """Run the closed loop of a scenario (or of a resolved problem).

    A multi-input scenario (:class:`~smcde.scenario.channels.ChannelsScenario`, or its
    :class:`~smcde.model.channels.ChannelsProblem`) runs the loop of docs/many-inputs.md
    and returns a :class:`~smcde.engine.channels_simulate.ChannelsResult`.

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
    if isinstance(scenario, (ChannelsScenario, ChannelsProblem)):
        instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
        if estimation is not None:
            refuse_many_inputs(scenario, "smcde.simulate with estimation=")
        problem = scenario if isinstance(scenario, ChannelsProblem) else \
            resolve_channels(scenario)
        return run_channels_problem(problem)
    _check(scenario, estimation)
    return run_problem(resolve(scenario, estimation=estimation))


def simulate_batch(scenario: Scenario | Problem | ChannelsScenario | ChannelsProblem,
                   variants: Mapping[str, ArrayLike], *,
                   workers: int | None = None, chunk_size: int = 8192,
                   progress: Callable[[int, int], None] | None = None,
                   scheduler: object | None = None,
                   checkpoint: Checkpoint | None = None,
                   streams: ArrayLike | None = None) -> BatchResult | ChannelsBatchResult:
    """Run B variants of a scenario (or of a resolved problem) and return their metrics.

    A multi-input scenario (or its :class:`~smcde.model.channels.ChannelsProblem`) runs
    :func:`smcde.engine.channels_batch.run_channels_variants` and returns a
    :class:`~smcde.engine.channels_batch.ChannelsBatchResult` (metrics per channel and
    the worst over the channels); ``scheduler``, ``checkpoint`` and ``streams`` are not
    built for it.

    With ``controller.b_hat = "estimate"`` the estimate is made once, on the nominal
    scenario, and every variant's controller uses it.

    Parameters
    ----------
    scenario : Scenario or Problem
    variants : mapping of str to array_like
        Dotted keys of :data:`smcde.engine.variants.VARIABLE_KEYS` (or a parameter of
        f, ``plant.params.NAME`` / ``controller.params.NAME``) to arrays with B rows
        ((B, n) for ``controller.c``, ``controller.m``, ``plant.x0``).
        ``plant.disturbance_scale`` multiplies d(t) (and D). Varying ``plant.u_max``
        of a symmetric actuator alone keeps it symmetric.
    workers : int, optional
        Threads on this machine (default: all cores).
    chunk_size : int
        Variants per call of the kernel (progress is reported per chunk).
    progress : callable, optional
        ``progress(done, total)`` after each chunk.
    scheduler : str or dask.distributed.Client, optional
        Run the chunks on a Dask cluster (see :mod:`smcde.runtime.cluster`).
    checkpoint : Checkpoint, optional
        Save every completed chunk there, and reuse the chunks already saved.
    streams : array_like of int, shape (B,), optional
        The noise stream index of each variant (with a ``[sensor]``): variants with the
        same index get the same noise (common random numbers, to compare variants on
        equal noise). Default ``sensor.stream + i`` for variant i: each its own noise.

    Returns
    -------
    BatchResult

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("liu-motor").with_values({"simulation.t_final": 5.0})
    >>> res = smcde.simulate_batch(sc, {"plant.b": [100.0, 133.0, 160.0]})
    >>> res.metrics["success"].tolist()   # b_hat = 133 overestimates b = 100 by a third
    [False, True, True]
    """
    if isinstance(scenario, (ChannelsScenario, ChannelsProblem)):
        for name, value in (("scheduler", scheduler), ("checkpoint", checkpoint),
                            ("streams", streams)):
            if value is not None:
                refuse_many_inputs(scenario, f"smcde.simulate_batch with {name}=")
        return run_channels_variants(scenario, variants, workers=workers,
                                     chunk_size=chunk_size, progress=progress)
    _check(scenario)
    return run_variants(resolve(scenario), variants, workers=workers, chunk_size=chunk_size,
                        progress=progress, scheduler=scheduler, checkpoint=checkpoint,
                        streams=streams)


def feasibility(scenario: Scenario | Problem | ChannelsScenario | ChannelsProblem, *,
                estimation: EstimationResult | None = None
                ) -> FeasibilityReport | ChannelsFeasibilityReport:
    """The feasibility report of a scenario (or of a resolved problem).

    A scenario is resolved first (:func:`smcde.resolve`, estimating b_hat when it
    says "estimate", or taking it from ``estimation``); see
    :func:`smcde.analysis.feasibility.feasibility_report` for what the report holds.
    A multi-input scenario (or its :class:`~smcde.model.channels.ChannelsProblem`) gets
    the report per channel and per input of
    :func:`smcde.analysis.channels_feasibility.channels_feasibility_report`
    (``estimation`` is not built for it).

    Examples
    --------
    >>> import smcde
    >>> rep = smcde.feasibility(smcde.load_scenario("paper-motor"))   # b_hat by DE
    >>> rep.classification, round(rep.required_u_max, 4)   # (1 + 10) / 23 > 0.43
    ('INFEASIBLE', 0.4783)
    """
    if isinstance(scenario, (ChannelsScenario, ChannelsProblem)):
        instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
        if estimation is not None:
            refuse_many_inputs(scenario, "smcde.feasibility with estimation=")
        problem = scenario if isinstance(scenario, ChannelsProblem) else \
            resolve_channels(scenario)
        return channels_feasibility_report(problem)
    _check(scenario, estimation)
    return feasibility_report(resolve(scenario, estimation=estimation))


def _check(scenario: object, estimation: object = None) -> None:
    """The arguments every function here takes, checked before anything reads them."""
    instance("scenario", scenario, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
    instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
