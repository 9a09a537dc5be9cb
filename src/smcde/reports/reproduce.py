"""``smcde reproduce``: the paper's Section 4 end to end, and ``REPORT.md``.

Runs the Section 4 motor as printed (``paper-motor``) and its nearest feasible
variant (``paper-motor-feasible``), each with the Eq. 11 compensator (the paper)
and without it, all else equal (the same estimate b_hat); the printed motor once
more over a long horizon, with and without; the DE-versus-PSO comparison of
Figure 3 on the printed scenario's identification experiment and on a harder one
(two unknowns, noisy data); the figures; ``summary.json``; and a report whose every
conclusion is a number from these runs, whichever way it falls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..engine.metrics import Metrics, compute_metrics
from ..engine.simulate import SimulationResult, run_problem
from ..estimation.comparison import Comparison, compare_optimizers
from ..estimation.criterion import build_criterion
from ..estimation.identification import run_experiment
from ..estimation.optimizers import streams
from ..estimation.pipeline import resolve
from ..files import atomic_write_text
from ..scenario.load import load_scenario
from ..scenario.spec import Scenario
from ..studies.compensation import CompensationStudy, compare_compensation
from .compensation_plots import write_overlay
from .compensation_report import write_compensation_study
from .outputs import to_json, versions, write_comparison, write_simulation
from .reproduce_text import render_report

__all__ = ["reproduce", "Reproduction", "LongHorizon", "SCENARIOS", "harder_scenario",
           "LONG_HORIZON", "scalar_metrics"]

#: The scenarios ``smcde reproduce`` runs: the paper as printed, then the feasible variant.
SCENARIOS = ("paper-motor", "paper-motor-feasible")
#: Seeds of the harder identification at most (PSO takes about 0.8 s a run here).
HARDER_REPEATS = 10
#: Horizon (s) and window (s) of the long run of the printed motor.
LONG_HORIZON, WINDOW = 200.0, 20.0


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
    """

    t_final: float
    window: float
    max_error: dict[str, np.ndarray]
    max_lambda: dict[str, np.ndarray]


@dataclass(frozen=True)
class Reproduction:
    """Everything ``smcde reproduce`` computed.

    Attributes
    ----------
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
    report, summary : Path
        The written ``REPORT.md`` and ``summary.json``.
    """

    runs: dict[str, tuple[SimulationResult, Metrics]]
    without: dict[str, tuple[SimulationResult, Metrics]]
    long_horizon: LongHorizon
    comparison: Comparison
    harder: Comparison
    compensation: CompensationStudy
    report: Path
    summary: Path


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


def scalar_metrics(m: Metrics) -> dict:
    """The scalar entries of ``metrics.json`` (the feasibility report left out)."""
    return {k: v for k, v in m.to_dict().items() if not isinstance(v, dict)}


def _windows(r: SimulationResult, window: float) -> tuple[np.ndarray, np.ndarray]:
    index = np.minimum((r.t // window).astype(int), int(round(r.t[-1] / window)) - 1)
    count = index.max() + 1
    err = np.zeros(count)
    lam = np.zeros(count)
    np.maximum.at(err, index, np.abs(r.tracking_error))
    np.maximum.at(lam, index, np.max(np.abs(r.lambda_), axis=1))
    return err, lam


def _pair(scenario: Scenario, out: Path | None
          ) -> tuple[tuple[SimulationResult, Metrics], tuple[SimulationResult, Metrics]]:
    """The scenario with the compensator and without it, with one and the same estimate."""
    paper = resolve(scenario)
    off = scenario.with_values({"controller.compensation": "none"})
    none = resolve(off, estimation=paper.controller.estimation) \
        if paper.controller.estimation is not None else resolve(off)
    runs = []
    for problem, folder, figures in ((paper, out, True),
                                     (none, out / "without-compensator" if out else None, False)):
        result = run_problem(problem)
        metrics = compute_metrics(result)
        if folder is not None:  # the comparison figure (compensation.png) shows both
            write_simulation(result, metrics, folder, figures=figures)
        runs.append((result, metrics))
    return runs[0], runs[1]


def reproduce(out_dir: str | Path, *, repeats: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> Reproduction:
    """Run Section 4 as printed and its feasible variant; write figures and REPORT.md.

    Parameters
    ----------
    out_dir : path
        Output folder (created); one sub-folder per scenario, each with a
        ``without-compensator`` sub-folder.
    repeats : int, optional
        Seeds R of the DE/PSO comparison of Figure 3; default ``estimation.repeats``
        (30). The harder identification uses min(R, :data:`HARDER_REPEATS`).
    progress : callable, optional
        ``progress(done, total)`` after each comparison seed.
    """
    out = Path(out_dir)
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    comparison = compare_optimizers(scenarios["paper-motor"], repeats=repeats,
                                    progress=progress)
    write_comparison(comparison, out, seed=scenarios["paper-motor"].estimation.seed)
    hard = harder_scenario()
    harder = compare_optimizers(hard, repeats=min(repeats or hard.estimation.repeats,
                                                  HARDER_REPEATS), progress=progress)
    write_comparison(harder, out / "harder-identification", seed=hard.estimation.seed)
    runs, without = {}, {}
    for name, scenario in scenarios.items():
        runs[name], without[name] = _pair(scenario, out / name)
        write_overlay({"Eq. 11 compensator (paper)": runs[name][0],
                       "no compensator": without[name][0]},
                      out / name / "compensation.png",
                      title=f"{name}: with and without the Eq. 11 compensator")
    long = scenarios["paper-motor"].with_values({"simulation.t_final": LONG_HORIZON})
    (lp, _), (ln, _) = _pair(long, None)
    horizon = LongHorizon(t_final=LONG_HORIZON, window=WINDOW, max_error={}, max_lambda={})
    for key, r in (("paper", lp), ("none", ln)):
        horizon.max_error[key], horizon.max_lambda[key] = _windows(r, WINDOW)
    write_overlay({"Eq. 11 compensator (paper)": lp, "no compensator": ln},
                  out / "paper-motor-long.png",
                  title=f"paper-motor over {LONG_HORIZON:g} s, with and without Eq. 11")
    study = compare_compensation(scenarios["paper-motor"], laws=("smc", "super-twisting"),
                                 estimation=runs["paper-motor"][0].estimation)
    write_compensation_study(study, out / "compensation")
    summary = atomic_write_text(out / "summary.json", to_json(_summary(
        runs, without, horizon, comparison, harder, study)))
    text = render_report(scenarios, runs, without, horizon, comparison, harder, study)
    report = atomic_write_text(out / "REPORT.md", text)
    return Reproduction(runs=runs, without=without, long_horizon=horizon,
                        comparison=comparison, harder=harder, compensation=study,
                        report=report, summary=summary)


def _summary(runs, without, horizon: LongHorizon, comparison: Comparison,
             harder: Comparison, study: CompensationStudy) -> dict:
    return {
        "closed_loop": {name: {"paper": scalar_metrics(runs[name][1]),
                               "none": scalar_metrics(without[name][1])} for name in runs},
        "long_horizon": {"scenario": "paper-motor", "t_final": horizon.t_final,
                         "window": horizon.window,
                         "max_abs_tracking_error": {k: v.tolist()
                                                    for k, v in horizon.max_error.items()},
                         "max_abs_lambda": {k: v.tolist()
                                            for k, v in horizon.max_lambda.items()}},
        "estimation": {"figure3": comparison.summary(), "harder": harder.summary(),
                       "harder_threshold": harder.threshold},
        "compensation": study.to_dict(),
        "versions": versions(),
    }
