"""The paper's Section 4 end to end, computed (``smcde reproduce`` writes it).

:func:`run_reproduction` runs the Section 4 motor as printed (``paper-motor``) and its
nearest feasible variant (``paper-motor-feasible``), each with the Eq. 11 compensator
(the paper) and without it, all else equal (the same estimate b_hat); the printed
motor once more over a long horizon, with and without; the DE-versus-PSO comparison
of Figure 3 on the printed scenario's identification experiment and on a harder one
(two unknowns, noisy data); and every law x compensation on the printed motor. It
writes nothing: :func:`smcde.reports.reproduce.reproduce` writes the figures,
``summary.json`` and ``REPORT.md`` from the returned :class:`Reproduction`.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from ..engine.metrics import Metrics, compute_metrics
from ..engine.simulate import SimulationResult, run_problem
from ..estimation.comparison import Comparison, start_comparison
from ..estimation.criterion import build_criterion
from ..estimation.identification import run_experiment
from ..estimation.optimizers import streams
from ..estimation.pipeline import resolve
from ..scenario.load import load_scenario
from ..scenario.spec import Scenario
from .compensation import CompensationStudy, compare_compensation

__all__ = ["run_reproduction", "Reproduction", "LongHorizon", "SCENARIOS", "harder_scenario",
           "LONG_HORIZON", "WINDOW", "HARDER_REPEATS"]

#: The scenarios ``smcde reproduce`` runs: the paper as printed, then the feasible variant.
SCENARIOS = ("paper-motor", "paper-motor-feasible")
#: Seeds of the harder identification at most (PSO takes about 0.8 s a run here).
HARDER_REPEATS = 10
#: Horizon (s) and window (s) of the long run of the printed motor.
LONG_HORIZON, WINDOW = 200.0, 20.0

# one closed-loop run and its metrics
_Run = tuple[SimulationResult, Metrics]


@dataclass(frozen=True)
class LongHorizon:
    """The printed motor over a long horizon, with the compensator and without.

    Attributes
    ----------
    t_final, window : float
        Seconds.
    max_error : dict of str to ndarray
        ``"paper"`` / ``"none"`` -> max |y - y_d| in each window.
    max_lambda : dict of str to ndarray
        max over i of |lambda_i| in each window.
    runs : dict of str to SimulationResult
        ``"paper"`` / ``"none"``: the two long runs.
    """

    t_final: float
    window: float
    max_error: dict[str, np.ndarray]
    max_lambda: dict[str, np.ndarray]
    runs: dict[str, SimulationResult]


@dataclass(frozen=True)
class Reproduction:
    """Everything ``smcde reproduce`` computes.

    Attributes
    ----------
    scenarios : dict of str to Scenario
        The scenarios of :data:`SCENARIOS`, as loaded.
    harder_scenario : Scenario
        The scenario of the harder identification (:func:`harder_scenario`).
    runs : dict of str to (SimulationResult, Metrics)
        Per scenario name, with the Eq. 11 compensator (the paper's design).
    without : dict of str to (SimulationResult, Metrics)
        The same scenarios and estimate, compensator off (``controller.compensation = "none"``).
    long_horizon : LongHorizon
    comparison : Comparison
        DE against PSO on the printed scenario's experiment (Figure 3).
    harder : Comparison
        DE against PSO on two unknowns (b and tau of ``liu-motor`` written as
        x2' = -x2 / tau + b u + d), noisy data, J not quadratic in tau.
    compensation : CompensationStudy
        Every law x compensation on the printed motor, with the same estimate
        (``smcde compensation paper-motor --laws smc,super-twisting``).
    """

    scenarios: dict[str, Scenario]
    harder_scenario: Scenario
    runs: dict[str, _Run]
    without: dict[str, _Run]
    long_horizon: LongHorizon
    comparison: Comparison
    harder: Comparison
    compensation: CompensationStudy


def harder_scenario() -> Scenario:
    """``liu-motor`` as x2' = -x2 / tau + b u + d, with b and tau estimated from noisy data.

    J is not quadratic in tau, so least squares does not give the minimiser and the
    optimisers have to search. The noise std 1.0 on x_n' is about 3 % of b u at the
    excitation's peak. The comparison's threshold is the minimum of J, found by a
    local Nelder-Mead search started at the true values, plus 1e-6 of it.
    """
    sc = load_scenario("liu-motor").with_values({
        "plant.f": "-x2/tau", "plant.params": {"tau": 0.04}, "controller.params": {},
        "controller.b_hat": "estimate",
        "estimation.parameters": {"b": [1.0, 300.0], "tau": [0.005, 0.5]},
        "estimation.noise": 1.0})
    from scipy import optimize  # here: scipy.optimize costs 0.2 s of every start-up

    data = run_experiment(sc, streams(sc.estimation.seed)[0])
    crit = build_criterion(sc, data)
    found = optimize.minimize(lambda p: float(crit.evaluate(p[None, :])[0]), [133.0, 0.04],
                              method="Nelder-Mead",
                              options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 20000})
    return sc.with_values({"estimation.tol": float(found.fun * (1 + 1e-6))})


def _windows(r: SimulationResult, window: float) -> tuple[np.ndarray, np.ndarray]:
    index = np.minimum((r.t // window).astype(int), int(round(r.t[-1] / window)) - 1)
    count = index.max() + 1
    err = np.zeros(count)
    lam = np.zeros(count)
    np.maximum.at(err, index, np.abs(r.tracking_error))
    np.maximum.at(lam, index, np.max(np.abs(r.lambda_), axis=1))
    return err, lam


def _pair(scenario: Scenario, estimation=None) -> tuple[_Run, _Run]:
    """The scenario with the compensator and without it, with one and the same estimate
    (``estimation``, else estimated here when b_hat = "estimate")."""
    paper = resolve(scenario, estimation=estimation) if estimation is not None \
        else resolve(scenario)
    off = scenario.with_values({"controller.compensation": "none"})
    none = resolve(off, estimation=paper.controller.estimation) \
        if paper.controller.estimation is not None else resolve(off)
    runs = []
    for problem in (paper, none):
        result = run_problem(problem)
        runs.append((result, compute_metrics(result)))
    return runs[0], runs[1]


def run_reproduction(*, repeats: int | None = None,
                     progress: Callable[[int, int], None] | None = None,
                     executor: Executor | None = None) -> Reproduction:
    """Run Section 4 as printed and its feasible variant (see the module docstring).

    Parameters
    ----------
    repeats : int, optional
        Seeds R of the DE/PSO comparison of Figure 3; default ``estimation.repeats``
        (30). The harder identification uses min(R, :data:`HARDER_REPEATS`).
    progress : callable, optional
        ``progress(done, total)`` after each comparison seed.
    executor : concurrent.futures.Executor, optional
        Runs the comparisons' seeds (a process pool: on the other cores, while the closed
        loops run here); default here, one after the other. The same results either way
        (only the comparisons' wall times differ).
    """
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    hard = harder_scenario()
    # the seeds go first: they are most of the work, and the closed loops run meanwhile
    pending = [start_comparison(scenarios["paper-motor"], repeats=repeats, executor=executor),
               start_comparison(hard, repeats=min(repeats or hard.estimation.repeats,
                                                  HARDER_REPEATS), executor=executor)]
    runs, without = {}, {}
    for name, scenario in scenarios.items():
        runs[name], without[name] = _pair(scenario)
    estimate = runs["paper-motor"][0].estimation  # the experiment does not depend on t_final
    long = scenarios["paper-motor"].with_values({"simulation.t_final": LONG_HORIZON})
    (lp, _), (ln, _) = _pair(long, estimate)
    horizon = LongHorizon(t_final=LONG_HORIZON, window=WINDOW, max_error={}, max_lambda={},
                          runs={"paper": lp, "none": ln})
    for key, r in horizon.runs.items():
        horizon.max_error[key], horizon.max_lambda[key] = _windows(r, WINDOW)
    study = compare_compensation(scenarios["paper-motor"], laws=("smc", "super-twisting"),
                                 estimation=estimate)
    comparison, harder = (p.result(progress) for p in pending)
    return Reproduction(scenarios=scenarios, harder_scenario=hard, runs=runs, without=without,
                        long_horizon=horizon, comparison=comparison, harder=harder,
                        compensation=study)
