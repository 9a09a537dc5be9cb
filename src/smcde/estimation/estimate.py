"""Parameter estimation: DE (Section 3.2, Eqs. 5-8), PSO, and least squares.

``smcde.estimate`` runs the identification experiment of ``[estimation]`` on the
scenario's true plant (or reads a logged file), builds J (Eq. 10) and minimises it.

DE/rand/1/bin is SciPy's :func:`scipy.optimize.differential_evolution` (its solver
class, stepped one generation at a time so long runs can be checkpointed) with
``strategy="rand1bin"``, ``mutation=F`` (a constant, no dither), ``recombination=CR``,
``updating="deferred"`` (a whole generation is evaluated at once, then selected
one-to-one and greedily, Eq. 8), ``polish=False``, an initial population drawn
uniformly inside the bounds (Eq. 5) and passed as ``init`` so that NP is exact
and PSO can start from the same one. SciPy's own convergence test (population
spread, which stops early by default) is switched off with ``atol=-inf``: all G
generations run unless ``estimation.tol`` > 0, which stops once the best J <= tol.
Two notes: SciPy also takes one component from the mutant always (the usual
j_rand of DE/rand/1/bin that Eq. 7 leaves out), so in one dimension CR has no
effect; and SciPy needs NP >= 5. ``nfev`` here counts evaluated candidates (SciPy
counts calls when vectorised).

PSO is pymoo's in its canonical constriction form: w = 0.7298, c1 = c2 = 1.49618,
``adaptive=False``, no perturbation of the best, zero initial velocity, velocity
limited to the box width, the same initial population and the same number of
evaluations NP (G + 1) as DE. pymoo moves a particle that leaves the box again
(up to 20 tries), then places it at random inside: its handling, not ours.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

from ..engine.checkpoint import Checkpoint
from .criterion import Criterion, build_criterion
from .datafile import read_log
from ..errors import ScenarioError
from .identification import EquationErrorData, OutputErrorData, run_experiment
from ..scenario.spec import EstimationSpec, Scenario

__all__ = ["EstimationResult", "estimate", "initial_population", "minimize", "streams"]

PSO_W, PSO_C = 0.7298, 1.49618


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


def streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the experiment and for the optimiser, from one seed."""
    experiment, optimiser = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(experiment), np.random.default_rng(optimiser)


def initial_population(crit: Criterion, size: int, rng: np.random.Generator) -> np.ndarray:
    """Eq. 5: x_ij(0) = rand_ij(0, 1) (x_j^U - x_j^L) + x_j^L, shape (NP, k)."""
    return crit.lower + rng.random((size, len(crit.names))) * (crit.upper - crit.lower)


@dataclass(frozen=True)
class _Run:
    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    history: np.ndarray
    success: bool
    message: str


def _de(crit: Criterion, spec: EstimationSpec, rng: np.random.Generator, init: np.ndarray,
        progress: Callable[[int, int], None] | None = None,
        checkpoint: Checkpoint | None = None) -> _Run:
    """DE/rand/1/bin through SciPy's solver, one generation at a time.

    :func:`scipy.optimize.differential_evolution` is a thin wrapper around
    ``DifferentialEvolutionSolver``; stepping the solver with ``next`` is the same
    algorithm and lets a long run save its state (population, energies, generator
    state, and the permutation SciPy shuffles to draw r1, r2, r3) after every
    generation and resume exactly.
    """
    history: list[float] = []
    count = [0]

    def objective(columns: np.ndarray) -> np.ndarray:
        values = crit.evaluate(np.atleast_2d(columns.T))
        if count[0] == 0:
            history.append(float(np.min(values)))  # generation 0
        count[0] += values.shape[0]
        return values

    solver = DifferentialEvolutionSolver(
        objective, list(zip(crit.lower, crit.upper)), strategy="rand1bin",
        maxiter=spec.generations, tol=0.0, atol=-np.inf, mutation=spec.F,
        recombination=spec.CR, rng=rng, polish=False, init=init, updating="deferred",
        vectorized=True)
    generation = 0
    saved = checkpoint.load("de_state") if checkpoint else None
    if saved is not None:
        solver.population[...] = saved["population"]
        solver.population_energies[...] = saved["energies"]
        solver.random_number_generator.bit_generator.state = json.loads(str(saved["rng"]))
        if "index" in saved:  # SciPy shuffles this permutation in place to pick r1, r2, r3
            solver._random_population_index[...] = saved["index"]
        history[:] = saved["history"].tolist()
        count[0] = int(saved["nfev"])
        generation = int(saved["generation"])
    stopped = False
    while generation < spec.generations and not stopped:
        next(solver)
        generation += 1
        best = float(solver.population_energies[0])
        history.append(best)
        stopped = spec.tol > 0 and best <= spec.tol
        if checkpoint is not None:
            checkpoint.save("de_state", {
                "population": solver.population, "energies": solver.population_energies,
                "rng": np.array(json.dumps(solver.random_number_generator.bit_generator.state)),
                "history": np.array(history), "nfev": np.array(count[0]),
                "generation": np.array(generation),
                **({"index": solver._random_population_index}
                   if hasattr(solver, "_random_population_index") else {})})
        if progress is not None:
            progress(generation, spec.generations)
    nit = len(history) - 1
    fun = float(solver.population_energies[0])
    message = (f"stopped at generation {nit}: best J = {fun:.3g} <= tol = {spec.tol:g}"
               if stopped else f"ran all {nit} generations")
    return _Run(np.atleast_1d(solver.x), fun, count[0], nit, np.array(history), True, message)


def _pso(crit: Criterion, spec: EstimationSpec, rng: np.random.Generator, init: np.ndarray,
         progress: Callable[[int, int], None] | None = None) -> _Run:
    from pymoo.algorithms.soo.nonconvex.pso import PSO
    from pymoo.core.problem import Problem

    class _Problem(Problem):
        def __init__(self):
            super().__init__(n_var=len(crit.names), n_obj=1, xl=crit.lower, xu=crit.upper,
                             vectorized=True)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = crit.evaluate(np.atleast_2d(x))[:, None]

    algorithm = PSO(pop_size=len(init), sampling=init, w=PSO_W, c1=PSO_C, c2=PSO_C,
                    adaptive=False, pertube_best=False, initial_velocity="zero",
                    max_velocity_rate=1.0)
    budget = len(init) * (spec.generations + 1)
    algorithm.setup(_Problem(), termination=("n_eval", budget),
                    seed=int(rng.integers(2**31 - 1)), verbose=False)
    history: list[float] = []
    while algorithm.has_next():
        algorithm.next()
        best = algorithm.opt[0]
        history.append(float(best.F[0]))
        if progress is not None and len(history) > 1:
            progress(len(history) - 1, spec.generations)
        if spec.tol > 0 and history[-1] <= spec.tol:
            break
    nit = len(history) - 1
    best = algorithm.opt[0]
    message = (f"stopped at generation {nit}: best J = {history[-1]:.3g} <= tol = {spec.tol:g}"
               if nit < spec.generations else f"ran all {nit} generations")
    return _Run(np.asarray(best.X, dtype=float), float(best.F[0]),
                int(algorithm.evaluator.n_eval), nit, np.array(history), True, message)


def _lstsq(crit: Criterion) -> _Run:
    if not crit.linear:
        raise ScenarioError("estimation.method = 'lstsq' needs J linear in the parameters; "
                            f"this {crit.form} criterion is not (use de or pso)")
    theta, *_ = np.linalg.lstsq(crit.regressors, crit.target - crit.offset, rcond=None)
    fun = float(crit.evaluate(theta[None, :])[0])
    return _Run(theta, fun, 1, 0, np.array([fun]), True, "closed-form least squares")


def minimize(crit: Criterion, spec: EstimationSpec, method: str,
             rng: np.random.Generator, init: np.ndarray | None = None,
             progress: Callable[[int, int], None] | None = None,
             checkpoint: Checkpoint | None = None) -> _Run:
    """Minimise J with one method; ``init`` is the shared initial population.

    ``progress(generation, G)`` is called after each generation; a ``checkpoint``
    (DE only) keeps the state of every generation and resumes from it.
    """
    if method == "lstsq":
        return _lstsq(crit)
    init = initial_population(crit, spec.population, rng) if init is None else init
    if method == "pso":
        return _pso(crit, spec, rng, init, progress)
    return _de(crit, spec, rng, init, progress, checkpoint)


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
    run = minimize(crit, spec, method, opt_rng)
    elapsed = time.perf_counter() - start
    return _result(scenario, crit, run, method, data.description, elapsed)


def _result(scenario: Scenario, crit: Criterion, run: _Run, method: str, data: str,
            elapsed: float) -> EstimationResult:
    spec = scenario.estimation
    x = {k: float(v) for k, v in zip(crit.names, run.x)}
    width = crit.upper - crit.lower
    at_bound = tuple(k for k, v, lo, hi, w in zip(crit.names, run.x, crit.lower, crit.upper,
                                                   width)
                     if min(v - lo, hi - v) <= 1e-6 * w)
    message = run.message
    outside = [k for k, v, lo, hi in zip(crit.names, run.x, crit.lower, crit.upper)
               if not lo <= v <= hi]
    at_bound = tuple(k for k in at_bound if k not in outside)
    if outside:
        message += (f"; WARNING: {', '.join(outside)} outside the bounds of "
                    "estimation.parameters")
    if crit.form == "output-error" and not scenario.estimation.known_disturbance and \
            scenario.plant.disturbance.strip() not in ("0", "0.0"):
        message += ("; note: the scenario's d(t) is not in the model; if the log was "
                    "recorded with it, set estimation.known_disturbance = true")
    if at_bound:
        message += (f"; WARNING: {', '.join(at_bound)} at a bound of estimation.parameters: "
                    "the optimum may lie outside, widen the bounds")
    truth = {"b": scenario.plant.b, **scenario.plant.params}
    return EstimationResult(
        x=x, fun=run.fun, nfev=run.nfev, nit=run.nit, method=method,
        success=run.success and bool(np.isfinite(run.fun)),
        message=message, history=run.history, form=crit.form,
        bounds={k: (float(lo), float(hi)) for k, lo, hi in zip(crit.names, crit.lower,
                                                               crit.upper)},
        true_values={k: float(truth[k]) for k in crit.names},
        at_bound=at_bound, data=data,
        settings={"F": spec.F, "CR": spec.CR, "NP": spec.population, "G": spec.generations,
                  "seed": spec.seed, "tol": spec.tol},
        wall_time=elapsed)
