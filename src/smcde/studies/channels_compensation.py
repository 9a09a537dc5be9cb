"""The compensation study of a multi-input scenario: Eq. 11 per channel against none.

What :func:`smcde.compare_compensation` runs for a
:class:`~smcde.scenario.channels.ChannelsScenario`: the scenario once per compensation
built for many inputs (``"none"`` and ``"paper"``, law ``"smc"``, the explicit
discretisation), everything else equal, each run one row of the multi-input batch
(:func:`~smcde.engine.channels_batch.run_channels_variants`, whose rows equal single
runs bit for bit), and the variants ranked by the worst channel's max |y_i - y_d_i|
over the second half of the run (the single-input criterion, taken over the channels:
a compensation that helps one joint and ruins another is not the better one), ties by
the worst rms error over the run, then the worst TV(u_j), then the run order; a variant
that stopped (diverged, or a singular B_hat(x_k)) ranks last. Per variant and channel:
the second-half and whole-run errors, the time to accuracy, TV(u_j) and the fraction of
samples with v_j outside its limits. With ``samples`` every variant runs the same
sampled plants (``plant.params.NAME`` / ``controller.params.NAME``), reported as the
success rate and the quantiles of the worst channel's second-half error.

The compensations ``"deadzone"`` and ``"chen-ge-ren"``, the super-twisting law and
the implicit discretisation are not built for many inputs: asked for (``laws``,
``discretizations``), they are refused in one line; the study lists the compensations
it could not run (``not_built``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.channels_batch import CHANNEL_METRICS, run_channels_variants
from ..errors import ScenarioError
from ..model.channels import resolve_channels
from ..runtime.arguments import MAX_COUNT, instance, integer, options, seed, sequence
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.codes import Compensation, Discretization, Law
from ..scenario.controller_schema import COMPENSATIONS, DISCRETIZATIONS, LAWS
from .joint import JointNormal
from .sampling import Distribution, check_distinct, sample_variants

__all__ = ["ChannelsCompensationVariant", "ChannelsCompensationStudy",
           "compare_compensation_channels", "CHANNELS_CRITERION", "BUILT_COMPENSATIONS"]

#: The ranking criterion: the worst channel's max |y_i - y_d_i| over the second half.
CHANNELS_CRITERION = "max_abs_tracking_error_second_half"
#: Ties: the worst rms error over the run, then the worst TV(u_j).
_TIES = ("rms_tracking_error", "control_total_variation")
#: The compensations of many inputs, in the single-input study's order.
BUILT_COMPENSATIONS = tuple(c for c in COMPENSATIONS[Law.SMC.key]
                            if Compensation.of(c) in (Compensation.NONE, Compensation.PAPER))
_QUANTILES = (0.05, 0.5, 0.95)


def _value(v: Any) -> Any:
    """A metric for JSON: booleans as they are, NaN and inf as None."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class ChannelsCompensationVariant:
    """One compensation of the study.

    Attributes
    ----------
    law, compensation : str
    channels : tuple of dict
        Per channel: the metrics of :data:`~smcde.engine.channels_batch.CHANNEL_METRICS`
        (None where undefined: ``time_to_accuracy`` of a channel that never settled) and
        ``mu``; ``saturated_fraction`` and ``control_total_variation`` are of input i.
    worst : dict
        The worst of each over the channels (as ``metrics.json``'s ``worst``).
    diverged : bool
        The run stopped (the state left ``simulation.state_limit``, or B_hat(x_k) was
        singular: ``singular``).
    singular : bool
    sampled : dict or None
        With sampled plants: ``success_rate``, ``diverged`` (count), the quantiles
        ``q05``, ``q50``, ``q95`` of the worst channel's second-half error over the
        variants that did not stop, ``quantile_variants`` and ``variants``.
    """

    law: str
    compensation: str
    channels: tuple[dict, ...]
    worst: dict
    diverged: bool
    singular: bool = False
    sampled: dict | None = None

    @property
    def label(self) -> str:
        """``"law / compensation"``."""
        return f"{self.law} / {self.compensation}"

    @property
    def criterion(self) -> float:
        """The worst channel's second-half error; inf when the run stopped."""
        value = self.worst.get(CHANNELS_CRITERION)
        return math.inf if self.diverged or value is None else float(value)

    def to_dict(self) -> dict:
        """The ``compensation.json`` entry."""
        out = {"law": self.law, "compensation": self.compensation,
               "channels": [dict(c) for c in self.channels], "worst": dict(self.worst),
               "diverged": self.diverged, "singular": self.singular}
        if self.sampled is not None:
            out["sampled"] = dict(self.sampled)
        return out


@dataclass(frozen=True)
class ChannelsCompensationStudy:
    """The study of a multi-input scenario: every variant, ranked, and the best.

    Attributes
    ----------
    scenario : ChannelsScenario
    criterion : str
        :data:`CHANNELS_CRITERION` (of the worst channel).
    variants : tuple of ChannelsCompensationVariant
        In the order run.
    best : dict
        ``{"law": ..., "compensation": ...}`` of the first ranked.
    not_built : tuple of str
        The law's compensations not built for many inputs (not run).
    samples : int
    distributions : tuple
    seed : int
    """

    scenario: ChannelsScenario = field(repr=False)
    criterion: str
    variants: tuple[ChannelsCompensationVariant, ...]
    best: dict[str, str]
    not_built: tuple[str, ...] = ()
    samples: int = 0
    distributions: tuple = ()
    seed: int = 0

    def ranked(self) -> list[ChannelsCompensationVariant]:
        """Best first (module docstring)."""
        return _rank(self.variants)

    def to_dict(self) -> dict:
        """The content of ``compensation.json``."""
        out = {"criterion": f"worst over the channels of {self.criterion}",
               "scenario": self.scenario.name, "outputs": self.scenario.outputs,
               "variants": [v.to_dict() for v in self.variants], "best": dict(self.best),
               "not_built": list(self.not_built)}
        if self.samples:
            out.update(samples=self.samples, seed=self.seed,
                       vary=[str(d) for d in self.distributions])
        return out


def _rank(variants: Sequence[ChannelsCompensationVariant]
          ) -> list[ChannelsCompensationVariant]:
    """Smallest criterion first, ties by :data:`_TIES` then run order; stopped runs last."""
    def key(i: int) -> tuple:
        v = variants[i]
        if v.criterion == math.inf:
            return (math.inf,) * (1 + len(_TIES)) + (i,)
        ties = [v.worst.get(name) for name in _TIES]
        return (v.criterion, *(math.inf if t is None else t for t in ties), i)
    return [variants[i] for i in sorted(range(len(variants)), key=key)]


def compare_compensation_channels(scenario: ChannelsScenario, *,
                                  laws: Sequence[str] | None = None,
                                  discretizations: Sequence[str] | None = None,
                                  distributions: Sequence[Distribution] = (),
                                  samples: int = 0, rng: int = 0,
                                  workers: int | None = None,
                                  progress: Callable[[int, int], None] | None = None,
                                  estimation: Any = None) -> ChannelsCompensationStudy:
    """Run a multi-input scenario once per compensation built for it and rank them
    (module docstring); what :func:`smcde.compare_compensation` calls for a
    ``ChannelsScenario``.

    Parameters
    ----------
    scenario : ChannelsScenario
    laws, discretizations : sequence of str, optional
        Only ``["smc"]`` and ``["explicit"]`` are built for many inputs.
    distributions : sequence of Distribution, optional
        With ``samples`` > 0: ``plant.params.NAME`` / ``controller.params.NAME`` to draw
        (:func:`smcde.studies.channels_sampling.parse_channels_vary`).
    samples : int
    rng : int
        Seed of the samples.
    workers : int, optional
        Threads for the batches.
    progress : callable, optional
        ``progress(done, total)`` after each variant.
    estimation : None
        Not built for many inputs (refused when given).

    Returns
    -------
    ChannelsCompensationStudy

    References
    ----------
    Eq. 11 per channel, driven by (B_hat Delta u)_i (docs/many-inputs.md).
    """
    instance("scenario", scenario, ChannelsScenario, what="a ChannelsScenario")
    laws = sequence("laws", laws, str, what="law names", none=True)
    discretizations = sequence("discretizations", discretizations, str,
                               what="discretization names", none=True)
    distributions = sequence("distributions", distributions, Distribution, JointNormal,
                             what="Distribution or JointNormal (smcde.parse_vary("
                                  "'plant.params.m2=uniform(1, 1.6)'))")
    samples = integer("samples", samples, minimum=0, maximum=MAX_COUNT)
    seed("rng", rng, generator=False)
    options(workers=workers, progress=progress)
    if estimation is not None:
        refuse_many_inputs(scenario, "smcde.compare_compensation with estimation=")
    for law in laws or ():
        if law not in LAWS:
            raise ScenarioError(f"laws: {law!r} is not a law; expected {' or '.join(LAWS)}")
        if Law.of(law) is not Law.SMC:
            refuse_many_inputs(scenario, f"smcde.compare_compensation with law {law!r}")
    for disc in discretizations or ():
        if disc not in DISCRETIZATIONS:
            raise ScenarioError(f"discretizations: {disc!r} is not a discretization; "
                                f"expected {' or '.join(DISCRETIZATIONS)}")
        if Discretization.of(disc) is not Discretization.EXPLICIT:
            refuse_many_inputs(scenario, f"smcde.compare_compensation with discretization "
                                         f"{disc!r}")
    if samples and not distributions:
        raise ScenarioError(f"samples = {samples}: sampled plants need at least one "
                            "distribution (--vary)")
    for d in distributions:
        for key in (d.keys if isinstance(d, JointNormal) else (d.key,)):
            if not key.startswith(("plant.params.", "controller.params.")):
                raise ScenarioError(
                    f"distributions: {key!r}: a compensation study of a multi-input scenario "
                    "draws plant.params.NAME and controller.params.NAME only")
    if distributions:
        check_distinct(list(distributions), "--vary")
    columns = sample_variants(list(distributions), samples, scenario.states,
                              np.random.default_rng(rng)) if samples else None
    variants = []
    for done, comp in enumerate(BUILT_COMPENSATIONS, start=1):
        changed = scenario.with_values({"controller.law": Law.SMC.key,  # the study is of Eq. 14
                                        "controller.compensation": comp})
        variants.append(_variant(changed, comp, columns, workers))
        if progress is not None:
            progress(done, len(BUILT_COMPENSATIONS))
    best = _rank(variants)[0]
    return ChannelsCompensationStudy(
        scenario=scenario, criterion=CHANNELS_CRITERION, variants=tuple(variants),
        best={"law": best.law, "compensation": best.compensation},
        not_built=tuple(c for c in COMPENSATIONS[Law.SMC.key] if c not in BUILT_COMPENSATIONS),
        samples=samples, distributions=tuple(distributions), seed=rng)


def _variant(scenario: ChannelsScenario, comp: str, columns: dict | None,
             workers: int | None) -> ChannelsCompensationVariant:
    """One compensation: its nominal run's metrics (a batch of one row, which equals
    :func:`smcde.simulate` of the scenario bit for bit) and its sampled plants."""
    problem = resolve_channels(scenario)
    nominal = run_channels_variants(problem, {"controller.eta": [list(scenario.eta)]},
                                    workers=1)
    channels = []
    for i in range(scenario.outputs):
        entry = {name: _value(nominal.metrics[name][0, i]) for name in CHANNEL_METRICS}
        entry["mu"] = float(scenario.mu[i])
        channels.append(entry)
    worst = {name: _value(nominal.worst[name][0]) for name in CHANNEL_METRICS}
    diverged = bool(nominal.worst["diverged"][0])
    sampled = None
    if columns is not None:
        batch = run_channels_variants(problem, columns, workers=workers)
        values = np.asarray(batch.worst[CHANNELS_CRITERION], dtype=float)
        ok = ~batch.worst["diverged"] & np.isfinite(values)
        sampled = {"success_rate": float(np.mean(batch.worst["success"])),
                   "diverged": int(np.sum(batch.worst["diverged"])),
                   "quantile_variants": int(np.sum(ok)), "variants": int(ok.size)}
        sampled.update({f"q{int(100 * q):02d}": (float(np.quantile(values[ok], q))
                                                 if ok.any() else None)
                        for q in _QUANTILES})
    return ChannelsCompensationVariant(
        law=Law.SMC.key, compensation=comp, channels=tuple(channels), worst=worst,
        diverged=diverged, singular=bool(nominal.worst["singular"][0]), sampled=sampled)
