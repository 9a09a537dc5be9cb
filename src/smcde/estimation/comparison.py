"""DE against PSO over R seeds, done fairly (the paper's Figure 3).

For every seed r both optimisers start from the same initial population (Eq. 5)
and spend the same number of evaluations, NP (G + 1), on the same data and the
same J. Both run all G generations, so the whole convergence history is
recorded; "generations until J <= tol" is read off the history. Where J is
linear in the parameters, the closed-form least-squares estimate is the exact
reference.

The seeds are independent: with an ``executor`` (e.g. a process pool,
:func:`smcde.runtime.processes.process_pool`) each seed runs as one task, the
criterion built again there from the scenario (a millisecond), and the result is the
same, bit for bit, as in one process.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..runtime.arguments import SCENARIO, instance, options
from ..runtime.resources import check_memory, comparison_bytes
from ..runtime.timing import check_time, nested
from ..scenario.channels import refuse_many_inputs
from ..scenario.spec import Scenario
from .criterion import build_criterion
from .identification import run_experiment
from .optimizers import initial_population, minimize, predict_searches, streams

__all__ = ["Comparison", "compare_optimizers", "start_comparison", "PendingComparison",
           "DEFAULT_THRESHOLD"]

#: J threshold for "converged" when ``estimation.tol`` is 0.
DEFAULT_THRESHOLD = 1e-10


@dataclass(frozen=True)
class Comparison:
    """Histories and final estimates of DE and PSO over R seeds.

    Attributes
    ----------
    names : tuple of str
        Estimated parameters.
    true_values : ndarray, shape (k,)
    histories : dict of str to ndarray, shape (R, G + 1)
        Best J per generation for ``"de"`` and ``"pso"``, generation 0 first.
    estimates : dict of str to ndarray, shape (R, k)
    nfev : dict of str to ndarray, shape (R,)
        Candidates evaluated per run (equal for both methods by construction).
    wall_time : dict of str to ndarray, shape (R,)
        Seconds per run.
    population : int
        NP.
    threshold : float
        J level used for "generations until J <= tol".
    lstsq : ndarray, shape (k,), or None
        Closed-form least-squares estimate, when J is linear in the parameters.
    data : str
        The identification data.
    """

    names: tuple[str, ...]
    true_values: NDArray[np.float64]
    histories: dict[str, NDArray[np.float64]]
    estimates: dict[str, NDArray[np.float64]]
    nfev: dict[str, NDArray[np.int64]]
    wall_time: dict[str, NDArray[np.float64]]
    population: int
    threshold: float
    lstsq: NDArray[np.float64] | None
    data: str

    @property
    def repeats(self) -> int:
        """R."""
        return len(self.histories["de"])

    def quantiles(self, method: str) -> NDArray[np.float64]:
        """25 %, 50 % and 75 % of best J per generation, shape (3, G + 1)."""
        return np.quantile(self.histories[method], [0.25, 0.5, 0.75], axis=0)

    def generations_to_threshold(self, method: str) -> NDArray[np.float64]:
        """First generation with best J <= threshold, per run (NaN if never), shape (R,)."""
        hit = self.histories[method] <= self.threshold
        first = np.argmax(hit, axis=1).astype(float)
        first[~hit.any(axis=1)] = np.nan
        return first

    def summary(self) -> dict[str, dict[str, float]]:
        """Per method: medians of generations and evaluations to the threshold, of
        final J, of max |theta_hat - theta|, of wall time; and the share of runs
        that reached the threshold."""
        out = {}
        for method in ("de", "pso"):
            gens = self.generations_to_threshold(method)
            reached = ~np.isnan(gens)
            error = np.max(np.abs(self.estimates[method] - self.true_values), axis=1)
            out[method] = {
                "reached_fraction": float(np.mean(reached)),
                "median_generations_to_threshold":
                    float(np.median(gens[reached])) if reached.any() else float("nan"),
                "median_evaluations_to_threshold":
                    float(np.median((gens[reached] + 1) * self.population))
                    if reached.any() else float("nan"),
                "median_final_J": float(np.median(self.histories[method][:, -1])),
                "median_max_abs_error": float(np.median(error)),
                "worst_max_abs_error": float(np.max(error)),
                "median_wall_time": float(np.median(self.wall_time[method])),
                "evaluations_per_run": float(np.median(self.nfev[method])),
            }
        return out


def compare_optimizers(scenario: Scenario, *, repeats: int | None = None,
                       progress: Callable[[int, int], None] | None = None,
                       executor: Executor | None = None) -> Comparison:
    """Run DE and PSO from R shared initial populations on the scenario's experiment.

    Parameters
    ----------
    scenario : Scenario
        Its ``[estimation]`` gives the experiment, F, CR, NP, G, the seed and R.
    repeats : int, optional
        R; default ``estimation.repeats``.
    progress : callable, optional
        Called as ``progress(done, total)`` after each seed (the CLI draws a bar).
    executor : concurrent.futures.Executor, optional
        Runs each seed as a task (a process pool: the seeds on several cores); default
        one after the other here. The result is the same (only ``wall_time`` differs).

    Returns
    -------
    Comparison

    References
    ----------
    Figure 3 (a) DE and (b) PSO; Eqs. 5-10.
    """
    refuse_many_inputs(scenario, "smcde.compare_optimizers")
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(repeats=repeats, progress=progress)
    return start_comparison(scenario, repeats=repeats, executor=executor).result(progress)


def _setup(scenario: Scenario):
    """The settings (full histories), the identification data and its criterion."""
    spec = replace(scenario.estimation, tol=0.0)  # full histories for both
    exp_rng, _ = streams(spec.seed)
    data = run_experiment(scenario, exp_rng)
    return spec, data, build_criterion(scenario, data)


def _seed(crit, spec, r: int) -> dict[str, tuple]:
    """Seed r: DE and PSO from its shared initial population; per method
    (history, x, nfev, wall seconds)."""
    seeds = np.random.SeedSequence([spec.seed, r]).spawn(3)
    init = initial_population(crit, spec.population, np.random.default_rng(seeds[0]))
    out = {}
    for method, seed in (("de", seeds[1]), ("pso", seeds[2])):
        start = time.perf_counter()
        run = minimize(crit, spec, method, np.random.default_rng(seed), init=init.copy())
        out[method] = (run.history, run.x, run.nfev, time.perf_counter() - start)
    return out


def _seed_task(scenario: Scenario, r: int) -> dict[str, tuple]:
    """:func:`_seed` in a worker: the criterion is built there (it is not picklable)."""
    spec, _, crit = _setup(scenario)
    return _seed(crit, spec, r)


class PendingComparison:
    """A comparison whose seeds run (or wait to run); :meth:`result` collects them."""

    def __init__(self, scenario: Scenario, repeats: int | None, executor: Executor | None):
        self._scenario = scenario
        check_memory(comparison_bytes(scenario, repeats))  # before the experiment runs
        self._spec, self._data, self._crit = _setup(scenario)
        self._repeats = repeats or self._spec.repeats
        if not nested():  # stated, or refused above --max-time, before any seed runs
            check_time(predict_searches(self._crit, self._spec,
                                        {"de": self._repeats, "pso": self._repeats},
                                        len(self._data.t), ("--repeats", "estimation.generations",
                                         "estimation.population")))
        self._futures: list[Future] | None = None if executor is None else [
            executor.submit(_seed_task, scenario, r) for r in range(self._repeats)]

    def result(self, progress: Callable[[int, int], None] | None = None) -> Comparison:
        """The :class:`Comparison`, once every seed has run (here, without an executor);
        ``progress(done, total)`` after each seed."""
        scenario, spec, crit, repeats = self._scenario, self._spec, self._crit, self._repeats
        truth = np.array([scenario.plant.b if k == "b" else scenario.plant.params[k]
                          for k in crit.names])
        hist: dict[str, list] = {"de": [], "pso": []}
        est: dict[str, list] = {"de": [], "pso": []}
        nfev: dict[str, list] = {"de": [], "pso": []}
        wall: dict[str, list] = {"de": [], "pso": []}
        for r in range(repeats):
            runs = _seed(crit, spec, r) if self._futures is None else self._futures[r].result()
            for method, (history, x, count, seconds) in runs.items():
                hist[method].append(history)
                est[method].append(x)
                nfev[method].append(count)
                wall[method].append(seconds)
            if progress is not None:
                progress(r + 1, repeats)
        lstsq = minimize(crit, spec, "lstsq", np.random.default_rng(0)).x if crit.linear \
            else None
        return Comparison(
            names=crit.names, true_values=truth,
            histories={k: np.array(v) for k, v in hist.items()},
            estimates={k: np.array(v) for k, v in est.items()},
            nfev={k: np.array(v) for k, v in nfev.items()},
            wall_time={k: np.array(v) for k, v in wall.items()},
            population=spec.population,
            threshold=scenario.estimation.tol or DEFAULT_THRESHOLD,
            lstsq=lstsq, data=self._data.description)


def start_comparison(scenario: Scenario, *, repeats: int | None = None,
                     executor: Executor | None = None) -> PendingComparison:
    """:func:`compare_optimizers` in two steps: with an ``executor`` every seed is
    submitted now, and :meth:`PendingComparison.result` collects them (so that two
    comparisons, or other work, can run at the same time)."""
    refuse_many_inputs(scenario, "smcde.compare_optimizers")
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(repeats=repeats)
    instance("executor", executor, Executor, what="a concurrent.futures.Executor", none=True)
    return PendingComparison(scenario, repeats, executor)
