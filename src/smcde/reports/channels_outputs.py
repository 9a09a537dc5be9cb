"""The output folder of a multi-input run: ``scenario.toml``, ``trajectory.csv`` and
``metrics.json`` (the columns and keys of :mod:`smcde.engine.channels_simulate`), and the
figures per channel and per input (:mod:`smcde.reports.channels_plots`).

Written as one set (:func:`smcde.files.output_set`), as the single-input folder is
(:mod:`smcde.reports.outputs`); the data files first, so a figure that cannot be drawn
(a FigureWarning) never costs them.
"""

from __future__ import annotations

from pathlib import Path

from ..engine.channels_simulate import ChannelsMetrics, ChannelsResult
from ..files import atomic_write_text, output_set
from .channels_plots import write_channels_figures
from .outputs import to_json, versions

__all__ = ["write_channels_simulation"]


def write_channels_simulation(result: ChannelsResult, metrics: ChannelsMetrics,
                              out_dir: str | Path, *, trajectory_every: int | None = 1,
                              figures: bool = True) -> list[Path]:
    """Write the folder of a multi-input run; ``trajectory_every = K`` writes every K-th
    sample to ``trajectory.csv``, None none; ``figures`` the figures of
    :data:`~smcde.reports.channels_plots.CHANNELS_FIGURES`. Returns every file written."""
    with output_set(out_dir) as out:
        written = [atomic_write_text(out / "scenario.toml", result.scenario.to_toml())]
        if trajectory_every is not None:
            result.to_csv(out / "trajectory.csv", every=trajectory_every)
            written.append(out / "trajectory.csv")
        problem, sc = result.problem, result.scenario
        data = metrics.to_dict()
        data["run"] = {"scenario": sc.name, "source": sc.source, "outputs": sc.outputs,
                       "order": list(sc.order), "b": [list(row) for row in sc.b],
                       "b_hat": [list(row) for row in sc.b_hat],
                       "params_hat": {**sc.params, **sc.controller_params},
                       "substeps": problem.substeps,
                       "spectral_radius": problem.stiffness.spectral_radius,
                       "versions": versions()}
        written.append(atomic_write_text(out / "metrics.json", to_json(data)))
        if figures:
            written += write_channels_figures(result, out)
        return written
