"""Gain tuning: DE over controller gains, every population evaluated as one batch.

Cost of a gain vector theta (``[tune]`` weights):

    J(theta) = mean over plants of ( weight_ise * sum (y - y_d)^2 Ts
                                     + weight_tv * sum |u_{k+1} - u_k| ),

over the nominal plant, or over ``tune.plants`` plants sampled from ``[tune.vary]``
(for robustness). A diverged run costs +inf.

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
from ..engine.batch import run_variants
from ..engine.calibration import check_runs_time
from ..engine.variants import check_observer_keys
from ..errors import ResumeError, ScenarioError, SimulationError
from ..estimation.optimizers import FAILED, DESettings, Objective, at_bound, minimize
from ..estimation.pipeline import resolve
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO, instance, options
from ..runtime.checkpoint import Checkpoint
from ..runtime.lock import hold_folder
from ..runtime.resources import check_memory, tune_bytes
from ..runtime.timing import predicting_inside
from ..scenario.codes import SUPER_TWISTING_GAINS, Law
from ..scenario.rules import hurwitz_rows
from ..scenario.spec import Scenario
from ..scenario.study_schema import SCALAR_TUNABLE
from .sampling import parse_vary, sample_variants

__all__ = ["TuneResult", "tune", "tuning_variables"]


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
        Closed-loop runs simulated by this call: DE's (after a resume, only those of
        this call), the untuned gains' and the result's (evaluated once more each),
        and a resumed state's check.
    second_half, initial_second_half : ndarray, shape (plants,)
        max |y - y_d| over the second half of the run on each tuned plant (the nominal
        one when ``tune.plants = 0``) with the result's and with the untuned gains
        (+inf where diverged).
    kept_untuned : bool
        No candidate cost less than the untuned gains: the result is the untuned gains.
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
                "initial_second_half_error": self.initial_second_half.tolist()}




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


def tune(scenario: Scenario, *, workers: int | None = None, scheduler: object | None = None,
         progress: Callable[[int, int], None] | None = None,
         checkpoint_dir: str | Path | None = None, resume: bool = False) -> TuneResult:
    """Tune the gains of ``[tune.bounds]`` by DE (see the module docstring).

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
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(workers=workers, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)
    spec = scenario.tune
    check_memory(tune_bytes(scenario))  # population x plants per generation
    names, lower, upper = tuning_variables(scenario)
    if checkpoint_dir is not None:  # before any work: a second run on the folder stops here
        hold_folder(Path(checkpoint_dir).parent)
    # estimate once, not per generation, and keep the estimated f parameters too
    nominal = resolve(scenario)
    check_observer_keys(nominal, (f"controller.{name}" for name in names), "tune.bounds")
    plants: dict[str, np.ndarray] = {}
    if spec.plants:
        dists = [parse_vary(f"{k}={v}", source="tune.vary", scenario=scenario)
                 for k, v in spec.vary.items()]
        plants = sample_variants(dists, spec.plants, scenario.plant.order,
                                 np.random.default_rng([spec.seed, 1]))
    count = max(spec.plants, 1)
    runs = [0]  # closed-loop runs simulated by this call

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J per candidate row, and max |y - y_d| over the second half per row and plant."""
        gains = _gain_columns(scenario, names, theta)
        ok = hurwitz_rows(gains["controller.c"]) if "controller.c" in gains else \
            np.ones(len(theta), dtype=bool)
        out, half = np.full(len(theta), np.inf), np.full((len(theta), count), np.inf)
        if not ok.any():
            return out, half
        rows = np.flatnonzero(ok)
        variants = {k: np.repeat(v[rows], count, axis=0) for k, v in gains.items()}
        for key, values in plants.items():
            variants[key] = np.tile(values, (len(rows),) + (1,) * (values.ndim - 1))
        res = run_variants(nominal, variants, workers=workers, scheduler=scheduler)
        runs[0] += len(rows) * count
        m = res.metrics
        per_run = spec.weight_ise * m["integral_squared_error"] + \
            spec.weight_tv * m["control_total_variation"]
        bad = m["diverged"] | ~np.isfinite(per_run)
        per_run = np.where(bad, np.inf, per_run)
        out[rows] = per_run.reshape(len(rows), count).mean(axis=1)
        second = np.where(bad, np.inf, m["max_abs_tracking_error_second_half"])
        half[rows] = second.reshape(len(rows), count)
        return out, half

    initial = _initial_theta(nominal.scenario, names)  # defaulted gains written out
    initial_j, initial_half = (a[0] for a in evaluate(initial[None, :]))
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
                                resume=resume, validate=_state_check(names, lower, upper, cost,
                                                      spec.generations))
    # the whole run stated (over a minute) or refused (--max-time) before it starts
    check_runs_time(nominal, spec.population * count * (spec.generations + 1), threads=workers,
                    keys=("tune.population", "tune.generations", "tune.plants"))
    with predicting_inside():
        run = minimize(crit, settings, "de", np.random.default_rng([spec.seed, 2]),
                       progress=progress, checkpoint=checkpoint)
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
    tuned = scenario.with_values({**pinned_settings(nominal, names),
                                  **{f"controller.{k}": v for k, v in x.items()}})
    half = initial_half if kept else evaluate(best[None, :])[1][0]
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
    if spec.second_half == "no-worse" and not constrained:
        message += ("; the untuned gains cost +inf, so the second half was not constrained "
                    "(tune.second_half = \"no-worse\" needs a finite untuned cost)")
    return TuneResult(scenario=tuned, original=scenario, x=x,
                      fun=initial_cost if kept else run.fun, initial_cost=initial_cost,
                      nfev=run.nfev, nit=run.nit, history=run.history, message=message,
                      nominal=nominal, runs=runs[0], second_half=_frozen(half),
                      initial_second_half=_frozen(initial_half), kept_untuned=kept)


def _worst_ratio(half: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """max over plants of e_p / e_0,p per row (e_0,p = 0: 1 if e_p = 0 too, else inf);
    plants where the untuned gains diverged (e_0,p = inf) do not constrain."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(initial > 0, half / initial, np.where(half > 0, np.inf, 1.0))
    ratio = np.where(np.isfinite(initial), ratio, 1.0)
    return ratio.max(axis=1)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _progress_check(path: Path, state: dict[str, np.ndarray], rows: int, generations: int,
                    energies: np.ndarray) -> None:
    """The saved generation, history and evaluation count: whole, in range, consistent."""
    gen, hist, nfev = (state.get(k) for k in ("generation", "history", "nfev"))

    def whole(a: np.ndarray | None) -> bool:
        return a is not None and a.shape == () and a.dtype.kind in "iu"
    if not whole(gen) or not 0 <= int(gen) <= generations:
        raise ResumeError(f"cannot resume: {path}: the saved DE state is at generation "
                          f"{None if gen is None else gen.tolist()!r}, expected a whole number "
                          f"from 0 to tune.generations = {generations}")
    done = int(gen)
    if hist is None or hist.shape != (done + 1,) or hist.dtype.kind != "f" or \
            np.isnan(hist).any() or (np.diff(hist) > 0).any():
        raise ResumeError(f"cannot resume: {path}: the saved history of the best cost is not "
                          f"{done + 1} non-increasing costs (one per generation 0..{done})")
    best = float(np.min(energies))
    if not (hist[-1] == best or (best >= FAILED and np.isinf(hist[-1]))):
        raise ResumeError(f"cannot resume: {path}: the saved best cost {hist[-1]:.6g} is not "
                          f"the lowest cost of the saved population ({best:.6g})")
    if not whole(nfev) or not rows <= int(nfev) <= rows * (done + 1):
        raise ResumeError(f"cannot resume: {path}: the saved evaluation count "
                          f"{None if nfev is None else nfev.tolist()!r} is not possible after "
                          f"{done} generations of {rows} members (at most {rows * (done + 1)})")


def _state_check(names: list[str], lower: np.ndarray, upper: np.ndarray,
                 cost: Callable[[np.ndarray], np.ndarray], generations: int
                 ) -> Callable[[Path, dict[str, np.ndarray]], None]:
    """A checkpoint validator: a saved DE state inside the bounds, with true energies, at a
    generation the run can have reached."""
    def check(path: Path, state: dict[str, np.ndarray]) -> None:
        pop, energies = state.get("population"), state.get("energies")
        if pop is None or energies is None or pop.ndim != 2 or pop.shape[1] != len(names) \
                or energies.shape != (pop.shape[0],) or pop.shape[0] == 0:
            raise ResumeError(f"cannot resume: {path}: the DE state holds population "
                              f"{None if pop is None else pop.shape} and energies "
                              f"{None if energies is None else energies.shape}, expected "
                              f"(NP, {len(names)}) and (NP,)")
        # SciPy's unit cube to gains, as SciPy scales them
        x = 0.5 * (lower + upper) + (pop - 0.5) * np.abs(upper - lower)
        outside = ~((pop >= 0.0) & (pop <= 1.0))  # NaN counts as outside
        if outside.any():
            row, col = np.argwhere(outside)[0]
            gain = names[col].rsplit("_", 1)[0] if names[col][-1].isdigit() else names[col]
            raise ResumeError(f"cannot resume: {path}: member {row} of the saved DE state has "
                              f"{names[col]} = {x[row, col]:.6g} outside tune.bounds.{gain} = "
                              f"[{lower[col]:g}, {upper[col]:g}]")
        if not np.all(energies >= 0.0):  # NaN too: every cost is a sum of terms >= 0
            row = int(np.flatnonzero(~(energies >= 0.0))[0])
            raise ResumeError(f"cannot resume: {path}: member {row} of the saved DE state has "
                              f"cost {energies[row]:.6g}; a cost is never negative")
        best = int(np.argmin(energies))
        saved, now = float(energies[best]), float(cost(x[best][None, :])[0])
        same = not np.isfinite(now) if saved >= FAILED else \
            bool(np.isclose(now, saved, rtol=1e-9, atol=1e-12))
        if not same:
            gains = ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x[best]))
            raise ResumeError(f"cannot resume: {path}: the saved cost {saved:.6g} of the best "
                              f"member ({gains}) is not its cost computed now ({now:.6g})")
        _progress_check(path, state, pop.shape[0], generations, energies)
    return check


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
