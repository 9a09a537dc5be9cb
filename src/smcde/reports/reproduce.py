"""``smcde reproduce``: the paper's Section 4 end to end, written with ``REPORT.md``.

:func:`reproduce` runs :func:`smcde.studies.reproduce.run_reproduction` and writes its
results: per scenario the run with the Eq. 11 compensator (figures, metrics,
trajectory) and the run without it (``without-compensator/``), their overlay
(``compensation.png``), the long-horizon overlay, the DE-versus-PSO comparisons
(Figure 3), the compensation table, ``summary.json`` and a report whose every
conclusion is a number from these runs, whichever way it falls.

On a machine with several cores the comparisons' seeds and then the figures run in
worker processes (:func:`smcde.runtime.processes.process_pool`), while this process
runs the closed loops and writes every file: the same files, the same numbers (only
the measured wall times per optimiser run differ).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..engine.metrics import Metrics
from ..files import atomic_write_text
from ..runtime.arguments import options
from ..runtime.processes import process_pool
from ..studies.reproduce import LongHorizon, Reproduction, run_reproduction
from .compensation_plots import figure_overlay
from .compensation_report import figure_study, write_compensation_study
from .drawing import Drawing
from .estimation_plots import figure_convergence, figure_estimation
from .outputs import to_json, versions, write_comparison, write_simulation
from .plots import figure_makers
from .reproduce_text import render_report

__all__ = ["reproduce", "Reproduced", "scalar_metrics"]


@dataclass(frozen=True)
class Reproduced:
    """What ``smcde reproduce`` computed and where it wrote it.

    Attributes
    ----------
    results : Reproduction
        Everything computed (:class:`smcde.studies.reproduce.Reproduction`).
    report, summary : Path
        The written ``REPORT.md`` and ``summary.json``.
    """

    results: Reproduction
    report: Path
    summary: Path


def scalar_metrics(m: Metrics) -> dict:
    """The scalar entries of ``metrics.json`` (the feasibility report left out)."""
    return {k: v for k, v in m.to_dict().items() if not isinstance(v, dict)}


def reproduce(out_dir: str | Path, *, repeats: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              figures: bool = True, workers: int | None = 1) -> Reproduced:
    """Run Section 4 as printed and its feasible variant; write figures and REPORT.md.

    Parameters
    ----------
    out_dir : path
        Output folder (created); one sub-folder per scenario, each with a
        ``without-compensator`` sub-folder.
    repeats : int, optional
        Seeds R of the DE/PSO comparison of Figure 3; default ``estimation.repeats``
        (30). The harder identification uses min(R, 10).
    progress : callable, optional
        ``progress(done, total)`` after each comparison seed.
    figures : bool
        Draw the figures (default); without, every data file and the report are
        written all the same.
    workers : int or None
        Worker processes for the seeds and the figures: 1 (default) runs everything
        in this process; None, one per core (what ``smcde reproduce`` uses: a script
        doing so must call it under ``if __name__ == "__main__":``, as for every
        process pool).
    """
    options(repeats=repeats, progress=progress, workers=workers)
    out = Path(out_dir)
    with process_pool(workers) as pool:
        rep = run_reproduction(repeats=repeats, progress=progress, executor=pool)
        drawing = Drawing(pool)
        if figures:
            for path, make, *args in _figures(rep, out):
                drawing.submit(path, make, *args)
        return _write(rep, out, figures, drawing)


def _overlays(rep: Reproduction) -> dict[str, tuple]:
    """``compensation.png`` of each scenario and the long-horizon overlay: (runs, title)."""
    out = {f"{name}/compensation.png": (
        {"Eq. 11 compensator (paper)": rep.runs[name][0], "no compensator": rep.without[name][0]},
        f"{name}: with and without the Eq. 11 compensator") for name in rep.scenarios}
    long = rep.long_horizon
    out["paper-motor-long.png"] = (
        {"Eq. 11 compensator (paper)": long.runs["paper"], "no compensator": long.runs["none"]},
        f"paper-motor over {long.t_final:g} s, with and without Eq. 11")
    return out


def _figures(rep: Reproduction, out: Path) -> list[tuple]:
    """Every figure of the reproduction as (path, maker, arguments), the longest to draw
    first (so that the last to finish are short)."""
    jobs = [(out / "compensation" / "compensation.png", figure_study, rep.compensation)]
    jobs += [(out / name, figure_overlay, runs, title)
             for name, (runs, title) in _overlays(rep).items()]
    for name in rep.scenarios:
        result = rep.runs[name][0]
        if result.estimation is not None:
            jobs.append((out / name / "estimation.png", figure_estimation, result.estimation,
                         result.scenario.names))
        jobs += [(out / name / file, make, *args)
                 for file, (make, args) in figure_makers(result).items()]
    jobs += [(out / "fig3_convergence.png", figure_convergence, rep.comparison),
             (out / "harder-identification" / "fig3_convergence.png", figure_convergence,
              rep.harder)]
    return jobs


def _write(rep: Reproduction, out: Path, figures: bool, drawing: Drawing) -> Reproduced:
    printed = rep.scenarios["paper-motor"]
    write_comparison(rep.comparison, out, seed=printed.estimation.seed, figures=figures,
                     drawing=drawing)
    write_comparison(rep.harder, out / "harder-identification",
                     seed=rep.harder_scenario.estimation.seed, figures=figures, drawing=drawing)
    overlays = _overlays(rep)
    for name in rep.scenarios:
        (paper, m_paper), (none, m_none) = rep.runs[name], rep.without[name]
        write_simulation(paper, m_paper, out / name, figures=figures, drawing=drawing)
        write_simulation(none, m_none, out / name / "without-compensator", figures=False,
                         estimation=False)
        if figures:
            drawing.write(out / name / "compensation.png", figure_overlay,
                          *overlays[f"{name}/compensation.png"])
    if figures:
        drawing.write(out / "paper-motor-long.png", figure_overlay,
                      *overlays["paper-motor-long.png"])
    write_compensation_study(rep.compensation, out / "compensation", figures=figures,
                             drawing=drawing)
    summary = atomic_write_text(out / "summary.json", to_json(_summary(rep)))
    text = render_report(rep.scenarios, rep.runs, rep.without, rep.long_horizon,
                         rep.comparison, rep.harder, rep.compensation)
    report = atomic_write_text(out / "REPORT.md", text)
    return Reproduced(results=rep, report=report, summary=summary)


def _summary(rep: Reproduction) -> dict:
    horizon: LongHorizon = rep.long_horizon
    runs, without = rep.runs, rep.without
    return {
        "closed_loop": {name: {"paper": scalar_metrics(runs[name][1]),
                               "none": scalar_metrics(without[name][1])} for name in runs},
        "long_horizon": {"scenario": "paper-motor", "t_final": horizon.t_final,
                         "window": horizon.window,
                         "max_abs_tracking_error": {k: v.tolist()
                                                    for k, v in horizon.max_error.items()},
                         "max_abs_lambda": {k: v.tolist()
                                            for k, v in horizon.max_lambda.items()}},
        "estimation": {"figure3": rep.comparison.summary(), "harder": rep.harder.summary(),
                       "harder_threshold": rep.harder.threshold},
        "compensation": rep.compensation.to_dict(),
        "versions": versions(),
    }
