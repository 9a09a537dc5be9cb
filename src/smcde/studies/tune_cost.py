"""tune's cost of gain vectors: every candidate on the same plants and noise streams.

Common random numbers: with a noisy sensor, every gain vector runs on the noise streams
``sensor.stream + s``, s = 0 .. ``tune.noise_seeds`` - 1, the same for every candidate
and every sampled plant, so DE compares gains and not noise draws (each batch row on its
own stream let DE pick lucky noise: the reported cost was not what the tuned scenario
gives). The cost of a plant is the mean of its runs' costs over the streams (or their
``tune.noise_quantile``); a run that diverges makes it +inf. :func:`tune_cost` computes
that cost for a scenario's own gains, so the untuned scenario and ``tuned.toml`` give
what :func:`smcde.tune` reported.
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
from ..scenario.spec import Scenario
from .sampling import parse_vary, sample_variants

__all__ = ["TuneCost", "tune_cost", "noise_streams", "check_noise_seeds", "tuned_plants"]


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


def _costs(nominal: Problem, spec, gains: dict[str, np.ndarray], plants: dict[str, np.ndarray],
           seeds: np.ndarray, *, rows: int | None = None, workers: int | None = None,
           scheduler: object | None = None) -> tuple[np.ndarray, np.ndarray]:
    """J (R,) and the second-half error (R, plants) of R gain rows: every row on every
    plant and every noise stream of ``seeds`` (rows x plants x streams runs, streams
    innermost; every row on the same streams)."""
    rows = len(next(iter(gains.values()))) if gains else (rows or 1)
    count, width = max(len(next(iter(plants.values()))) if plants else 1, 1), len(seeds)
    variants = {k: np.repeat(v, count * width, axis=0) for k, v in gains.items()}
    for key, values in plants.items():
        per_plant = np.repeat(values, width, axis=0)
        variants[key] = np.tile(per_plant, (rows,) + (1,) * (values.ndim - 1))
    if not variants:  # the scenario's own gains on its nominal plant
        variants["plant.disturbance_scale"] = np.ones(rows * width)
    res = run_variants(nominal, variants, workers=workers, scheduler=scheduler,
                       streams=np.tile(seeds, rows * count))
    m = res.metrics
    per_run = spec.weight_ise * m["integral_squared_error"] + \
        spec.weight_tv * m["control_total_variation"]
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


def tune_cost(scenario: Scenario, *, workers: int | None = None) -> TuneCost:
    """tune's cost of the scenario's own gains, as :func:`tune` computes it for a candidate.

    The same ``[tune]`` weights, sampled plants and noise streams (every candidate runs
    on streams ``sensor.stream + s``, s < ``tune.noise_seeds``): ``tune_cost`` of the
    untuned scenario is the reported ``initial_cost``, that of ``TuneResult.scenario``
    (``tuned.toml``) the reported ``fun``. With ``tune.plants = 0`` and one noise seed it
    is ``weight_ise * ISE + weight_tv * TV(u)`` of :func:`smcde.simulate` of the scenario.

    Parameters
    ----------
    scenario : Scenario
    workers : int, optional
        Threads for the batch.

    Returns
    -------
    TuneCost
    """
    instance("scenario", scenario, Scenario, what=SCENARIO)
    options(workers=workers)
    check_noise_seeds(scenario)
    nominal = resolve(scenario)
    seeds = noise_streams(nominal.scenario)
    plants = tuned_plants(scenario)
    j, half = _costs(nominal, scenario.tune, {}, plants, seeds,
                     rows=1, workers=workers)
    count = max(scenario.tune.plants, 1)
    return TuneCost(fun=float(j[0]), second_half=_frozen(half[0]), runs=count * len(seeds),
                    streams=tuple(int(v) for v in seeds))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
