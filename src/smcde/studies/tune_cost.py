"""tune's cost of gain vectors: every candidate on the same plants and noise streams.

Common random numbers: with a noisy sensor, every gain vector runs on the noise streams
``sensor.stream + s``, s = 0 .. ``tune.noise_seeds`` - 1, the same for every candidate
and every sampled plant, so DE compares gains and not noise draws (each batch row on its
own stream let DE pick lucky noise: the reported cost was not what the tuned scenario
gives). The cost of a plant is the mean of its runs' costs over the streams (or their
``tune.noise_quantile``); a run that diverges makes it +inf. :func:`tune_cost` computes
that cost for a scenario's own gains, so the untuned scenario and ``tuned.toml`` give
what :func:`smcde.tune` reported.

The cost's terms follow the plant's scale (:func:`cost_scales`): with ``tune.normalise``
(the default when neither ``tune.weight_ise`` nor ``tune.weight_tv`` is written) a run
costs ``w_ise ISE / ISE_0 + w_tv TV / TV_0``, ISE_0 and TV_0 the mean ISE and TV(u) of
the untuned gains over the same plants and noise streams (``tune.ise_scale`` and
``tune.tv_scale`` when given; :func:`smcde.tune` writes them into ``tuned.toml``, so
that its cost is measured on the untuned scale), w = 1 and 1 by default: the untuned
gains cost w_ise + w_tv = 2, each term half, in any units (a maglev in metres and
amperes had ISE 4e-9 against TV 9.7e-4 and tuned only TV). Weights written by the user
keep their meaning: ``w_ise ISE + w_tv TV`` unscaled (defaults 1 and 1e-4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..engine.batch import run_variants
from ..errors import ScenarioError
from ..estimation.pipeline import resolve
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO, instance, options
from ..scenario.channels import ChannelsScenario
from ..scenario.spec import Scenario
from .channels_tune import ChannelsTuneCost, channels_tune_cost
from .sampling import parse_vary, sample_variants

__all__ = ["TuneCost", "tune_cost", "noise_streams", "check_noise_seeds", "tuned_plants",
           "cost_scales", "CostScales"]


@dataclass(frozen=True)
class TuneCost:
    """tune's cost of one gain vector (:func:`tune_cost`).

    Attributes
    ----------
    fun : float
        J: the mean over the tuned plants of each plant's cost over the noise streams
        (their mean, or their ``tune.noise_quantile``); +inf if any run diverged.
    second_half : ndarray, shape (plants,)
        max |y - y_d| over the second half per plant, taken over the noise streams as J.
    runs : int
        Closed-loop runs: plants x noise streams.
    streams : tuple of int
        The noise stream indices every plant ran on.
    """

    fun: float
    second_half: NDArray[np.float64]
    runs: int
    streams: tuple[int, ...]


@dataclass(frozen=True)
class CostScales:
    """The divisors of tune's cost terms (:func:`cost_scales`).

    Attributes
    ----------
    ise, tv : float
        ISE_0 and TV_0 (1.0 and 1.0: the cost is not normalised).
    source : str
        How they were chosen, for the report.
    """

    ise: float
    tv: float
    source: str

    def pinned(self) -> dict[str, float]:
        """The ``tune.*`` values that make a scenario cost on these scales."""
        if self.source == "weights":
            return {}
        return {"tune.ise_scale": self.ise, "tune.tv_scale": self.tv}


def cost_scales(spec, metrics: dict[str, np.ndarray]) -> CostScales:
    """ISE_0 and TV_0, the divisors of tune's cost terms.

    Without ``tune.normalise`` (weights written by the user) both are 1: the cost is
    ``w_ise ISE + w_tv TV`` as the user weighed it. Otherwise ``tune.ise_scale`` and
    ``tune.tv_scale`` where given, else the mean ISE and the mean TV(u) of ``metrics``,
    the batch of the scenario's own (untuned) gains over the tuned plants and noise
    streams (the batch that gives the untuned cost J_0, so no run is added). A mean that
    is not a positive finite number (every untuned run diverged, or u never moved,
    TV_0 = 0) leaves that term unscaled (1), and ``source`` says so.

    Parameters
    ----------
    spec : TuneSpec
    metrics : mapping of str to ndarray
        The untuned batch's metrics (``diverged``, ``integral_squared_error``,
        ``control_total_variation``).
    """
    if not spec.normalise:
        return CostScales(1.0, 1.0, "weights")
    good = ~np.asarray(metrics["diverged"], dtype=bool)
    notes, measured = [], []
    for name, given, column in (("ISE_0", spec.ise_scale, "integral_squared_error"),
                                ("TV_0", spec.tv_scale, "control_total_variation")):
        if given is not None:
            measured.append(float(given))
            continue
        values = np.asarray(metrics[column])[good]
        value = float(np.mean(values)) if values.size else float("nan")
        if not (np.isfinite(value) and value > 0):
            notes.append(f"{name} = {value:.4g} is not positive: that term is unscaled")
            value = 1.0
        measured.append(value)
    given = spec.ise_scale is not None and spec.tv_scale is not None
    text = "tune.ise_scale and tune.tv_scale" if given else \
        "the untuned gains' mean ISE and TV(u)" + (f" ({'; '.join(notes)})" if notes else "")
    return CostScales(measured[0], measured[1], text)


def noise_streams(scenario: Scenario) -> np.ndarray:
    """The noise stream indices every tune candidate runs on (common random numbers):
    ``sensor.stream + s`` for s = 0 .. ``tune.noise_seeds`` - 1."""
    return scenario.sensor.stream + np.arange(scenario.tune.noise_seeds, dtype=np.int64)


def check_noise_seeds(scenario: Scenario) -> None:
    """Refuse ``tune.noise_seeds`` > 1 where no run is random: every seed would give the
    same run (a sensor without noise or outliers, and no sensor key in ``[tune.vary]``)."""
    spec, sensor = scenario.tune, scenario.sensor
    random = sensor.present and (any(sensor.noise_std) or sensor.outlier_probability > 0)
    varied = any("sensor" in k or "noise" in k for k in spec.vary)
    if spec.noise_seeds > 1 and not random and not varied:
        raise ScenarioError(f"tune.noise_seeds = {spec.noise_seeds}: the sensor adds no noise "
                            "(no sensor.noise_std > 0, no outliers), so every noise seed gives "
                            "the same run; remove tune.noise_seeds or give the sensor noise")


def tuned_plants(scenario: Scenario) -> dict[str, np.ndarray]:
    """The ``tune.plants`` plants sampled from ``[tune.vary]`` (seed ``[tune.seed, 1]``);
    empty with ``tune.plants = 0`` (the nominal plant)."""
    spec = scenario.tune
    if not spec.plants:
        return {}
    dists = [parse_vary(f"{k}={v}", source="tune.vary", scenario=scenario)
             for k, v in spec.vary.items()]
    return sample_variants(dists, spec.plants, scenario.plant.order,
                           np.random.default_rng([spec.seed, 1]))


def _metrics(nominal: Problem, gains: dict[str, np.ndarray], plants: dict[str, np.ndarray],
             seeds: np.ndarray, *, rows: int, workers: int | None = None,
             scheduler: object | None = None) -> dict[str, np.ndarray]:
    """The batch metrics of R gain rows on every plant and noise stream of ``seeds``
    (rows x plants x streams runs, streams innermost; every row on the same streams)."""
    count, width = max(len(next(iter(plants.values()))) if plants else 1, 1), len(seeds)
    variants = {k: np.repeat(v, count * width, axis=0) for k, v in gains.items()}
    for key, values in plants.items():
        per_plant = np.repeat(values, width, axis=0)
        variants[key] = np.tile(per_plant, (rows,) + (1,) * (values.ndim - 1))
    if not variants:  # the scenario's own gains on its nominal plant
        variants["plant.disturbance_scale"] = np.ones(rows * width)
    res = run_variants(nominal, variants, workers=workers, scheduler=scheduler,
                       streams=np.tile(seeds, rows * count))
    return res.metrics


def _costs(nominal: Problem, spec, gains: dict[str, np.ndarray], plants: dict[str, np.ndarray],
           seeds: np.ndarray, *, rows: int | None = None, workers: int | None = None,
           scheduler: object | None = None, scales: CostScales | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """J (R,) and the second-half error (R, plants) of R gain rows: every row on every
    plant and every noise stream of ``seeds`` (rows x plants x streams runs, streams
    innermost; every row on the same streams); ISE and TV divided by ``scales``."""
    rows = len(next(iter(gains.values()))) if gains else (rows or 1)
    m = _metrics(nominal, gains, plants, seeds, rows=rows, workers=workers,
                 scheduler=scheduler)
    return _combine(spec, m, rows, plants, seeds, scales)


def _combine(spec, m: dict[str, np.ndarray], rows: int, plants: dict[str, np.ndarray],
             seeds: np.ndarray, scales: CostScales | None
             ) -> tuple[np.ndarray, np.ndarray]:
    """J (R,) and the second-half error (R, plants) from a batch's metrics."""
    count, width = max(len(next(iter(plants.values()))) if plants else 1, 1), len(seeds)
    ise, tv = m["integral_squared_error"], m["control_total_variation"]
    if scales is not None and scales.source != "weights":
        ise, tv = ise / scales.ise, tv / scales.tv  # unscaled (weights) runs stay bit for bit
    per_run = spec.weight_ise * ise + spec.weight_tv * tv
    bad = m["diverged"] | ~np.isfinite(per_run)
    per_run = np.where(bad, np.inf, per_run).reshape(rows, count, width)
    second = np.where(bad, np.inf, m["max_abs_tracking_error_second_half"]
                      ).reshape(rows, count, width)
    return _over_seeds(per_run, spec.noise_quantile).mean(axis=1), \
        _over_seeds(second, spec.noise_quantile)


def _over_seeds(values: np.ndarray, quantile: float | None) -> np.ndarray:
    """The mean (or the quantile) over the last axis, +inf where any value is +inf."""
    if values.shape[-1] == 1:
        return values[..., 0]  # one stream: the run's own value, bit for bit
    diverged = np.isinf(values).any(axis=-1)
    finite = np.where(diverged[..., None], 0.0, values)
    stat = finite.mean(axis=-1) if quantile is None else np.quantile(finite, quantile, axis=-1)
    return np.where(diverged, np.inf, stat)


def tune_cost(scenario: Scenario | ChannelsScenario, *, workers: int | None = None
              ) -> TuneCost | ChannelsTuneCost:
    """tune's cost of the scenario's own gains, as :func:`tune` computes it for a candidate.

    A multi-input scenario: :func:`smcde.studies.channels_tune.channels_tune_cost`.

    The same ``[tune]`` weights, sampled plants and noise streams (every candidate runs
    on streams ``sensor.stream + s``, s < ``tune.noise_seeds``): ``tune_cost`` of the
    untuned scenario is the reported ``initial_cost``, that of ``TuneResult.scenario``
    (``tuned.toml``) the reported ``fun``. With ``tune.plants = 0`` and one noise seed it
    is ``weight_ise * ISE / ISE_0 + weight_tv * TV(u) / TV_0`` of :func:`smcde.simulate`
    of the scenario, ISE_0 and TV_0 from :func:`cost_scales` (1 and 1 with weights the
    user wrote; the scenario's own ISE and TV, so J = weight_ise + weight_tv, for an
    untuned scenario that writes neither weight nor ``tune.ise_scale``).

    Parameters
    ----------
    scenario : Scenario
    workers : int, optional
        Threads for the batch.

    Returns
    -------
    TuneCost
    """
    if isinstance(scenario, ChannelsScenario):  # the cost summed (or worst) over channels
        return channels_tune_cost(scenario, workers=workers)
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(workers=workers)
    check_noise_seeds(scenario)
    nominal = resolve(scenario)
    seeds = noise_streams(nominal.scenario)
    plants = tuned_plants(scenario)
    m = _metrics(nominal, {}, plants, seeds, rows=1, workers=workers)
    j, half = _combine(scenario.tune, m, 1, plants, seeds, cost_scales(scenario.tune, m))
    count = max(scenario.tune.plants, 1)
    return TuneCost(fun=float(j[0]), second_half=_frozen(half[0]), runs=count * len(seeds),
                    streams=tuple(int(v) for v in seeds))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
