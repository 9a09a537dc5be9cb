"""Monte-Carlo robustness studies: sample plants and gains, run the batch, summarise.

``smcde montecarlo SCENARIO --samples N --vary b=uniform(15,30) --seed S`` draws N
variants, runs them with :func:`smcde.simulate_batch`, and reports the success
rate (not diverged and |y - y_d| <= mu over the second half of the run), the
quantiles of every metric, histograms, a scatter of the worst cases and
``variants.csv`` with one row per variant.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..engine.batch import BATCH_METRICS, BatchResult, run_variants
from ..engine.calibration import check_runs_time
from ..engine.channels_batch import CHANNEL_METRICS, ChannelsBatchResult, run_channels_variants
from ..engine.simulate import csv_rows
from ..errors import ScenarioError
from ..estimation.pipeline import resolve
from ..files import atomic_writer
from ..model.channels import ChannelsProblem
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO_OR_PROBLEM, instance, options, seed, sequence
from ..runtime.checkpoint import Checkpoint
from ..runtime.lock import hold_folder
from ..runtime.resources import batch_bytes, check_memory
from ..runtime.timing import predicting_inside
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.spec import Scenario
from .sampling import Distribution, JointNormal, correlations, derived_columns, sample_variants
from .sampling import fingerprint as vary_fingerprint

__all__ = ["MonteCarloResult", "ChannelsMonteCarloResult", "montecarlo", "read_variants_csv",
           "QUANTILES"]

#: Quantiles reported for every metric.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte-Carlo study.

    Attributes
    ----------
    batch : BatchResult
        Variants and their metrics.
    distributions : tuple of Distribution or JointNormal
    seed : int
    """

    batch: BatchResult
    distributions: tuple[Distribution | JointNormal, ...]
    seed: int

    @property
    def success_rate(self) -> float:
        """Share of variants that did not diverge and kept |y - y_d| <= mu in the second half."""
        return float(np.mean(self.batch.metrics["success"]))

    def _covered(self, name: str) -> np.ndarray:
        """The values of metric ``name`` the quantiles are taken over: the variants that
        did not diverge and whose value is finite (``time_to_accuracy`` is NaN where the
        error never came within mu)."""
        m = self.batch.metrics
        values = np.asarray(m[name], dtype=float)[~m["diverged"]]
        return values[np.isfinite(values)]

    def quantiles(self) -> dict[str, dict[str, float]]:
        """Quantiles of every numeric metric over the variants that did not diverge and
        have a finite value (how many: :meth:`quantile_variants`)."""
        out = {}
        for name in BATCH_METRICS:
            values = self._covered(name)
            out[name] = ({f"q{int(100 * q):02d}": float(np.quantile(values, q))
                          for q in QUANTILES} if values.size else {})
        return out

    def quantile_variants(self) -> dict[str, int]:
        """For every metric, how many of the variants its quantiles cover (e.g. the
        settling-time quantiles cover only the variants that came within mu)."""
        return {name: int(self._covered(name).size) for name in BATCH_METRICS}

    def correlations(self) -> list[dict]:
        """For each joint normal of ``--vary``: ``keys``, the ``requested`` correlation
        matrix, the ``sample`` correlation matrix of the values drawn and ``samples``."""
        return correlations(list(self.distributions), self.batch.variants)

    def summary(self) -> dict:
        """JSON-ready summary: settings, success rate, divergences, quantiles, and for each
        metric the number of variants its quantiles cover (``quantile_variants``), and
        the correlations of the joint normals (:meth:`correlations`)."""
        m = self.batch.metrics
        return {"scenario": self.batch.scenario.name, "samples": self.batch.size,
                "seed": self.seed, "vary": [str(d) for d in self.distributions],
                "correlations": self.correlations(),
                "derived": dict(self.batch.scenario.montecarlo.derived),
                "success_rate": self.success_rate,
                "diverged": int(np.sum(m["diverged"])),
                "never_within_mu": int(np.sum(np.isnan(m["time_to_accuracy"]))),
                "quantiles": self.quantiles(),
                "quantile_variants": self.quantile_variants()}

    def _columns(self) -> dict[str, np.ndarray]:
        """``variants.csv``'s columns: the variant number, then the batch's columns (the
        flags, e.g. ``diverged``, as booleans)."""
        columns = {"variant": np.arange(self.batch.size)}
        for name, values in self.batch.columns().items():
            values = np.asarray(values)
            columns[name] = values if values.dtype == bool else values.astype(float)
        return columns

    def _repr_html_(self) -> str:
        from ..runtime.frames import html_table

        return html_table(f"MonteCarloResult: {self.batch.scenario.name}", [
            ("variants", self.batch.size), ("seed", self.seed),
            ("vary", ", ".join(map(str, self.distributions))),
            ("success rate", self.success_rate),
            ("diverged", int(np.sum(self.batch.metrics["diverged"])))])

    def to_dataframe(self):
        """``variants.csv`` as a DataFrame: the varied values, then every metric."""
        from ..runtime.frames import dataframe

        return dataframe(self._columns())

    def write_csv(self, path: str | Path) -> Path:
        """``variants.csv``: one row per variant, varied values then every metric, each
        number the shortest text that reads back as the same double (as trajectory.csv),
        each flag (``diverged``, ``success``, ...) ``true`` or ``false`` (pandas reads
        them as booleans; :func:`read_variants_csv` reads the file back)."""
        return _write_columns(path, self._columns(), self.batch.size)


#: Rows of ``variants.csv`` formatted at once.
_CSV_ROWS = 8192


def _write_columns(path: str | Path, data: dict[str, np.ndarray], size: int) -> Path:
    """``variants.csv`` from columns: numbers as the shortest text that reads back as the
    same double, flags (boolean columns) as ``true`` / ``false``."""
    flags = [name for name, values in data.items() if values.dtype == bool]
    numbers = [name for name in data if name not in flags]
    with atomic_writer(path) as handle:
        handle.write(",".join(data) + "\n")
        for start in range(0, size, _CSV_ROWS):
            rows = slice(start, start + _CSV_ROWS)
            text = csv_rows(np.column_stack([np.asarray(data[k][rows], dtype=float)
                                             for k in numbers])).splitlines()
            cells = [line.split(",") for line in text]
            words = {k: np.where(data[k][rows], "true", "false") for k in flags}
            for i, row in enumerate(cells):
                value = iter(row)
                handle.write(",".join(words[k][i] if k in words else next(value)
                                      for k in data) + "\n")
    return Path(path)


def read_variants_csv(path: str | Path) -> dict[str, np.ndarray]:
    """``variants.csv`` as columns: numbers as float64 (bit for bit as written), the
    ``true`` / ``false`` flags as booleans.

    Raises
    ------
    DataError
        A cell that is neither a number nor ``true`` / ``false``, or a short row.
    """
    from ..errors import DataError

    path = Path(path)
    with path.open(encoding="utf-8") as handle:
        header = handle.readline().rstrip("\n").split(",")
        rows = [line.rstrip("\n").split(",") for line in handle if line.strip()]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        cells = []
        for i, row in enumerate(rows):
            if len(row) != len(header):
                raise DataError(path, f"{len(row)} values, expected {len(header)}",
                                line=i + 2)
            cells.append(row[j])
        if cells and all(c in ("true", "false") for c in cells):
            out[name] = np.array([c == "true" for c in cells])
            continue
        try:
            out[name] = np.array([float(c) for c in cells])
        except ValueError:
            bad = next(i for i, c in enumerate(cells) if not _is_number(c))
            raise DataError(path, f"{cells[bad]!r} is neither a number nor true/false",
                            line=bad + 2, column=name) from None
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def montecarlo(scenario: Scenario | Problem, distributions: list[Distribution | JointNormal],
               samples: int, *,
               rng: int = 0, workers: int | None = None, scheduler: object | None = None,
               progress: Callable[[int, int], None] | None = None,
               checkpoint_dir: str | Path | None = None, resume: bool = False,
               chunk_size: int = 2000) -> MonteCarloResult:
    """Sample ``samples`` variants from ``distributions`` and run them.

    A multi-input scenario (or its ``ChannelsProblem``) draws its ``[plant.params]`` and
    ``[controller.params]`` and returns a :class:`ChannelsMonteCarloResult` (the
    summary per channel and the worst over the channels); ``scheduler``,
    ``checkpoint_dir`` and ``resume`` are not built for it.

    Parameters
    ----------
    scenario : Scenario
    distributions : list of Distribution or JointNormal
        From :func:`smcde.sampling.parse_vary` (``KEY1,KEY2=mvnormal(...)``: a
        :class:`~smcde.studies.joint.JointNormal`).
    samples : int
        N.
    rng : int
        Seed; the same seed gives the same variants and results.
    workers, scheduler, progress
        As for :func:`smcde.simulate_batch`.
    checkpoint_dir : path, optional
        Save each completed chunk of ``chunk_size`` variants there (a Ctrl-C or
        SIGTERM keeps them); with ``resume`` reuse the chunks found there, each
        checked to be this run's and intact. Its parent folder (the output
        folder) is locked for this process (:func:`smcde.runtime.lock.hold_folder`)
        until it ends, so a second run on that folder is refused.

    Raises
    ------
    ResumeError
        A chunk or manifest that is not this run's or not intact.
    FolderError, FolderLockedError
        ``checkpoint_dir`` is not smcde's (see :class:`Checkpoint`), or another
        process holds its parent folder.
    """
    if isinstance(scenario, (ChannelsScenario, ChannelsProblem)):
        return _channels_montecarlo(scenario, distributions, samples, rng=rng, workers=workers,
                                    scheduler=scheduler, progress=progress,
                                    checkpoint_dir=checkpoint_dir, resume=resume,
                                    chunk_size=chunk_size)
    instance("scenario", scenario, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
    sequence("distributions", distributions, Distribution, JointNormal,
             what="Distribution or JointNormal (smcde.parse_vary('b=uniform(15,30)'))")
    seed("rng", rng, generator=False)  # recorded: an integer
    options(samples=samples, workers=workers, progress=progress,
            checkpoint_dir=checkpoint_dir, resume=resume, chunk_size=chunk_size)
    if checkpoint_dir is not None:  # before any work: a second run on the folder stops here
        hold_folder(Path(checkpoint_dir).parent)
    check_memory(batch_bytes(scenario, samples))  # before the samples are drawn
    problem = resolve(scenario)
    variants = sample_variants(distributions, samples, problem.order,
                               np.random.default_rng(rng))
    variants.update(derived_columns(problem.scenario, variants, samples))
    if scheduler is None:  # stated or refused (--max-time) before a checkpoint is made
        check_runs_time(problem, samples, threads=workers)
    checkpoint = None
    if checkpoint_dir is not None:
        fingerprint = {"kind": "montecarlo", "scenario": problem.scenario.to_dict(),
                       "vary": vary_fingerprint(distributions),
                       "derived": dict(problem.scenario.montecarlo.derived),
                       "seed": rng,
                       "samples": samples, "chunk_size": chunk_size}
        checkpoint = Checkpoint(checkpoint_dir, fingerprint, resume=resume)
    with predicting_inside():
        batch = run_variants(problem, variants, workers=workers, scheduler=scheduler,
                             progress=progress, checkpoint=checkpoint, chunk_size=chunk_size)
    return MonteCarloResult(batch=batch, distributions=tuple(distributions), seed=rng)


@dataclass(frozen=True)
class ChannelsMonteCarloResult:
    """A Monte-Carlo study of a multi-input scenario.

    Attributes
    ----------
    batch : ChannelsBatchResult
        Variants and their metrics per channel.
    distributions : tuple of Distribution or JointNormal
    seed : int
    """

    batch: ChannelsBatchResult
    distributions: tuple[Distribution | JointNormal, ...]
    seed: int

    @property
    def success_rate(self) -> float:
        """Share of variants that did not stop and kept every |y_i - y_d_i| <= mu_i over
        the second half."""
        return float(np.mean(self.batch.worst["success"]))

    def _covered(self, values: np.ndarray) -> np.ndarray:
        """``values`` over the variants that did not stop, where finite."""
        values = np.asarray(values, dtype=float)[~self.batch.worst["diverged"]]
        return values[np.isfinite(values)]

    def _quantiles(self, values: np.ndarray) -> dict[str, float]:
        covered = self._covered(values)
        return {f"q{int(100 * q):02d}": float(np.quantile(covered, q))
                for q in QUANTILES} if covered.size else {}

    def quantiles(self) -> dict:
        """``channels`` (one mapping per channel: every numeric metric of
        :data:`~smcde.engine.channels_batch.CHANNEL_METRICS` to its quantiles) and
        ``worst`` (the same of the worst over the channels), over the variants that did
        not stop and have a finite value."""
        numeric = [n for n in CHANNEL_METRICS if n != "settled"]
        metrics, worst = self.batch.metrics, self.batch.worst
        return {"channels": [{n: self._quantiles(metrics[n][:, i]) for n in numeric}
                             for i in range(self.batch.scenario.outputs)],
                "worst": {n: self._quantiles(worst[n]) for n in numeric}}

    def summary(self) -> dict:
        """JSON-ready: settings, success rate, stopped runs (diverged, singular B_hat),
        per channel the variants never within mu_i, and :meth:`quantiles`."""
        worst = self.batch.worst
        never = np.isnan(self.batch.metrics["time_to_accuracy"])
        return {"scenario": self.batch.scenario.name, "samples": self.batch.size,
                "seed": self.seed, "vary": [str(d) for d in self.distributions],
                "correlations": correlations(list(self.distributions), self.batch.variants),
                "success_rate": self.success_rate,
                "diverged": int(np.sum(worst["diverged"])),
                "singular": int(np.sum(worst["singular"])),
                "never_within_mu": [int(v) for v in np.sum(never, axis=0)],
                "quantiles": self.quantiles()}

    def to_dataframe(self):
        """The batch's columns (:meth:`ChannelsBatchResult.columns`) as a DataFrame."""
        return self.batch.to_dataframe()

    def columns(self) -> dict[str, np.ndarray]:
        """``variants.csv``'s columns: ``variant``, the drawn values, each metric per
        channel (``NAME_i``) and the worst (``worst_NAME``); flags (``settled_i``,
        ``worst_success``, ``worst_diverged``, ``worst_singular``) as booleans."""
        columns = {"variant": np.arange(self.batch.size)}
        for name, values in self.batch.columns().items():
            values = np.asarray(values)
            columns[name] = values if values.dtype == bool else values.astype(float)
        return columns

    def write_csv(self, path: str | Path) -> Path:
        """``variants.csv`` (:meth:`columns`), numbers exactly, flags ``true`` / ``false``
        (:func:`read_variants_csv` reads it back)."""
        return _write_columns(path, self.columns(), self.batch.size)


def _channels_montecarlo(scenario, distributions, samples, *, rng, workers, scheduler,
                         progress, checkpoint_dir, resume, chunk_size
                         ) -> ChannelsMonteCarloResult:
    """:func:`montecarlo` of a multi-input scenario: its parameters drawn, the batch of
    :func:`~smcde.engine.channels_batch.run_channels_variants`."""
    sequence("distributions", distributions, Distribution, JointNormal,
             what="Distribution or JointNormal (smcde.parse_vary('plant.params.m2="
                  "uniform(1,1.6)'))")
    seed("rng", rng, generator=False)
    options(samples=samples, workers=workers, progress=progress,
            checkpoint_dir=checkpoint_dir, resume=resume, chunk_size=chunk_size)
    for name, value in (("scheduler", scheduler), ("checkpoint_dir", checkpoint_dir),
                        ("resume", resume or None)):
        if value is not None:
            refuse_many_inputs(scenario, f"smcde.montecarlo with {name}=")
    if not distributions:
        raise ScenarioError("distributions: give at least one, e.g. smcde.parse_vary("
                            "'plant.params.m2=uniform(1, 1.6)') (a Monte Carlo of a "
                            "multi-input scenario draws its parameters)")
    for d in distributions:
        for key in (d.keys if isinstance(d, JointNormal) else (d.key,)):
            if not key.startswith(("plant.params.", "controller.params.")):
                raise ScenarioError(
                    f"distributions: {key!r}: a Monte Carlo of a multi-input scenario "
                    "draws plant.params.NAME and controller.params.NAME only (vary the "
                    "per-channel gains, limits and x0 with smcde.simulate_batch)")
    sc = scenario.scenario if isinstance(scenario, ChannelsProblem) else scenario
    variants = sample_variants(list(distributions), samples, sc.states,
                               np.random.default_rng(rng))
    batch = run_channels_variants(scenario, variants, workers=workers, chunk_size=chunk_size,
                                  progress=progress)
    return ChannelsMonteCarloResult(batch=batch, distributions=tuple(distributions), seed=rng)
