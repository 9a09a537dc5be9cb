"""Which compensation and which law track best under the user's actuator limit?

:func:`compare_compensation` runs one scenario once per law x compensation
(:data:`smcde.scenario.controller_schema.COMPENSATIONS`), everything else equal (the
same plant, reference, surface, sampling and estimate b_hat), and ranks the variants
by the tracking error over the second half of the run. With ``samples`` the same
sampled plants are run for every variant (one batch each) and the success rate and
error quantiles are reported side by side.

The criterion is y - y_d, not the compensated error e = y - y_d - lambda_1 that
Theorem 3.1 drives to zero: the paper's compensator can make e small while y - y_d
grows (it does on the paper's own motor), and a user tracks y_d, not e.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.batch import run_variants
from ..engine.calibration import check_runs_time
from ..engine.simulate import SimulationResult, run_problem
from ..errors import ScenarioError, SimulationError
from ..estimation.estimate import EstimationResult
from ..estimation.pipeline import resolve
from ..model.problem import Problem
from ..runtime.arguments import (
    ESTIMATION,
    MAX_COUNT,
    SCENARIO,
    instance,
    integer,
    options,
    seed,
    sequence,
)
from ..runtime.resources import batch_bytes, check_memory, simulation_bytes
from ..runtime.timing import predicting_inside
from ..scenario.channels import ChannelsScenario
from ..scenario.codes import Compensation, Discretization, DisturbanceEstimate
from ..scenario.controller_schema import COMPENSATIONS, DISCRETIZATIONS, LAWS
from ..scenario.spec import Scenario
from .channels_compensation import ChannelsCompensationStudy, compare_compensation_channels
from .sampling import Distribution, JointNormal, check_distinct, sample_variants

__all__ = ["CRITERION", "SCALAR_METRICS", "CompensationVariant", "CompensationStudy",
           "compare_compensation", "compensation_state", "rank"]

#: The ranking criterion (a ``metrics.json`` key; smaller is better).
CRITERION = "max_abs_tracking_error_second_half"
#: Metrics that order variants of equal criterion, in turn (then the run order): the
#: error over the whole run, then the input's total variation (less chattering first).
TIE_BREAKERS = ("rms_tracking_error", "control_total_variation")
#: The scalar ``metrics.json`` keys reported per variant.
SCALAR_METRICS = ("rms_tracking_error", "max_abs_tracking_error",
                  "rms_tracking_error_second_half", "max_abs_tracking_error_second_half",
                  "mu", "time_to_accuracy", "settled", "saturated_fraction",
                  "control_total_variation", "max_abs_lambda_1")
#: Quantiles of the criterion over sampled plants.
QUANTILES = (0.05, 0.5, 0.95)


@dataclass(frozen=True)
class CompensationVariant:
    """One law x compensation of the study.

    Attributes
    ----------
    law, compensation : str
    discretization : str
        ``controller.discretization`` of the variant (``"explicit"`` or ``"implicit"``).
    metrics : dict
        The scalar ``metrics.json`` keys of the nominal run (None where undefined).
    diverged : bool
        The nominal run left ``simulation.state_limit``.
    sampled : dict or None
        With sampled plants: ``success_rate``, ``diverged`` (count) and the criterion's
        quantiles ``q05``, ``q50``, ``q95`` over the variants that did not diverge.
    result : SimulationResult or None
        The logged nominal run (None if it diverged), for figures.
    """

    law: str
    compensation: str
    metrics: dict[str, Any]
    diverged: bool
    sampled: dict[str, Any] | None = None
    result: SimulationResult | None = field(default=None, repr=False, compare=False)
    discretization: str = Discretization.EXPLICIT.key

    @property
    def label(self) -> str:
        """``"law / compensation"`` (``"law / compensation / implicit"`` for the implicit
        discretisation)."""
        implicit = self.discretization != Discretization.EXPLICIT.key
        return f"{self.law} / {self.compensation}" + (f" / {self.discretization}"
                                                       if implicit else "")

    @property
    def criterion(self) -> float:
        """The criterion's value; inf when diverged or undefined (ranked last)."""
        value = self.metrics.get(CRITERION)
        if self.diverged or value is None or not math.isfinite(value):
            return math.inf
        return float(value)

    def to_dict(self, discretization: bool = False) -> dict[str, Any]:
        """The ``compensation.json`` entry (``discretization``: with that key, as in a
        study that runs the implicit law)."""
        out = {"law": self.law, "compensation": self.compensation,
               **({"discretization": self.discretization} if discretization else {}),
               "metrics": dict(self.metrics), "diverged": self.diverged}
        if self.sampled is not None:
            out["sampled"] = dict(self.sampled)
        return out


@dataclass(frozen=True)
class CompensationStudy:
    """The study: every variant, ranked, and the best one.

    Attributes
    ----------
    scenario : Scenario
        The scenario as given (its own law and compensation are among the variants).
    criterion : str
        :data:`CRITERION`.
    variants : tuple of CompensationVariant
        In the order run (law, then compensation as listed in COMPENSATIONS).
    best : dict
        ``{"law": ..., "compensation": ...}`` of the smallest criterion, diverged
        variants ranked last.
    samples : int
        Sampled plants per variant (0: the nominal scenario only).
    distributions : tuple of Distribution
    seed : int
    """

    scenario: Scenario = field(repr=False)
    criterion: str
    variants: tuple[CompensationVariant, ...]
    best: dict[str, str]
    samples: int = 0
    distributions: tuple[Distribution, ...] = ()
    seed: int = 0

    @property
    def compares_discretizations(self) -> bool:
        """Some variant runs the implicit law: the outputs then name each variant's
        ``controller.discretization`` (a study of explicit variants only writes what it
        always wrote)."""
        return any(v.discretization != Discretization.EXPLICIT.key for v in self.variants)

    def ranked(self) -> list[CompensationVariant]:
        """Variants from best to worst (:func:`rank`)."""
        return rank(self.variants)

    def _repr_html_(self) -> str:
        from ..runtime.frames import html_table

        return html_table(f"CompensationStudy: {self.scenario.name}, best {self.best['law']}"
                          f" / {self.best['compensation']}",
                          [(v.label, "diverged" if v.diverged else v.criterion)
                           for v in self.ranked()])

    def to_dataframe(self):
        """One row per variant: law, compensation, diverged, the metrics (and the sampled
        success rate and quantiles as ``sampled_*``), in run order."""
        from ..runtime.frames import dataframe

        both = self.compares_discretizations
        rows = [v.to_dict(both) for v in self.variants]
        keys = ("law", "compensation", *(("discretization",) if both else ()), "diverged")
        columns: dict[str, list] = {key: [] for key in keys}
        for name in SCALAR_METRICS:
            columns[name] = []
        sampled = sorted({k for r in rows for k in r.get("sampled", {})})
        for name in sampled:
            columns[f"sampled_{name}"] = []
        for r in rows:
            for key in keys:
                columns[key].append(r[key])
            for name in SCALAR_METRICS:
                value = r["metrics"][name]
                columns[name].append(np.nan if value is None else value)
            for name in sampled:
                value = r.get("sampled", {}).get(name)
                columns[f"sampled_{name}"].append(np.nan if value is None else value)
        return dataframe(columns)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``compensation.json``."""
        out = {"criterion": self.criterion, "scenario": self.scenario.name,
               "variants": [v.to_dict(self.compares_discretizations) for v in self.variants],
               "best": dict(self.best)}
        if self.samples:
            out["samples"] = self.samples
            out["seed"] = self.seed
            out["vary"] = [str(d) for d in self.distributions]
        return out


def rank(variants: Sequence[CompensationVariant]) -> list[CompensationVariant]:
    """Smallest criterion first; equal criteria by :data:`TIE_BREAKERS` in turn, then in
    run order; diverged (or undefined) variants last, in run order."""
    def key(i: int) -> tuple:
        v = variants[i]
        if v.criterion == math.inf:
            return (math.inf,) * (1 + len(TIE_BREAKERS)) + (i,)
        ties = [v.metrics.get(name) for name in TIE_BREAKERS]
        return (v.criterion, *(float(t) if t is not None and math.isfinite(t) else math.inf
                               for t in ties), i)
    return [variants[i] for i in sorted(range(len(variants)), key=key)]


def compensation_state(result: SimulationResult) -> np.ndarray:
    """The state the run's compensation acts through, shape (N,).

    lambda_1 for ``paper`` and ``deadzone``, xi for ``chen-ge-ren``, the
    super-twisting integral w for ``back-calculation`` and ``clamping``, zeros for
    ``none``.
    """
    comp = result.scenario.controller.compensation_code
    if comp in (Compensation.PAPER, Compensation.DEADZONE):
        return result.lambda_[:, 0]
    if comp == Compensation.CHEN_GE_REN:
        return result.xi
    if comp in (Compensation.BACK_CALCULATION, Compensation.CLAMPING):
        return result.w
    return np.zeros_like(result.t)


def _scalar(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    value = float(value)
    return value if math.isfinite(value) else None


def _nominal_metrics(problem: Problem) -> tuple[dict[str, Any], bool]:
    """The scalar metrics of one run from the kernel's accumulators (as for batches)."""
    batch = run_variants(problem, {"plant.disturbance_scale": [1.0]}, workers=1)  # nominal
    m = batch.metrics
    diverged = bool(m["diverged"][0])
    metrics = {name: _scalar(m[name][0]) for name in SCALAR_METRICS if name in m}
    metrics["mu"] = float(problem.scenario.reference.mu)
    metrics["settled"] = bool(m["settled"][0])
    if diverged or not metrics["settled"]:
        metrics["time_to_accuracy"] = None
    return {name: metrics.get(name) for name in SCALAR_METRICS}, diverged


def compare_compensation(scenario: Scenario | ChannelsScenario, *,
                         laws: Sequence[str] | None = None,
                         discretizations: Sequence[str] | None = None,
                         distributions: Sequence[Distribution] = (), samples: int = 0,
                         rng: int = 0, workers: int | None = None,
                         progress: Callable[[int, int], None] | None = None,
                         estimation: Any = None
                         ) -> CompensationStudy | ChannelsCompensationStudy:
    """Run ``scenario`` once per law x compensation, all else equal, and rank them.

    A multi-input scenario runs the compensations built for it (``"none"`` and
    ``"paper"``) and returns a
    :class:`~smcde.studies.channels_compensation.ChannelsCompensationStudy`
    (:func:`~smcde.studies.channels_compensation.compare_compensation_channels`).

    Parameters
    ----------
    scenario : Scenario
    laws : sequence of str, optional
        Laws to compare (default: the scenario's own ``controller.law``).
    discretizations : sequence of str, optional
        ``controller.discretization`` values to compare, each with every law x
        compensation (default: the scenario's own); the implicit law is
        docs/implicit-law.md's, with the scenario's ``controller.disturbance_estimate``
        (the explicit law, which has no prediction to correct, runs without it).
    distributions : sequence of Distribution, optional
        With ``samples`` > 0: the plants and gains to sample; every variant runs the
        same samples.
    samples : int
        Sampled plants per variant (0: nominal only).
    rng : int
        Seed of the samples.
    workers : int, optional
        Threads for the batches.
    progress : callable, optional
        ``progress(done, total)`` after each variant.
    estimation : EstimationResult, optional
        An estimate to use for ``controller.b_hat = "estimate"`` (default: estimate
        once here); every variant uses the same one.

    Returns
    -------
    CompensationStudy

    Raises
    ------
    ScenarioError
        An unknown law, ``samples`` without distributions, or an estimation failure
        (EstimationError).

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("paper-motor-feasible").with_values(
    ...     {"simulation.t_final": 4.0, "controller.b_hat": 23.0})
    >>> study = compare_compensation(sc)
    >>> [v.compensation for v in study.variants]
    ['none', 'paper', 'deadzone', 'chen-ge-ren']
    """
    if isinstance(scenario, ChannelsScenario):  # "paper" and "none" per channel
        return compare_compensation_channels(
            scenario, laws=laws, discretizations=discretizations, distributions=distributions,
            samples=samples, rng=rng, workers=workers, progress=progress,
            estimation=estimation)
    instance("scenario", scenario, Scenario, what=SCENARIO)
    laws = sequence("laws", laws, str, what="law names", none=True)
    discretizations = sequence("discretizations", discretizations, str,
                               what="discretization names", none=True)
    distributions = sequence("distributions", distributions, Distribution, JointNormal,
                             what="Distribution or JointNormal "
                                  "(smcde.parse_vary('b=uniform(15,30)'))")
    samples = integer("samples", samples, minimum=0, maximum=MAX_COUNT)
    seed("rng", rng, generator=False)  # recorded: an integer
    options(workers=workers, progress=progress)
    instance("estimation", estimation, EstimationResult, what=ESTIMATION, none=True)
    laws = laws or (scenario.controller.law,)
    discretizations = tuple(dict.fromkeys(discretizations or
                                          (scenario.controller.discretization,)))
    for disc in discretizations:
        if disc not in DISCRETIZATIONS:
            raise ScenarioError(f"discretizations: {disc!r} is not a discretization; "
                                f"expected {' or '.join(DISCRETIZATIONS)}")
    for law in laws:
        if law not in LAWS:
            raise ScenarioError(f"laws: {law!r} is not a law; expected "
                                f"{' or '.join(LAWS)}")
    if samples < 0 or (samples and not distributions):
        raise ScenarioError(f"samples = {samples}: sampled plants need a positive count and "
                            "at least one distribution (--vary)")
    if distributions:
        check_distinct(list(distributions), "--vary")
    # estimates once when b_hat = "estimate" (unless given)
    first = resolve(scenario, estimation=estimation) if estimation is not None \
        else resolve(scenario)
    estimation = first.controller.estimation
    plan = [(law, comp, disc) for disc in discretizations for law in laws
            for comp in COMPENSATIONS[law]]
    # one trajectory per variant is kept (resolved: substeps = "auto" is known now)
    check_memory(simulation_bytes(first, figures=True, runs=len(plan)),
                 *([batch_bytes(first, samples)] if samples else []))
    check_runs_time(first, len(plan) * (2 + samples), threads=workers,
                    keys=("--samples", "--laws"))
    columns = sample_variants(list(distributions), samples, first.order,
                              np.random.default_rng(rng)) \
        if samples else None
    variants = []
    for done, (law, comp, disc) in enumerate(plan, start=1):
        values = {"controller.law": law, "controller.compensation": comp}
        if disc != scenario.controller.discretization:
            values["controller.discretization"] = disc
            if disc == Discretization.EXPLICIT.key:  # the estimate is the implicit law's
                values["controller.disturbance_estimate"] = DisturbanceEstimate.NONE.key
        changed = scenario.with_values(values)
        problem = resolve(changed, estimation=estimation) if estimation is not None \
            else resolve(changed)
        with predicting_inside():
            variants.append(_variant(problem, law, comp, columns, workers, disc))
        if progress is not None:
            progress(done, len(plan))
    best = rank(variants)[0]
    return CompensationStudy(scenario=scenario, criterion=CRITERION, variants=tuple(variants),
                             best={"law": best.law, "compensation": best.compensation,
                                   **({"discretization": best.discretization}
                                      if discretizations != (Discretization.EXPLICIT.key,)
                                      else {})},
                             samples=samples, distributions=tuple(distributions), seed=rng)


def _variant(problem: Problem, law: str, comp: str, columns: dict | None,
             workers: int | None, disc: str = "explicit") -> CompensationVariant:
    """One law x compensation: its nominal run and metrics, and its sampled plants."""
    metrics, diverged = _nominal_metrics(problem)
    result = None
    if not diverged:
        try:
            result = run_problem(problem)
        except SimulationError:  # the batch of one said it would not; keep them apart
            diverged = True
    sampled = None
    if columns is not None:
        batch = run_variants(problem, columns, workers=workers)
        values = np.asarray(batch.metrics[CRITERION], dtype=float)
        ok = ~np.asarray(batch.metrics["diverged"], dtype=bool) & np.isfinite(values)
        sampled = {"success_rate": float(np.mean(batch.metrics["success"])),
                   "diverged": int(np.sum(batch.metrics["diverged"])),
                   # the quantiles are over these variants only (not diverged, finite)
                   "quantile_variants": int(np.sum(ok)), "variants": int(ok.size)}
        sampled.update({f"q{int(100 * q):02d}": (float(np.quantile(values[ok], q))
                                                 if ok.any() else None)
                        for q in QUANTILES})
    return CompensationVariant(law=law, compensation=comp, metrics=metrics,
                               diverged=diverged, sampled=sampled, result=result,
                               discretization=disc)
