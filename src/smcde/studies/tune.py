"""Gain tuning: DE over controller gains, every population evaluated as one batch.

Cost of a gain vector theta (``[tune]`` weights):

    J(theta) = mean over plants of ( weight_ise * sum (y - y_d)^2 Ts / ISE_0
                                     + weight_tv * sum |u_{k+1} - u_k| / TV_0 ),

over the nominal plant, or over ``tune.plants`` plants sampled from ``[tune.vary]``
(for robustness). A diverged run costs +inf. The terms follow the plant's scale: by
default (neither ``tune.weight_ise`` nor ``tune.weight_tv`` written, ``tune.normalise``
true) ISE_0 and TV_0 are the untuned gains' mean ISE and TV(u) over the same plants and
noise streams, and both weights are 1, so the untuned gains cost 2, one half per term,
whatever the units (a maglev in metres and amperes: ISE 4e-9 against TV 9.7e-4 made the
unscaled cost 99.9996 % TV, and tuning smoothed u and worsened the error). The result's
``tuned.toml`` carries them as ``tune.ise_scale`` and ``tune.tv_scale``, so that its
cost is on the same scale (:func:`smcde.tune_cost`). Weights the user writes keep their
meaning: ISE_0 = TV_0 = 1 (defaults weight_ise = 1, weight_tv = 1e-4), as before.

With ``tune.second_half = "no-worse"`` (the default) the tuned gains may not worsen
the untuned gains' max |y - y_d| over the second half of the run, e_0,p, on any tuned
plant p: a candidate with r = max_p e_p / e_0,p > 1 costs J + J_0 r, above the
untuned cost J_0, so it never wins over the untuned gains. ``"free"`` minimises J
alone. Either way the result is the better of DE's best and the untuned gains (by
that cost): when no candidate beats them, the untuned gains are kept and the
message says so; when every cost, the untuned gains' included, is +inf, tuning
fails (:class:`smcde.SimulationError`). The tunable gains are
``c`` (c_1..c_{n-1}; c_n = 1 stays), ``eta``, ``k``, ``m`` (every m_i) and
``boundary_layer``, for ``law = "super-twisting"`` ``k1``, ``k2`` and
``antiwindup_gain``, and the gains of the controller's observer (those its declaration
lists, :mod:`smcde.control.observers.registry`: ``observer_epsilon`` of the high-gain
observer, ``observer_lipschitz`` of Levant's differentiator, ``observer_process_noise``
and ``observer_measurement_noise`` of the extended Kalman filter), each inside
``[tune.bounds]``.
DE is the same SciPy DE/rand/1/bin runner as the estimation, with ``[tune]``'s F, CR,
NP, G and seed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..control.noise_layer import pinned_settings
from ..engine.calibration import check_runs_time
from ..engine.variants import check_observer_keys
from ..errors import ScenarioError, SimulationError
from ..estimation.optimizers import DESettings, Objective, at_bound, minimize
from ..estimation.pipeline import resolve
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO, instance, options
from ..runtime.checkpoint import Checkpoint
from ..runtime.lock import hold_folder
from ..runtime.resources import check_memory, tune_bytes
from ..runtime.timing import predicting_inside
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.codes import SUPER_TWISTING_GAINS, Law
from ..scenario.rules import hurwitz_rows
from ..scenario.spec import Scenario
from ..scenario.study_schema import SCALAR_TUNABLE
from .channels_tune import ChannelsTuneResult, tune_channels
from .tune_cost import (
    TuneCost,
    _combine,
    _costs,
    _frozen,
    _metrics,
    check_noise_seeds,
    cost_scales,
    noise_streams,
    tune_cost,
    tuned_plants,
)
from .tune_state import state_check

__all__ = ["TuneResult", "TuneCost", "tune", "tune_cost", "tuning_variables", "noise_streams",
           "tuned_plants"]  # TuneCost .. tuned_plants: smcde.studies.tune_cost


@dataclass(frozen=True)
class TuneResult:
    """The tuned gains.

    Attributes
    ----------
    scenario : Scenario
        The scenario with the tuned gains (``b_hat = "estimate"`` kept as it was).
    original : Scenario
    x : dict of str to float or list
        Tuned value of each gain (lists for c and m).
    fun, initial_cost : float
        Cost of the tuned and of the original gains.
    nfev, nit : int
        Gain vectors DE evaluated (each costs ``max(tune.plants, 1)`` closed-loop runs,
        except non-Hurwitz ones, which cost +inf without a run) and generations.
    history : ndarray, shape (nit + 1,)
        Best cost per generation, generation 0 first.
    message : str
    runs : int
        Closed-loop runs of the whole study: DE's, the untuned gains' and the result's
        (evaluated once more each), each plants x ``tune.noise_seeds`` runs; after a
        resume the same count as the uninterrupted run (the runs before the interruption
        are counted from the saved state, the resumed state's check is not counted).
    second_half, initial_second_half : ndarray, shape (plants,)
        max |y - y_d| over the second half of the run on each tuned plant (the nominal
        one when ``tune.plants = 0``) with the result's and with the untuned gains
        (+inf where diverged).
    kept_untuned : bool
        No candidate cost less than the untuned gains: the result is the untuned gains.
    noise_streams : tuple of int
        The sensor's noise streams every gain vector ran on (common random numbers:
        ``sensor.stream + s``, s < ``tune.noise_seeds``).
    """

    scenario: Scenario
    original: Scenario
    x: dict
    fun: float
    initial_cost: float
    nfev: int
    nit: int
    history: NDArray[np.float64]
    message: str
    nominal: Problem | None = field(default=None, repr=False, compare=False)
    runs: int = 0
    second_half: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    initial_second_half: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    kept_untuned: bool = False
    noise_streams: tuple[int, ...] = ()

    def tuned_problem(self) -> Problem:
        """The nominal problem with the tuned gains (its estimate b_hat kept, not redone)."""
        if self.nominal is None:
            return resolve(self.scenario)
        gains = {f"controller.{k}": v for k, v in self.x.items()}
        return resolve(self.nominal.scenario.with_values(gains))

    def to_dict(self) -> dict:
        """JSON-ready summary (history left to ``tune_history.csv``)."""
        return {"x": self.x, "fun": self.fun, "initial_cost": self.initial_cost,
                "nfev": self.nfev, "nit": self.nit, "message": self.message,
                "runs": self.runs, "kept_untuned": self.kept_untuned,
                "second_half_error": self.second_half.tolist(),
                "initial_second_half_error": self.initial_second_half.tolist(),
                "noise_streams": list(self.noise_streams)}




def tuning_variables(scenario: Scenario) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names of the DE coordinates and their bounds, from ``[tune.bounds]``."""
    bounds = scenario.tune.bounds
    if not bounds:
        raise ScenarioError("tune.bounds: no gain to tune; give bounds, e.g. eta = [5.0, 20.0]")
    n = scenario.plant.order
    names, lower, upper = [], [], []
    law = scenario.controller.law_code
    for gain, bound in bounds.items():
        needs = Law.SUPER_TWISTING if gain in SUPER_TWISTING_GAINS else \
            Law.SMC if gain == "eta" else law
        if needs != law:
            raise ScenarioError(f"tune.bounds.{gain}: controller.law = \"{law.key}\" does not "
                                f"use {gain}; it is a gain of law = \"{needs.key}\"")
        if gain == "c" and n == 1:
            raise ScenarioError("tune.bounds.c: order 1 has no free surface coefficient")
        width = {"c": n - 1, "m": n}.get(gain, 1)
        # one pair shared by every component, or one pair per component
        pairs = bound if isinstance(bound[0], tuple) else (bound,) * width
        for j, (lo, hi) in enumerate(pairs):
            names.append(f"{gain}_{j + 1}" if gain in ("c", "m") else gain)
            lower.append(lo)
            upper.append(hi)
    return names, np.array(lower), np.array(upper)


def _gain_columns(scenario: Scenario, names: list[str], theta: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """Batch variants for candidate rows theta (S, dims)."""
    n = scenario.plant.order
    cols: dict[str, np.ndarray] = {}
    if any(k.startswith("c_") for k in names):
        c = np.tile(np.array(scenario.controller.c), (len(theta), 1))
        for j in range(n - 1):
            c[:, j] = theta[:, names.index(f"c_{j + 1}")]
        cols["controller.c"] = c
    if any(k.startswith("m_") for k in names):
        cols["controller.m"] = np.column_stack([theta[:, names.index(f"m_{j + 1}")]
                                                for j in range(n)])
    for gain in SCALAR_TUNABLE:
        if gain in names:
            cols[f"controller.{gain}"] = theta[:, names.index(gain)]
    return cols


def tune(scenario: Scenario | ChannelsScenario, *, workers: int | None = None,
         scheduler: object | None = None, progress: Callable[[int, int], None] | None = None,
         checkpoint_dir: str | Path | None = None, resume: bool = False
         ) -> TuneResult | ChannelsTuneResult:
    """Tune the gains of ``[tune.bounds]`` by DE (see the module docstring).

    A multi-input scenario tunes the gains of every channel and returns a
    :class:`~smcde.studies.channels_tune.ChannelsTuneResult`
    (:func:`~smcde.studies.channels_tune.tune_channels`; ``scheduler`` is not built
    for it).

    Parameters
    ----------
    scenario : Scenario
    workers, scheduler, progress
        As for :func:`smcde.simulate_batch` (progress per generation).
    checkpoint_dir : path, optional
        Save the DE state after every generation there; with ``resume``, continue
        from it (the result equals an uninterrupted run). A resumed state must lie
        inside ``[tune.bounds]`` and the saved cost of its best member must equal
        that cost computed again. Its parent folder is locked for this process
        (:func:`smcde.runtime.lock.hold_folder`) until it ends.

    Returns
    -------
    TuneResult

    Raises
    ------
    ScenarioError
        If no gain has bounds, or ``[tune.vary]`` is malformed.
    ResumeError
        A saved DE state that is not this run's or not intact (see
        :class:`smcde.runtime.checkpoint.Checkpoint`), outside the bounds, or
        whose best cost is not what it costs.
    FolderLockedError
        Another process holds the folder of ``checkpoint_dir``.
    """
    if isinstance(scenario, ChannelsScenario):  # the gains per channel: .channels_tune
        if scheduler is not None:
            refuse_many_inputs(scenario, "smcde.tune with scheduler=")
        return tune_channels(scenario, workers=workers, progress=progress,
                             checkpoint_dir=checkpoint_dir, resume=resume)
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(workers=workers, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)
    spec = scenario.tune
    check_memory(tune_bytes(scenario))  # population x plants per generation
    names, lower, upper = tuning_variables(scenario)
    check_noise_seeds(scenario)
    if checkpoint_dir is not None:  # before any work: a second run on the folder stops here
        hold_folder(Path(checkpoint_dir).parent)
    # estimate once, not per generation, and keep the estimated f parameters too
    nominal = resolve(scenario)
    check_observer_keys(nominal, (f"controller.{name}" for name in names), "tune.bounds")
    plants = tuned_plants(scenario)
    count = max(spec.plants, 1)
    seeds = noise_streams(nominal.scenario)
    scales = None  # the cost's divisors ISE_0, TV_0: from the untuned gains' batch below
    runs = [0]  # closed-loop runs of the study (restored from a resumed DE state)

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J per candidate row, and max |y - y_d| over the second half per row and plant."""
        gains = _gain_columns(scenario, names, theta)
        ok = hurwitz_rows(gains["controller.c"]) if "controller.c" in gains else \
            np.ones(len(theta), dtype=bool)
        out, half = np.full(len(theta), np.inf), np.full((len(theta), count), np.inf)
        if not ok.any():
            return out, half
        rows = np.flatnonzero(ok)
        j, h = _costs(nominal, spec, {k: v[rows] for k, v in gains.items()}, plants, seeds,
                      workers=workers, scheduler=scheduler, scales=scales)
        runs[0] += len(rows) * count * len(seeds)
        out[rows], half[rows] = j, h
        return out, half

    initial = _initial_theta(nominal.scenario, names)  # defaulted gains written out
    # the untuned gains' batch gives J_0 and the cost's divisors ISE_0, TV_0 (1 and 1
    # with weights the user wrote): :func:`cost_scales`
    first = _metrics(nominal, _gain_columns(scenario, names, initial[None, :]), plants, seeds,
                     rows=1, workers=workers, scheduler=scheduler)
    runs[0] += count * len(seeds)
    scales = cost_scales(spec, first)
    initial_j, initial_half = (a[0] for a in _combine(spec, first, 1, plants, seeds, scales))
    # the constraint holds where the untuned gains have a finite cost to keep
    constrained = spec.second_half == "no-worse" and bool(np.isfinite(initial_j))

    def cost(theta: np.ndarray) -> np.ndarray:
        j, half = evaluate(theta)
        if not constrained:
            return j
        ratio = _worst_ratio(half, initial_half)
        return np.where(ratio > 1.0, j + initial_j * ratio, j)

    crit = Objective(names=tuple(names), lower=lower, upper=upper, evaluate=cost, form="tune")
    settings = DESettings(F=spec.F, CR=spec.CR, population=spec.population,
                          generations=spec.generations, tol=0.0)
    checkpoint = None
    if checkpoint_dir is not None:
        checkpoint = Checkpoint(checkpoint_dir, {"kind": "tune", "scenario": scenario.to_dict()},
                                resume=resume, validate=state_check(
                                    names, lower, upper, cost, spec.generations,
                                    count * len(seeds)))
    # the whole run stated (over a minute) or refused (--max-time) before it starts
    check_runs_time(nominal, spec.population * count * len(seeds) * (spec.generations + 1),
                    threads=workers, keys=("tune.population", "tune.generations",
                                           "tune.plants", "tune.noise_seeds"))
    with predicting_inside():
        run = minimize(crit, settings, "de", np.random.default_rng([spec.seed, 2]),
                       progress=progress, checkpoint=checkpoint, runs=runs)
    initial_cost = float(initial_j)  # the untuned gains' cost (ratio 1: no penalty)
    if not np.isfinite(run.fun) and not np.isfinite(initial_cost):
        raise SimulationError(
            f"tune: every cost is +inf: the untuned gains and all {run.nfev} gain vectors DE "
            f"tried diverged (or have a non-Hurwitz c) on at least one of the {count} "
            "tuned plant(s); nothing tuned, no tuned.toml: check the scenario with "
            "smcde simulate, or move tune.bounds")
    kept = not run.fun < initial_cost
    best = initial if kept else run.x
    x = _as_gains(scenario, names, best)
    tuned = scenario.with_values({**pinned_settings(nominal, names), **scales.pinned(),
                                  **{f"controller.{k}": v for k, v in x.items()}})
    # the result's cost and second half as re-simulated: on the same noise streams (and
    # plants) as DE's, so they equal run.fun and what the tuned scenario gives
    fun, half = (initial_j, initial_half) if kept else (a[0] for a in evaluate(best[None, :]))
    message = run.message
    if kept:
        message += (f"; no gain vector cost less than the untuned gains ({initial_cost:.6g}"
                    + (" with the second half no worse" if constrained else "")
                    + "): the untuned gains are kept")
    else:
        near = at_bound(names, run.x, lower, upper)
        if near:
            message += (f"; {', '.join(near)} at a bound of tune.bounds: the optimum may lie "
                        "outside, consider widening them")
    if scales.source != "weights":  # the normalised cost: say on which scale
        message += (f"; cost = {spec.weight_ise:g} ISE / {scales.ise:.6g} + "
                    f"{spec.weight_tv:g} TV(u) / {scales.tv:.6g} ({scales.source})")
    if spec.second_half == "no-worse" and not constrained:
        message += ("; the untuned gains cost +inf, so the second half was not constrained "
                    "(tune.second_half = \"no-worse\" needs a finite untuned cost)")
    return TuneResult(scenario=tuned, original=scenario, x=x,
                      fun=float(fun), initial_cost=initial_cost,
                      nfev=run.nfev, nit=run.nit, history=run.history, message=message,
                      nominal=nominal, runs=runs[0], second_half=_frozen(half),
                      initial_second_half=_frozen(initial_half), kept_untuned=kept,
                      noise_streams=tuple(int(v) for v in seeds))


def _worst_ratio(half: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """max over plants of e_p / e_0,p per row (e_0,p = 0: 1 if e_p = 0 too, else inf);
    plants where the untuned gains diverged (e_0,p = inf) do not constrain."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(initial > 0, half / initial, np.where(half > 0, np.inf, 1.0))
    ratio = np.where(np.isfinite(initial), ratio, 1.0)
    return ratio.max(axis=1)


def _initial_theta(scenario: Scenario, names: list[str]) -> np.ndarray:
    c = scenario.controller
    values = []
    for k in names:
        gain, _, index = k.rpartition("_") if k[-1].isdigit() else (k, "", "")
        if gain in ("c", "m"):
            values.append(getattr(c, gain)[int(index) - 1])
        else:
            values.append(getattr(c, k))
    return np.array(values, dtype=float)


def _as_gains(scenario: Scenario, names: list[str], theta: np.ndarray) -> dict:
    cols = _gain_columns(scenario, names, theta[None, :])
    return {k.split(".", 1)[1]: (v[0].tolist() if v.ndim == 2 else float(v[0]))
            for k, v in cols.items()}
