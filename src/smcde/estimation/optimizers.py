"""The optimiser runners shared by estimation, the DE/PSO comparison and gain tuning.

:func:`minimize` minimises an :class:`Objective` (a J over a box) by DE, PSO or (for
a J linear in the parameters) least squares, with the settings of a
:class:`DESettings`. Estimation's :class:`~smcde.estimation.criterion.Criterion` is an
Objective (Eq. 10); tuning makes one of its cost. Each builds its settings from its own
table (``[estimation]``, ``[tune]``); both use the same runner.

DE/rand/1/bin (Section 3.2, Eqs. 5-8) is SciPy's
:func:`scipy.optimize.differential_evolution` (its solver class, stepped one
generation at a time through :mod:`smcde.estimation.scipy_de` so that long runs
can be checkpointed) with ``strategy="rand1bin"``, ``mutation=F`` (a constant, no
dither), ``recombination=CR``, ``updating="deferred"`` (a whole generation is
evaluated at once, then selected one-to-one and greedily, Eq. 8), ``polish=False``,
an initial population drawn uniformly inside the bounds (Eq. 5) and passed as
``init`` so that NP is exact and PSO can start from the same one. SciPy's own
convergence test (population spread, which stops early by default) is switched
off with ``atol=-inf``: all G generations run unless ``tol`` > 0, which stops once
the best J <= tol. Two notes: SciPy also takes one component from the mutant
always (the usual j_rand of DE/rand/1/bin that Eq. 7 leaves out), so in one
dimension CR has no effect; and SciPy needs NP >= 5. ``nfev`` here counts
evaluated candidates (SciPy counts calls when vectorised): NP (G + 1) for a full
run. SciPy takes a population whose energies are all +inf for one not yet
evaluated and evaluates it again before every generation (NP (2 G) candidates
instead of NP (G + 1) when every candidate fails, e.g. a model that diverges
everywhere in the box); so a failed candidate's J = +inf is handed to SciPy as
:data:`FAILED` (the largest float; a finite J that large counts as failed too)
and turned back into +inf in ``fun`` and ``history``.

PSO is pymoo's in its canonical constriction form: w = 0.7298, c1 = c2 = 1.49618,
``adaptive=False``, no perturbation of the best, zero initial velocity, velocity
limited to the box width, the same initial population and the same number of
evaluations NP (G + 1) as DE. pymoo moves a particle that leaves the box again
(up to 20 tries), then places it at random inside: its handling, not ours.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ScenarioError
from ..runtime.checkpoint import Checkpoint
from ..runtime.timing import TimePrediction, format_seconds
from . import scipy_de

__all__ = ["Objective", "DESettings", "OptimizerRun", "at_bound", "initial_population",
           "predict_searches",
           "minimize", "streams"]

PSO_W, PSO_C = 0.7298, 1.49618

#: An estimate within this fraction of the box width of a bound is "at the bound".
AT_BOUND = 1e-6

#: What SciPy's DE sees for a candidate whose J is not finite (see the module notes).
FAILED = float(np.finfo(float).max)


@dataclass(frozen=True)
class Objective:
    """A function to minimise over a box: what DE, PSO and least squares need.

    Attributes
    ----------
    names : tuple of str
        Parameter names, in the column order of theta.
    lower, upper : ndarray, shape (k,)
        The box.
    evaluate : callable
        ``evaluate(theta) -> J`` with theta of shape (P, k) and J of shape (P,);
        non-finite values (a failed candidate) are returned as +inf.
    form : str
        What J is, for messages (``"equation-error"``, ``"output-error"``, ``"tune"``).
    regressors : ndarray, shape (N, k), or None
        When J = 1/2 |target - offset - regressors @ theta|^2 (linear least squares).
    offset, target : ndarray, shape (N,), or None
        The parts of that linear model.
    """

    names: tuple[str, ...]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    evaluate: Callable[[np.ndarray], np.ndarray]
    form: str = "objective"
    regressors: NDArray[np.float64] | None = None
    offset: NDArray[np.float64] | None = None
    target: NDArray[np.float64] | None = None

    @property
    def linear(self) -> bool:
        """True if least squares gives the exact minimiser of J."""
        return self.regressors is not None


@dataclass(frozen=True)
class DESettings:
    """Settings of one DE (or PSO) run.

    Attributes
    ----------
    F : float
        Mutation factor (Eq. 6).
    CR : float
        Crossover rate (Eq. 7).
    population : int
        NP, at least 5.
    generations : int
        G.
    tol : float
        Stop once the best J <= tol; 0 runs all G generations.
    """

    F: float
    CR: float
    population: int
    generations: int
    tol: float = 0.0

    @classmethod
    def of(cls, settings: object) -> DESettings:
        """``settings`` itself if a DESettings, else one from its F, CR, population,
        generations and tol attributes (an ``EstimationSpec``; a ``TuneSpec`` has no tol:
        0, all generations run)."""
        if isinstance(settings, cls):
            return settings
        return cls(F=settings.F, CR=settings.CR, population=settings.population,
                   generations=settings.generations, tol=getattr(settings, "tol", 0.0))


@dataclass(frozen=True)
class OptimizerRun:
    """The result of :func:`minimize`, with SciPy's field names.

    Attributes
    ----------
    x : ndarray, shape (k,)
        Best candidate.
    fun : float
        Its J.
    nfev : int
        Candidates evaluated (not calls).
    nit : int
        Generations run (0 for least squares).
    history : ndarray, shape (nit + 1,)
        Best J after each generation, generation 0 (the initial population) first.
    message : str
        Why the run stopped.
    """

    x: NDArray[np.float64]
    fun: float
    nfev: int
    nit: int
    history: NDArray[np.float64]
    message: str


def streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the experiment and for the optimiser, from one seed."""
    experiment, optimiser = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(experiment), np.random.default_rng(optimiser)


def initial_population(crit: Objective, size: int, rng: np.random.Generator) -> np.ndarray:
    """Eq. 5: x_ij(0) = rand_ij(0, 1) (x_j^U - x_j^L) + x_j^L, shape (NP, k)."""
    return crit.lower + rng.random((size, len(crit.names))) * (crit.upper - crit.lower)


def at_bound(names: Sequence[str], x: Sequence[float], lower: Sequence[float],
             upper: Sequence[float]) -> tuple[str, ...]:
    """Names whose value lies within 1e-6 of the box width of a bound (or beyond it).

    Parameters
    ----------
    names : sequence of str
    x, lower, upper : sequence of float
        Value and bounds of each name.

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> at_bound(["a", "b"], [1.0, 5.0], [1.0, 0.0], [2.0, 10.0])
    ('a',)
    """
    return tuple(k for k, v, lo, hi in zip(names, x, lower, upper)
                 if min(v - lo, hi - v) <= AT_BOUND * (hi - lo))


def _message(nit: int, fun: float, settings: DESettings, stopped: bool) -> str:
    return (f"stopped at generation {nit}: best J = {fun:.3g} <= tol = {settings.tol:g}"
            if stopped else f"ran all {nit} generations")


def _de(crit: Objective, settings: DESettings, rng: np.random.Generator, init: np.ndarray,
        progress: Callable[[int, int], None] | None = None,
        checkpoint: Checkpoint | None = None, runs: list[int] | None = None) -> OptimizerRun:
    """DE/rand/1/bin, one generation at a time, saving its state after each.

    The checkpoint ``de_state`` holds :func:`scipy_de.get_state` plus the history,
    the evaluation count and the generation (and ``runs[0]``, the caller's count of
    simulations, restored into ``runs`` on resume), so a resumed run equals an
    uninterrupted one.
    """
    history: list[float] = []
    count = [0]

    def objective(rows: np.ndarray) -> np.ndarray:
        values = crit.evaluate(rows)
        if count[0] == 0:
            history.append(float(np.min(values)))  # generation 0
        count[0] += values.shape[0]
        # not +inf: SciPy would re-evaluate an all-inf population every generation
        return np.where(np.isfinite(values), values, FAILED)

    solver = scipy_de.make_solver(objective, list(zip(crit.lower, crit.upper)), F=settings.F,
                                  CR=settings.CR, generations=settings.generations,
                                  rng=rng, init=init)
    generation = 0
    saved = checkpoint.load("de_state") if checkpoint else None
    if saved is not None:
        scipy_de.set_state(solver, saved)
        history[:] = saved["history"].tolist()
        count[0] = int(saved["nfev"])
        generation = int(saved["generation"])
        if runs is not None:  # the study's count as saved, not this call's
            runs[0] = int(saved["runs"])
    stopped = False
    while generation < settings.generations and not stopped:
        scipy_de.step(solver)
        generation += 1
        fun = _unmasked(scipy_de.best(solver)[1])
        history.append(fun)
        stopped = settings.tol > 0 and fun <= settings.tol
        if checkpoint is not None:
            checkpoint.save("de_state", {
                **scipy_de.get_state(solver), "history": np.array(history),
                "nfev": np.array(count[0]), "generation": np.array(generation),
                **({} if runs is None else {"runs": np.array(runs[0])})})
        if progress is not None:
            progress(generation, settings.generations)
    nit = len(history) - 1
    x, fun = scipy_de.best(solver)
    fun = _unmasked(fun)
    return OptimizerRun(x, fun, count[0], nit, np.array(history),
                        _message(nit, fun, settings, stopped))


def _unmasked(fun: float) -> float:
    """+inf for the :data:`FAILED` stand-in, else ``fun``."""
    return float("inf") if fun >= FAILED else float(fun)


def _pso(crit: Objective, settings: DESettings, rng: np.random.Generator, init: np.ndarray,
         progress: Callable[[int, int], None] | None = None) -> OptimizerRun:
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
    budget = len(init) * (settings.generations + 1)
    algorithm.setup(_Problem(), termination=("n_eval", budget),
                    seed=int(rng.integers(2**31 - 1)), verbose=False)
    history: list[float] = []
    while algorithm.has_next():
        algorithm.next()
        best = algorithm.opt[0]
        history.append(float(best.F[0]))
        if progress is not None and len(history) > 1:
            progress(len(history) - 1, settings.generations)
        if settings.tol > 0 and history[-1] <= settings.tol:
            break
    nit = len(history) - 1
    best = algorithm.opt[0]
    return OptimizerRun(np.asarray(best.X, dtype=float), float(best.F[0]),
                        int(algorithm.evaluator.n_eval), nit, np.array(history),
                        _message(nit, history[-1], settings, nit < settings.generations))


def _lstsq(crit: Objective) -> OptimizerRun:
    if not crit.linear:
        raise ScenarioError("estimation.method = 'lstsq' needs J linear in the parameters; "
                            f"this {crit.form} criterion is not (use de or pso)")
    theta, *_ = np.linalg.lstsq(crit.regressors, crit.target - crit.offset, rcond=None)
    fun = float(crit.evaluate(theta[None, :])[0])
    return OptimizerRun(theta, fun, 1, 0, np.array([fun]), "closed-form least squares")


#: Generations of the short searches that time a method (after a search of one generation
#: that warms it up).
TIMED_GENERATIONS = 5
#: Candidate-samples (searches x (G + 1) x NP x N) below which nothing is predicted: a
#: second at most, less than the timing would add.
PREDICT_ABOVE = 20_000_000


def predict_searches(crit: Objective, settings: DESettings, searches: dict[str, int],
                     samples: int, keys: tuple[str, ...]) -> TimePrediction | None:
    """Predicted seconds of DE or PSO searches of all G generations (None if short).

    Parameters
    ----------
    crit : Objective
    settings : DESettings
    searches : dict
        Method (``"de"``, ``"pso"``) -> how many searches of it will run.
    samples : int
        Samples of the data (J's cost per candidate grows with them).
    keys : tuple of str
        What shortens the run, for the message.

    Each method is timed now by a search of :data:`TIMED_GENERATIONS` generations (J and
    the optimiser's own work per generation) on a generator of its own (the real
    searches' random streams are untouched), and its time per generation scaled to the
    G + 1 generations (the initial population too) of every search.
    """
    settings = DESettings.of(settings)
    count = sum(searches.values())
    if count * (settings.generations + 1) * settings.population * samples < PREDICT_ABOVE:
        return None
    seconds, parts = 0.0, []
    for method, runs in searches.items():
        for generations in (1, TIMED_GENERATIONS):  # warm-up, then timed
            short = DESettings(F=settings.F, CR=settings.CR, population=settings.population,
                               generations=generations, tol=0.0)
            start = time.perf_counter()
            minimize(crit, short, method, np.random.default_rng(0))
            elapsed = time.perf_counter() - start
        per_generation = elapsed / (TIMED_GENERATIONS + 1)
        seconds += runs * (settings.generations + 1) * per_generation
        parts.append(f"{runs} {method.upper()} search{'es' if runs != 1 else ''} at "
                     f"{format_seconds(per_generation)} per generation")
    return TimePrediction(seconds, f"{' and '.join(parts)}, {settings.generations + 1} "
                                   f"generations of {settings.population} candidates each; "
                                   f"timed now on {TIMED_GENERATIONS} generations", keys)


def minimize(crit: Objective, settings: DESettings, method: str,
             rng: np.random.Generator, init: np.ndarray | None = None,
             progress: Callable[[int, int], None] | None = None,
             checkpoint: Checkpoint | None = None,
             runs: list[int] | None = None) -> OptimizerRun:
    """Minimise J with one method.

    Parameters
    ----------
    crit : Objective
        J, its parameter names and box (a :class:`~smcde.estimation.criterion.Criterion`
        in estimation).
    settings : DESettings
        Or any object with its five attributes (see :meth:`DESettings.of`).
    method : {"de", "pso", "lstsq"}
    rng : Generator
        Draws the initial population (when ``init`` is None), then the optimiser's.
    init : ndarray, shape (NP, k), optional
        The shared initial population (Eq. 5); default drawn from ``rng``.
    progress : callable, optional
        ``progress(generation, G)``, called after each generation.
    checkpoint : Checkpoint, optional
        DE only: keeps the state of every generation and resumes from it.
    runs : list of one int, optional
        DE with a checkpoint: the caller's running count of simulations (its objective
        adds to it), saved with each generation's state and set from it on resume
        (the saved state must then hold it: the caller's validator checks).

    Returns
    -------
    OptimizerRun

    Raises
    ------
    ScenarioError
        For ``lstsq`` when J is not linear in the parameters.
    """
    if method == "lstsq":
        return _lstsq(crit)
    settings = DESettings.of(settings)
    init = initial_population(crit, settings.population, rng) if init is None else init
    if method == "pso":
        return _pso(crit, settings, rng, init, progress)
    return _de(crit, settings, rng, init, progress, checkpoint, runs)
