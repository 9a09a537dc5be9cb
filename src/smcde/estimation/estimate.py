"""Parameter estimation: DE (Section 3.2, Eqs. 5-8), PSO, and least squares.

``smcde.estimate`` runs the identification experiment of ``[estimation]`` on the
scenario's true plant (or reads a logged file), builds J (Eq. 10) and minimises it.

The optimisers (DE/rand/1/bin through SciPy, PSO through pymoo, least squares)
are in :mod:`smcde.estimation.optimizers`; ``[estimation]`` gives their
:class:`~smcde.estimation.optimizers.DESettings`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .criterion import Criterion, build_criterion
from .datafile import read_log
from ..errors import ScenarioError
from .identification import EquationErrorData, OutputErrorData, run_experiment
from .optimizers import DESettings, OptimizerRun, at_bound, minimize, streams
from ..scenario.spec import Scenario

__all__ = ["EstimationResult", "estimate"]


@dataclass(frozen=True)
class EstimationResult:
    """The result of one estimation, with SciPy's field names where they fit.

    Attributes
    ----------
    x : dict of str to float
        Estimate of each parameter.
    fun : float
        Best J (Eq. 10).
    nfev : int
        Candidates evaluated (not calls).
    nit : int
        Generations run (0 for least squares).
    method : str
        ``de``, ``pso`` or ``lstsq``.
    success : bool
    message : str
    history : ndarray, shape (nit + 1,)
        Best J after each generation, generation 0 (the initial population) first.
    form : str
        ``equation-error`` or ``output-error``.
    bounds : dict of str to (float, float)
    true_values : dict of str to float
        The scenario's true values of the estimated parameters (what the
        experiment was run with; for logged data, what the scenario says).
    at_bound : tuple of str
        Parameters whose estimate lies within 1e-6 of the box width of a bound.
    data : str
        Where the data came from.
    settings : dict
        F, CR, NP, G, seed, tol as used.
    wall_time : float
        Seconds spent in the optimiser.
    """

    x: dict[str, float]
    fun: float
    nfev: int
    nit: int
    method: str
    success: bool
    message: str
    history: NDArray[np.float64]
    form: str
    bounds: dict[str, tuple[float, float]]
    true_values: dict[str, float]
    at_bound: tuple[str, ...]
    data: str
    settings: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def to_dict(self) -> dict:
        """The ``estimation.json`` content (history left to ``history.csv``)."""
        return {
            "x": dict(self.x), "fun": self.fun, "nfev": self.nfev, "nit": self.nit,
            "method": self.method, "success": self.success, "message": self.message,
            "form": self.form, "bounds": {k: list(v) for k, v in self.bounds.items()},
            "true_values": dict(self.true_values), "at_bound": list(self.at_bound),
            "data": self.data, "settings": dict(self.settings), "wall_time": self.wall_time,
        }


def estimate(scenario: Scenario, *, data: str | Path | EquationErrorData | OutputErrorData
             | None = None, method: str | None = None,
             rng: int | np.random.Generator | None = None) -> EstimationResult:
    """Estimate the parameters of ``[estimation.parameters]``.

    Parameters
    ----------
    scenario : Scenario
    data : path or data object, optional
        A CSV log (columns ``t, u, y`` [``x_2..x_n``] for output error, or ``u, Y``
        for equation error), or data from :func:`smcde.identification.run_experiment`.
        Default: run the identification experiment on the scenario's true plant.
    method : {"de", "pso", "lstsq"}, optional
        Default ``estimation.method``.
    rng : int or Generator, optional
        Randomness of the optimiser; default derived from ``estimation.seed``. The
        experiment always uses ``estimation.seed``, so the data depend on the
        scenario alone.

    Returns
    -------
    EstimationResult

    Raises
    ------
    ScenarioError, DataError

    References
    ----------
    Eqs. 5-10.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("paper-motor").with_values(
    ...     {"estimation.parameters": {"b": [1.0, 50.0]}})
    >>> round(smcde.estimate(sc).x["b"], 6)
    23.0
    """
    spec = scenario.estimation
    method = method or spec.method
    if method not in ("de", "pso", "lstsq"):
        raise ScenarioError(f"method = {method!r}: expected de, pso or lstsq")
    exp_rng, opt_rng = streams(spec.seed)
    if rng is not None:
        opt_rng = np.random.default_rng(rng)
    if data is None:
        data = run_experiment(scenario, exp_rng)
    elif isinstance(data, (str, Path)):
        data = read_log(data, order=scenario.plant.order)
    crit = build_criterion(scenario, data)
    start = time.perf_counter()
    settings = DESettings(F=spec.F, CR=spec.CR, population=spec.population,
                          generations=spec.generations, tol=spec.tol)
    run = minimize(crit, settings, method, opt_rng)
    elapsed = time.perf_counter() - start
    return _result(scenario, crit, run, method, data.description, elapsed)


def _result(scenario: Scenario, crit: Criterion, run: OptimizerRun, method: str, data: str,
            elapsed: float) -> EstimationResult:
    spec = scenario.estimation
    x = {k: float(v) for k, v in zip(crit.names, run.x)}
    message = run.message
    outside = [k for k, v, lo, hi in zip(crit.names, run.x, crit.lower, crit.upper)
               if not lo <= v <= hi]
    near = tuple(k for k in at_bound(crit.names, run.x, crit.lower, crit.upper)
                 if k not in outside)
    if outside:
        message += (f"; WARNING: {', '.join(outside)} outside the bounds of "
                    "estimation.parameters")
    if crit.form == "output-error" and not scenario.estimation.known_disturbance and \
            scenario.plant.disturbance.strip() not in ("0", "0.0"):
        message += ("; note: the scenario's d(t) is not in the model; if the log was "
                    "recorded with it, set estimation.known_disturbance = true")
    if near:
        message += (f"; WARNING: {', '.join(near)} at a bound of estimation.parameters: "
                    "the optimum may lie outside, widen the bounds")
    truth = {"b": scenario.plant.b, **scenario.plant.params}
    return EstimationResult(
        x=x, fun=run.fun, nfev=run.nfev, nit=run.nit, method=method,
        success=bool(np.isfinite(run.fun)),
        message=message, history=run.history, form=crit.form,
        bounds={k: (float(lo), float(hi)) for k, lo, hi in zip(crit.names, crit.lower,
                                                               crit.upper)},
        true_values={k: float(truth[k]) for k in crit.names},
        at_bound=near, data=data,
        settings={"F": spec.F, "CR": spec.CR, "NP": spec.population, "G": spec.generations,
                  "seed": spec.seed, "tol": spec.tol},
        wall_time=elapsed)
