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

from ..engine.batch import BATCH_METRICS, BatchResult, simulate_batch
from ..engine.checkpoint import Checkpoint
from ..files import atomic_writer
from ..reports.plots import new_figure, save_figure
from .sampling import Distribution, sample_variants
from ..scenario.spec import Scenario

__all__ = ["MonteCarloResult", "montecarlo", "QUANTILES"]

#: Quantiles reported for every metric.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte-Carlo study.

    Attributes
    ----------
    batch : BatchResult
        Variants and their metrics.
    distributions : tuple of Distribution
    seed : int
    """

    batch: BatchResult
    distributions: tuple[Distribution, ...]
    seed: int

    @property
    def success_rate(self) -> float:
        """Share of variants that did not diverge and kept |y - y_d| <= mu in the second half."""
        return float(np.mean(self.batch.metrics["success"]))

    def quantiles(self) -> dict[str, dict[str, float]]:
        """Quantiles of every numeric metric over the variants that did not diverge."""
        m = self.batch.metrics
        ok = ~m["diverged"]
        out = {}
        for name in BATCH_METRICS:
            values = np.asarray(m[name], dtype=float)[ok]
            values = values[np.isfinite(values)]
            out[name] = ({f"q{int(100 * q):02d}": float(np.quantile(values, q))
                          for q in QUANTILES} if values.size else {})
        return out

    def summary(self) -> dict:
        """JSON-ready summary: settings, success rate, divergences, quantiles."""
        m = self.batch.metrics
        return {"scenario": self.batch.scenario.name, "samples": self.batch.size,
                "seed": self.seed, "vary": [str(d) for d in self.distributions],
                "success_rate": self.success_rate,
                "diverged": int(np.sum(m["diverged"])),
                "never_within_mu": int(np.sum(np.isnan(m["time_to_accuracy"]))),
                "quantiles": self.quantiles()}

    def write_csv(self, path: str | Path) -> Path:
        """``variants.csv``: one row per variant, varied values then every metric."""
        b = self.batch
        columns, data = ["variant"], [np.arange(b.size)]
        for key, values in b.variants.items():
            if values.ndim == 2:
                for j in range(values.shape[1]):
                    columns.append(f"{key}_{j + 1}")
                    data.append(values[:, j])
            else:
                columns.append(key)
                data.append(values)
        for name in BATCH_METRICS:
            columns.append(name)
            data.append(np.asarray(b.metrics[name], dtype=float))
        with atomic_writer(path) as handle:
            np.savetxt(handle, np.column_stack(data), delimiter=",", header=",".join(columns),
                       comments="", fmt="%.10g")
        return Path(path)

    def write_figures(self, out_dir: str | Path) -> list[Path]:
        """``histograms.png`` of key metrics and ``worst_cases.png``."""
        out = Path(out_dir)
        m = self.batch.metrics
        ok = ~m["diverged"]
        fig = new_figure(2)
        axes = fig.subplots(2, 2).ravel()
        for ax, name in zip(axes, ("max_abs_tracking_error_second_half", "rms_tracking_error",
                                   "saturated_fraction", "control_total_variation")):
            values = np.asarray(m[name], dtype=float)[ok]
            ax.hist(values[np.isfinite(values)], bins=40, color="C0")
            if name == "max_abs_tracking_error_second_half":
                ax.axvline(self.batch.scenario.reference.mu, color="C3", ls="--", label="mu")
                ax.legend(fontsize=8)
            ax.set_title(name, fontsize=9)
        fig.suptitle(f"{self.batch.scenario.name}: {self.batch.size} variants, success "
                     f"{100 * self.success_rate:.1f} %")
        paths = [save_figure(fig, out / "histograms.png")]
        paths.append(save_figure(self._worst_cases_figure(), out / "worst_cases.png"))
        return paths

    def _worst_cases_figure(self):
        b, m = self.batch, self.batch.metrics
        scalar = [k for k, v in b.variants.items() if v.ndim == 1]
        err = np.asarray(m["max_abs_tracking_error_second_half"], dtype=float)
        err = np.where(m["diverged"] | ~np.isfinite(err), np.nanmax(err[np.isfinite(err)],
                                                                     initial=1.0), err)
        fig = new_figure()
        ax = fig.subplots()
        xs = b.variants[scalar[0]] if scalar else np.arange(b.size)
        ys = b.variants[scalar[1]] if len(scalar) > 1 else err
        points = ax.scatter(xs, ys, c=np.log10(np.maximum(err, 1e-16)), s=6, cmap="viridis")
        worst = np.argsort(err)[-10:]
        ax.scatter(xs[worst], ys[worst], facecolors="none", edgecolors="C3", s=40,
                   label="10 worst")
        ax.set_xlabel(scalar[0] if scalar else "variant")
        ax.set_ylabel(scalar[1] if len(scalar) > 1 else "max |y - y_d|, second half")
        fig.colorbar(points, ax=ax, label="log10 max |y - y_d|, second half")
        ax.legend(fontsize=8)
        return fig


def montecarlo(scenario: Scenario, distributions: list[Distribution], samples: int, *,
               rng: int = 0, workers: int | None = None, scheduler: object | None = None,
               progress: Callable[[int, int], None] | None = None,
               checkpoint_dir: str | Path | None = None, resume: bool = False,
               chunk_size: int = 2000) -> MonteCarloResult:
    """Sample ``samples`` variants from ``distributions`` and run them.

    Parameters
    ----------
    scenario : Scenario
    distributions : list of Distribution
        From :func:`smcde.sampling.parse_vary`.
    samples : int
        N.
    rng : int
        Seed; the same seed gives the same variants and results.
    workers, scheduler, progress
        As for :func:`smcde.simulate_batch`.
    checkpoint_dir : path, optional
        Save each completed chunk of ``chunk_size`` variants there (a Ctrl-C or
        SIGTERM keeps them); with ``resume`` reuse the chunks found there.
    """
    variants = sample_variants(distributions, samples, scenario.plant.order,
                               np.random.default_rng(rng))
    checkpoint = None
    if checkpoint_dir is not None:
        fingerprint = {"kind": "montecarlo", "scenario": scenario.to_dict(),
                       "vary": [[d.key, d.kind, list(d.args)] for d in distributions],
                       "seed": rng,
                       "samples": samples, "chunk_size": chunk_size}
        checkpoint = Checkpoint(checkpoint_dir, fingerprint, resume=resume)
    batch = simulate_batch(scenario, variants, workers=workers, scheduler=scheduler,
                           progress=progress, checkpoint=checkpoint, chunk_size=chunk_size)
    return MonteCarloResult(batch=batch, distributions=tuple(distributions), seed=rng)
