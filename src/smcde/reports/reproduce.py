"""``smcde reproduce``: the paper's Section 4 end to end, written with ``REPORT.md``.

:func:`reproduce` runs :func:`smcde.studies.reproduce.run_reproduction` and writes its
results: per scenario the run with the Eq. 11 compensator (figures, metrics,
trajectory) and the run without it (``without-compensator/``), their overlay
(``compensation.png``), the long-horizon overlay, the DE-versus-PSO comparisons
(Figure 3), the compensation table, ``summary.json`` and a report whose every
conclusion is a number from these runs, whichever way it falls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..engine.metrics import Metrics
from ..files import atomic_write_text
from ..studies.reproduce import LONG_HORIZON, LongHorizon, Reproduction, run_reproduction
from .compensation_plots import write_overlay
from .compensation_report import write_compensation_study
from .outputs import to_json, versions, write_comparison, write_simulation
from .plots import drawn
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
              figures: bool = True) -> Reproduced:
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
    """
    out = Path(out_dir)
    rep = run_reproduction(repeats=repeats, progress=progress)
    printed = rep.scenarios["paper-motor"]
    write_comparison(rep.comparison, out, seed=printed.estimation.seed, figures=figures)
    write_comparison(rep.harder, out / "harder-identification",
                     seed=rep.harder_scenario.estimation.seed, figures=figures)
    for name in rep.scenarios:
        (paper, m_paper), (none, m_none) = rep.runs[name], rep.without[name]
        write_simulation(paper, m_paper, out / name, figures=figures)
        write_simulation(none, m_none, out / name / "without-compensator", figures=False,
                         estimation=False)
        if figures:
            runs = {"Eq. 11 compensator (paper)": paper, "no compensator": none}
            drawn(out / name / "compensation.png", lambda path, runs=runs, name=name:
                  write_overlay(runs, path,
                                title=f"{name}: with and without the Eq. 11 compensator"))
    if figures:
        long = rep.long_horizon.runs
        drawn(out / "paper-motor-long.png", lambda path: write_overlay(
            {"Eq. 11 compensator (paper)": long["paper"], "no compensator": long["none"]},
            path, title=f"paper-motor over {LONG_HORIZON:g} s, with and without Eq. 11"))
    write_compensation_study(rep.compensation, out / "compensation", figures=figures)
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
