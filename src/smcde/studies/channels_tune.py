"""Gain tuning of a multi-input scenario: DE over the gains of every channel.

What :func:`smcde.tune` does for a :class:`~smcde.scenario.channels.ChannelsScenario`
(docs/many-inputs.md). The coordinates are the gains of ``[tune.bounds]`` per channel
(``eta_i``, ``k_i``, ``boundary_layer_i``; ``c_i_j`` for the free c_ij, j < n_i, of
channel i, c_in = 1 kept; ``m_i_j`` for its poles), every candidate of a generation one
row of the multi-input batch (:func:`~smcde.engine.channels_batch.run_channels_variants`,
whose rows equal single runs bit for bit).

The cost of a gain vector theta is the single-input cost's terms per channel, each
normalised by the untuned run's value of that channel, then combined over the channels
(``tune.over_channels``)::

    J_i(theta) = weight_ise * ISE_i / ISE_0,i + weight_tv * TV(u_i) / TV_0,i
    J(theta)   = mean over plants of ( sum_i J_i )          ("sum", the default)
    J(theta)   = mean over plants of ( max_i J_i )          ("worst")

with ISE_i = sum_k (y_i - y_d_i)^2 Ts over the run (computed as rms_i^2 N Ts from the
batch's rms over the N samples) and TV(u_i) = sum_k |u_i,k+1 - u_i,k|. By default
(``tune.normalise``: neither weight written) ISE_0,i and TV_0,i are the untuned gains'
mean ISE_i and TV(u_i) over the tuned plants and both weights are 1, so each channel's
untuned cost is 2 whatever its units (a joint in radians beside one in metres), and the
untuned gains cost 2 m with "sum" and 2 with "worst". ``tuned.toml`` carries them as
``tune.ise_scale`` and ``tune.tv_scale`` (lists per channel), so that
:func:`channels_tune_cost` of it is the reported cost. Weights the user writes keep
their meaning, unscaled (ISE_0,i = TV_0,i = 1; defaults 1 and 1e-4), as single-input.

Why "sum" by default: DE is credited for improving any channel, and a channel whose cost
cannot move (its actuator never saturates, its error is at the floor of the sampling)
does not hide the others; "worst" minimises the largest normalised cost, for a user who
wants the channels balanced. Neither lets one channel be traded for another's error
over the second half: with ``tune.second_half = "no-worse"`` (the default) the tuned
gains may not worsen the untuned max |y_i - y_d_i| over the second half, e_0,p,i, on any
channel of any tuned plant: a candidate with r = max_p,i e_p,i / e_0,p,i > 1 costs
J + J_0 r, above the untuned cost J_0, so it never wins over the untuned gains. The
result is the better of DE's best and the untuned gains (by that cost). A candidate
whose c of some channel is not Hurwitz, or whose run diverges or meets a singular
B_hat(x_k), costs +inf. With ``tune.plants`` > 0 every candidate runs on the same
sampled plants (``[tune.vary]`` of ``plant.params.NAME`` / ``controller.params.NAME``,
seed ``[tune.seed, 1]``). DE is the runner of the single-input tune, seed
``[tune.seed, 2]``: the same seed gives the same result.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..engine.channels_batch import run_channels_variants
from ..errors import ScenarioError, SimulationError
from ..estimation.optimizers import DESettings, Objective, at_bound, minimize
from ..model.channels import ChannelsProblem, resolve_channels
from ..runtime.arguments import instance, options
from ..runtime.checkpoint import Checkpoint
from ..runtime.lock import hold_folder
from ..scenario.channels import ChannelsScenario
from ..scenario.rules import hurwitz_rows
from .channels_sampling import parse_channels_vary
from .sampling import sample_variants
from .tune_state import state_check

__all__ = ["ChannelsTuneResult", "ChannelsTuneCost", "ChannelsCostScales", "tune_channels",
           "channels_tune_cost", "channels_tuning_variables", "channels_tuned_plants"]

_SCALAR = ("eta", "k", "boundary_layer")
_WHAT = "a ChannelsScenario (smcde.load_scenario of a multi-input file)"


@dataclass(frozen=True)
class ChannelsCostScales:
    """The divisors of the cost's terms per channel (module docstring).

    Attributes
    ----------
    ise, tv : tuple of float
        ISE_0,i and TV_0,i (ones: the cost is not normalised).
    source : str
        How they were chosen, for the report.
    """

    ise: tuple[float, ...]
    tv: tuple[float, ...]
    source: str

    def pinned(self) -> dict[str, list[float]]:
        """The ``tune.*`` values that make a scenario cost on these scales."""
        if self.source == "weights":
            return {}
        return {"tune.ise_scale": list(self.ise), "tune.tv_scale": list(self.tv)}


@dataclass(frozen=True)
class ChannelsTuneCost:
    """tune's cost of a multi-input scenario's own gains (:func:`channels_tune_cost`).

    Attributes
    ----------
    fun : float
        J (+inf if a run stopped).
    channel_costs : ndarray, shape (plants, m)
        J_i per plant and channel (+inf where the run stopped).
    second_half : ndarray, shape (plants, m)
        max |y_i - y_d_i| over the second half per plant and channel (+inf where stopped).
    runs : int
        Closed-loop runs (the tuned plants, or 1).
    scales : ChannelsCostScales
    """

    fun: float
    channel_costs: NDArray[np.float64]
    second_half: NDArray[np.float64]
    runs: int
    scales: ChannelsCostScales


@dataclass(frozen=True)
class ChannelsTuneResult:
    """The tuned gains of a multi-input scenario.

    Attributes
    ----------
    scenario : ChannelsScenario
        The scenario with the tuned gains (and ``tune.ise_scale``, ``tune.tv_scale``
        pinned when the cost is normalised): ``tuned.toml``.
    original : ChannelsScenario
    x : dict of str to list
        The tuned value of each gain of ``[tune.bounds]``, as the scenario writes it:
        one number per channel (``eta``, ``k``, ``boundary_layer``), a list per channel
        (``c``, ``m``).
    fun, initial_cost : float
        Cost of the tuned and of the untuned gains.
    nfev, nit : int
        Gain vectors DE evaluated and generations.
    history : ndarray, shape (nit + 1,)
        Best cost per generation.
    message : str
    runs : int
        Closed-loop runs of the whole study (DE's, the untuned gains', the result's).
    second_half, initial_second_half : ndarray, shape (plants, m)
        max |y_i - y_d_i| over the second half per tuned plant (the nominal one when
        ``tune.plants = 0``) and channel, with the result's and the untuned gains.
    channel_costs, initial_channel_costs : ndarray, shape (plants, m)
        J_i per plant and channel.
    kept_untuned : bool
    scales : ChannelsCostScales
    over_channels : str
    names : tuple of str
        The DE coordinates (``eta_1``, ``c_2_1``, ...).
    """

    scenario: ChannelsScenario
    original: ChannelsScenario
    x: dict
    fun: float
    initial_cost: float
    nfev: int
    nit: int
    history: NDArray[np.float64]
    message: str
    runs: int
    second_half: NDArray[np.float64]
    initial_second_half: NDArray[np.float64]
    channel_costs: NDArray[np.float64]
    initial_channel_costs: NDArray[np.float64]
    kept_untuned: bool
    scales: ChannelsCostScales
    over_channels: str
    names: tuple[str, ...] = ()
    nominal: ChannelsProblem | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready summary (``tune.json``; the history is ``tune_history.csv``)."""
        return {"x": self.x, "fun": self.fun, "initial_cost": self.initial_cost,
                "nfev": self.nfev, "nit": self.nit, "message": self.message,
                "runs": self.runs, "kept_untuned": self.kept_untuned,
                "over_channels": self.over_channels,
                "ise_scale": list(self.scales.ise), "tv_scale": list(self.scales.tv),
                "scales": self.scales.source,
                "second_half_error": self.second_half.tolist(),
                "initial_second_half_error": self.initial_second_half.tolist(),
                "channel_costs": self.channel_costs.tolist(),
                "initial_channel_costs": self.initial_channel_costs.tolist()}


def channels_tuning_variables(scenario: ChannelsScenario
                              ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names of the DE coordinates and their bounds, from ``[tune.bounds]``.

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> sc = channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [2, 1], "b": [["1", "0"], ["0", "1"]],
    ...               "u_max": [2.0, 2.0]},
    ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [1.0, 1.0]},
    ...     "tune": {"bounds": {"eta": [0.5, 5.0], "c": [[2.0, 20.0], []]}}})
    >>> names, lower, upper = channels_tuning_variables(sc)
    >>> names, lower.tolist()
    (['eta_1', 'eta_2', 'c_1_1'], [0.5, 0.5, 2.0])
    """
    bounds = scenario.tune.bounds
    if not bounds:
        raise ScenarioError("tune.bounds: no gain to tune; give bounds, e.g. eta = [0.5, 5.0] "
                            "(every channel) or eta = [[0.5, 5.0], [1.0, 8.0]] (per channel)")
    names, lower, upper = [], [], []
    for gain, pairs in bounds.items():
        names.extend(_coordinates(scenario, gain))
        lower.extend(p[0] for p in pairs)
        upper.extend(p[1] for p in pairs)
    return names, np.array(lower, dtype=float), np.array(upper, dtype=float)


def _coordinates(scenario: ChannelsScenario, gain: str) -> list[str]:
    """The coordinate names of one gain, channel by channel (1-based)."""
    if gain in _SCALAR:
        return [f"{gain}_{i + 1}" for i in range(scenario.outputs)]
    width = (lambda n: n - 1) if gain == "c" else (lambda n: n)
    return [f"{gain}_{i + 1}_{j + 1}" for i, n in enumerate(scenario.order)
            for j in range(width(n))]


def _gain_columns(scenario: ChannelsScenario, names: list[str], theta: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """Batch columns for candidate rows theta (R, dims): (R, m) for the scalar gains,
    (R, N) channel by channel for c and m (c_in = 1 kept)."""
    rows = len(theta)
    cols: dict[str, np.ndarray] = {}
    index = {name: q for q, name in enumerate(names)}
    for gain in _SCALAR:
        if f"{gain}_1" in index:
            cols[f"controller.{gain}"] = np.column_stack(
                [theta[:, index[f"{gain}_{i + 1}"]] for i in range(scenario.outputs)])
    for gain in ("c", "m"):
        if not any(name.startswith(f"{gain}_") for name in names):
            continue
        nominal = np.concatenate([np.array(v, dtype=float) for v in getattr(scenario, gain)])
        col = np.tile(nominal, (rows, 1))
        for i, (o, n) in enumerate(zip(scenario.offsets, scenario.order)):
            for j in range(n - 1 if gain == "c" else n):
                col[:, o + j] = theta[:, index[f"{gain}_{i + 1}_{j + 1}"]]
        cols[f"controller.{gain}"] = col
    return cols


def _hurwitz(scenario: ChannelsScenario, gains: dict[str, np.ndarray], rows: int
             ) -> np.ndarray:
    """Rows whose c is Hurwitz in every channel (the others cost +inf without a run)."""
    ok = np.ones(rows, dtype=bool)
    c = gains.get("controller.c")
    if c is not None:
        for o, n in zip(scenario.offsets, scenario.order):
            ok &= hurwitz_rows(c[:, o:o + n])
    return ok


def channels_tuned_plants(scenario: ChannelsScenario) -> dict[str, np.ndarray]:
    """The ``tune.plants`` plants sampled from ``[tune.vary]`` (seed ``[tune.seed, 1]``),
    empty with ``tune.plants = 0`` (the nominal plant)."""
    spec = scenario.tune
    if not spec.plants:
        return {}
    dists = [parse_channels_vary(f"{k}={v}", scenario, source="tune.vary")
             for k, v in spec.vary.items()]
    return sample_variants(dists, spec.plants, scenario.states,
                           np.random.default_rng([spec.seed, 1]))


def _metrics(problem: ChannelsProblem, gains: dict[str, np.ndarray],
             plants: dict[str, np.ndarray], rows: int, workers: int | None
             ) -> dict[str, np.ndarray]:
    """Per-run metrics of ``rows`` gain rows on every plant (rows x plants runs, plants
    innermost): ``ise``, ``tv``, ``second_half`` (runs, m) and ``stopped`` (runs,)."""
    sc = problem.scenario
    count = len(next(iter(plants.values()))) if plants else 1
    variants = {k: np.repeat(v, count, axis=0) for k, v in gains.items()}
    for key, values in plants.items():
        variants[key] = np.tile(values, rows)
    if not gains:  # the scenario's own gains: one column that changes nothing
        variants["controller.eta"] = np.tile(np.array(sc.eta, dtype=float), (rows * count, 1))
    batch = run_channels_variants(problem, variants, workers=workers)
    m = batch.metrics
    samples = len(problem.t)
    rms = np.asarray(m["rms_tracking_error"], dtype=float)
    return {"ise": rms * rms * (samples * problem.sample_time),
            "tv": np.asarray(m["control_total_variation"], dtype=float),
            "second_half": np.asarray(m["max_abs_tracking_error_second_half"], dtype=float),
            "stopped": np.asarray(batch.worst["diverged"], dtype=bool)}


def _scales(spec, metrics: dict[str, np.ndarray], m: int) -> ChannelsCostScales:
    """ISE_0,i and TV_0,i: ``tune.ise_scale`` / ``tune.tv_scale`` where given, else the
    untuned batch's mean per channel over the runs that did not stop (a mean that is not
    a positive finite number leaves that term of that channel unscaled, 1)."""
    if not spec.normalise:
        return ChannelsCostScales((1.0,) * m, (1.0,) * m, "weights")
    good = ~metrics["stopped"]
    notes, out = [], []
    for name, given, column in (("ISE_0", spec.ise_scale, "ise"),
                                ("TV_0", spec.tv_scale, "tv")):
        if given is not None:
            out.append(tuple(float(v) for v in given))
            continue
        values = metrics[column][good]
        means = []
        for i in range(m):
            value = float(np.mean(values[:, i])) if len(values) else float("nan")
            if not (np.isfinite(value) and value > 0):
                notes.append(f"{name} of channel {i + 1} = {value:.4g} is not positive: that "
                             "term is unscaled")
                value = 1.0
            means.append(value)
        out.append(tuple(means))
    given = spec.ise_scale is not None and spec.tv_scale is not None
    text = "tune.ise_scale and tune.tv_scale" if given else \
        "the untuned gains' mean ISE and TV(u) per channel" + \
        (f" ({'; '.join(notes)})" if notes else "")
    return ChannelsCostScales(out[0], out[1], text)


def _combine(spec, metrics: dict[str, np.ndarray], rows: int, count: int,
             scales: ChannelsCostScales) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """J (R,), J_i (R, plants, m) and the second half (R, plants, m) of a batch."""
    ise, tv = metrics["ise"], metrics["tv"]
    if scales.source != "weights":
        ise, tv = ise / np.array(scales.ise), tv / np.array(scales.tv)
    per = spec.weight_ise * ise + spec.weight_tv * tv
    bad = metrics["stopped"][:, None] | ~np.isfinite(per)
    per = np.where(bad, np.inf, per)
    second = np.where(bad, np.inf, metrics["second_half"])
    total = per.max(axis=1) if spec.over_channels == "worst" else per.sum(axis=1)
    m = per.shape[1]
    return total.reshape(rows, count).mean(axis=1), per.reshape(rows, count, m), \
        second.reshape(rows, count, m)


def _worst_ratio(half: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """max over plants and channels of e_p,i / e_0,p,i per row (e_0 = 0: 1 if e = 0 too,
    else inf); where the untuned gains stopped (e_0 = inf) nothing is constrained."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(initial > 0, half / initial, np.where(half > 0, np.inf, 1.0))
    ratio = np.where(np.isfinite(initial), ratio, 1.0)
    return ratio.reshape(len(ratio), -1).max(axis=1)


def _initial_theta(scenario: ChannelsScenario, names: list[str]) -> np.ndarray:
    """The scenario's own gains as a DE coordinate vector."""
    values = []
    for name in names:
        gain, *index = name.rsplit("_", 2) if name.startswith(("c_", "m_")) else \
            name.rsplit("_", 1)
        if gain in _SCALAR:
            values.append(getattr(scenario, gain)[int(index[0]) - 1])
        else:
            values.append(getattr(scenario, gain)[int(index[0]) - 1][int(index[1]) - 1])
    return np.array(values, dtype=float)


def _as_gains(scenario: ChannelsScenario, names: list[str], theta: np.ndarray) -> dict:
    """The tuned gains as the scenario writes them (lists per channel)."""
    out = {}
    for key, col in _gain_columns(scenario, names, theta[None, :]).items():
        gain = key.split(".", 1)[1]
        if gain in _SCALAR:
            out[gain] = col[0].tolist()
        else:
            out[gain] = [col[0, o:o + n].tolist()
                         for o, n in zip(scenario.offsets, scenario.order)]
    return out


def channels_tune_cost(scenario: ChannelsScenario, *, workers: int | None = None
                       ) -> ChannelsTuneCost:
    """tune's cost of a multi-input scenario's own gains, as :func:`tune_channels`
    computes it for a candidate: ``initial_cost`` of the untuned scenario, ``fun`` of
    ``tuned.toml`` (whose ``tune.ise_scale`` and ``tune.tv_scale`` are the untuned run's).

    Parameters
    ----------
    scenario : ChannelsScenario
    workers : int, optional
        Threads for the batch.

    Returns
    -------
    ChannelsTuneCost
    """
    instance("scenario", scenario, ChannelsScenario, what=_WHAT)
    options(workers=workers)
    problem = resolve_channels(scenario)
    plants = channels_tuned_plants(scenario)
    count = max(scenario.tune.plants, 1)
    metrics = _metrics(problem, {}, plants, 1, workers)
    scales = _scales(scenario.tune, metrics, scenario.outputs)
    j, per, half = _combine(scenario.tune, metrics, 1, count, scales)
    return ChannelsTuneCost(fun=float(j[0]), channel_costs=_frozen(per[0]),
                            second_half=_frozen(half[0]), runs=count, scales=scales)


def tune_channels(scenario: ChannelsScenario, *, workers: int | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  checkpoint_dir: str | Path | None = None, resume: bool = False
                  ) -> ChannelsTuneResult:
    """Tune the gains of ``[tune.bounds]`` of a multi-input scenario by DE (module
    docstring): what :func:`smcde.tune` runs for a ``ChannelsScenario``.

    Parameters
    ----------
    scenario : ChannelsScenario
    workers : int, optional
        Threads for the batches.
    progress : callable, optional
        ``progress(generation, G)`` after each generation.
    checkpoint_dir : path, optional
        Save the DE state after every generation there; with ``resume``, continue from
        it (checked as the single-input tune checks it,
        :func:`smcde.studies.tune_state.state_check`).

    Returns
    -------
    ChannelsTuneResult

    Raises
    ------
    ScenarioError
        No gain has bounds, or ``[tune.vary]`` draws another key than the parameters.
    SimulationError
        Every cost is +inf (the untuned gains' too).

    References
    ----------
    Eqs. 2, 11 and 14 per channel (the gains c, m, eta, k); DE as in Eqs. 5-9.
    """
    instance("scenario", scenario, ChannelsScenario, what=_WHAT)
    options(workers=workers, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)
    spec = scenario.tune
    names, lower, upper = channels_tuning_variables(scenario)
    if checkpoint_dir is not None:  # before any work: a second run on the folder stops here
        hold_folder(Path(checkpoint_dir).parent)
    nominal = resolve_channels(scenario)
    plants = channels_tuned_plants(scenario)
    count = max(spec.plants, 1)
    m = scenario.outputs
    runs = [0]
    scales: ChannelsCostScales | None = None

    def evaluate(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """J per row, J_i and the second half per row, plant and channel."""
        gains = _gain_columns(scenario, names, theta)
        ok = _hurwitz(scenario, gains, len(theta))
        out = np.full(len(theta), np.inf)
        per = np.full((len(theta), count, m), np.inf)
        half = np.full((len(theta), count, m), np.inf)
        if ok.any():
            rows = np.flatnonzero(ok)
            metrics = _metrics(nominal, {k: v[rows] for k, v in gains.items()}, plants,
                               len(rows), workers)
            runs[0] += len(rows) * count
            out[rows], per[rows], half[rows] = _combine(spec, metrics, len(rows), count,
                                                        scales)
        return out, per, half

    initial = _initial_theta(scenario, names)
    first = _metrics(nominal, _gain_columns(scenario, names, initial[None, :]), plants, 1,
                     workers)
    runs[0] += count
    scales = _scales(spec, first, m)
    initial_j, initial_per, initial_half = (a[0] for a in _combine(spec, first, 1, count,
                                                                   scales))
    initial_cost = float(initial_j)
    constrained = spec.second_half == "no-worse" and bool(np.isfinite(initial_j))

    def cost(theta: np.ndarray) -> np.ndarray:
        j, _, half = evaluate(theta)
        if not constrained:
            return j
        ratio = _worst_ratio(half, initial_half[None])
        return np.where(ratio > 1.0, j + initial_j * ratio, j)

    crit = Objective(names=tuple(names), lower=lower, upper=upper, evaluate=cost, form="tune")
    settings = DESettings(F=spec.F, CR=spec.CR, population=spec.population,
                          generations=spec.generations, tol=0.0)
    checkpoint = None
    if checkpoint_dir is not None:
        checkpoint = Checkpoint(checkpoint_dir, {"kind": "tune", "scenario": scenario.to_dict()},
                                resume=resume, validate=state_check(
                                    names, lower, upper, cost, spec.generations, count))
    run = minimize(crit, settings, "de", np.random.default_rng([spec.seed, 2]),
                   progress=progress, checkpoint=checkpoint, runs=runs)
    if not np.isfinite(run.fun) and not np.isfinite(initial_cost):
        raise SimulationError(
            f"tune: every cost is +inf: the untuned gains and all {run.nfev} gain vectors DE "
            f"tried stopped (diverged, a singular B_hat, or a non-Hurwitz c) on at least one "
            f"of the {count} tuned plant(s); nothing tuned, no tuned.toml: check the "
            "scenario with smcde simulate, or move tune.bounds")
    kept = not run.fun < initial_cost
    best = initial if kept else run.x
    x = _as_gains(scenario, names, best)
    tuned = scenario.with_values({**scales.pinned(),
                                  **{f"controller.{k}": v for k, v in x.items()}})
    if kept:
        fun, per, half = initial_j, initial_per, initial_half
    else:  # the result once more, as re-simulating tuned.toml gives it
        fun, per, half = (a[0] for a in evaluate(best[None, :]))
    message = run.message
    if kept:
        message += (f"; no gain vector cost less than the untuned gains ({initial_cost:.6g}"
                    + (" with every channel's second half no worse" if constrained else "")
                    + "): the untuned gains are kept")
    else:
        near = at_bound(names, run.x, lower, upper)
        if near:
            message += (f"; {', '.join(near)} at a bound of tune.bounds: the optimum may lie "
                        "outside, consider widening them")
    if scales.source != "weights":
        message += (f"; cost = {spec.over_channels} over the channels of {spec.weight_ise:g} "
                    f"ISE_i / ISE_0,i + {spec.weight_tv:g} TV(u_i) / TV_0,i ({scales.source})")
    if spec.second_half == "no-worse" and not constrained:
        message += ("; the untuned gains cost +inf, so the second half was not constrained "
                    "(tune.second_half = \"no-worse\" needs a finite untuned cost)")
    return ChannelsTuneResult(
        scenario=tuned, original=scenario, x=x, fun=float(fun), initial_cost=initial_cost,
        nfev=run.nfev, nit=run.nit, history=run.history, message=message, runs=runs[0],
        second_half=_frozen(half), initial_second_half=_frozen(initial_half),
        channel_costs=_frozen(per), initial_channel_costs=_frozen(initial_per),
        kept_untuned=kept, scales=scales, over_channels=spec.over_channels,
        names=tuple(names), nominal=nominal)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
