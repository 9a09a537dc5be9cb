"""The compensation study on disk and on screen: ``compensation.json``, figures, a table."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..files import atomic_write_text
from ..studies.compensation import CompensationStudy, compensation_state
from .compensation_plots import ERROR_FLOOR
from .drawing import Drawing
from .outputs import to_json
from .plots import error_label, new_figure, plain

__all__ = ["write_compensation_study", "study_table", "figure_study", "figure_sampled"]


def _fmt(value, spec: str = ".3g") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, spec)


def study_table(study: CompensationStudy) -> list[str]:
    """Markdown table of the variants, best first (also printed by ``smcde compensation``)."""
    sampled = study.samples > 0
    both = study.compares_discretizations
    head = ["rank", "law", "compensation", *(["discretization"] if both else []),
            f"{study.criterion}", "rms_tracking_error",
            "saturated", "time_to_accuracy", "diverged"]
    if sampled:
        head += ["success (sampled)", "q50", "q95", "quantiles over"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, v in enumerate(study.ranked(), start=1):
        m = v.metrics
        row = [str(i), v.law, v.compensation, *([v.discretization] if both else []),
               _fmt(m.get(study.criterion)),
               _fmt(m.get("rms_tracking_error")),
               f"{100 * m['saturated_fraction']:.1f} %" if m.get("saturated_fraction")
               is not None else "-", _fmt(m.get("time_to_accuracy"), ".4g"),
               "yes" if v.diverged else "no"]
        if sampled:
            s = v.sampled or {}
            row += [f"{100 * s.get('success_rate', 0.0):.1f} %", _fmt(s.get("q50")),
                    _fmt(s.get("q95")),
                    f"{s.get('quantile_variants', 0)} of {s.get('variants', 0)}"]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def figure_study(study: CompensationStudy):
    """|y - y_d| (log scale, with mu), u and each variant's compensation state."""
    fig = new_figure(3, height=2.8)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    ax1.axhline(study.scenario.reference.mu, color="k", ls="--", lw=0.8, label="mu")
    for i, v in enumerate(study.variants):
        r = v.result
        if r is None:
            continue
        color, style = f"C{i % 10}", ("-" if i < 10 else ":")
        ax1.semilogy(r.t, np.maximum(np.abs(r.tracking_error), ERROR_FLOOR), lw=0.6,
                     color=color, ls=style, label=v.label)
        ax2.plot(r.t, r.u, lw=0.4, color=color, ls=style, alpha=0.7)
        ax3.plot(r.t, compensation_state(r), lw=0.8, color=color, ls=style)
    best = f"{study.best['law']} / {study.best['compensation']}"
    ax1.set_title(plain(f"{study.scenario.name}: best {best} by {study.criterion}"),
                  fontsize=9)
    names = study.scenario.names
    ax1.set_ylabel(error_label(names))
    ax1.legend(loc="lower left", fontsize=6, ncol=3)
    ax2.set_ylabel(names.input_label)
    ax3.set_ylabel("compensation state")
    ax3.set_xlabel(names.time_label)
    return fig


def figure_sampled(study: CompensationStudy):
    """Success rate and the criterion's quantiles over the sampled plants, per variant."""
    fig = new_figure(2, height=2.8)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    labels = [v.label for v in study.variants]
    x = np.arange(len(labels))
    ax1.bar(x, [100 * (v.sampled or {}).get("success_rate", 0.0) for v in study.variants],
            color="C0")
    ax1.set_ylabel("success [%]")
    ax1.set_title(plain(f"{study.scenario.name}: {study.samples} sampled plants per variant"),
                  fontsize=9)
    for i, v in enumerate(study.variants):
        s = v.sampled or {}
        if s.get("q50") is None:
            continue
        lo, mid, hi = s["q05"], s["q50"], s["q95"]
        ax2.errorbar([i], [mid], yerr=[[mid - lo], [hi - mid]], fmt="o", color="C1", capsize=3)
    ax2.axhline(study.scenario.reference.mu, color="k", ls="--", lw=0.8, label="mu")
    ax2.set_yscale("log")
    ax2.set_ylabel(error_label(study.scenario.names, study.criterion), fontsize=7)
    ax2.legend(fontsize=7)
    ax2.set_xticks(x, labels, rotation=30, ha="right", fontsize=7)
    return fig


def write_compensation_study(study: CompensationStudy, out_dir: str | Path, *,
                             figures: bool = True, drawing: Drawing | None = None) -> list[Path]:
    """``compensation.json``, ``compensation.png`` (and ``compensation_sampled.png``); the
    figures only if ``figures`` (drawn ahead by ``drawing`` if it was given them)."""
    out = Path(out_dir)
    written = [atomic_write_text(out / "compensation.json", to_json(study.to_dict()))]
    if not figures:
        return written
    drawing = drawing or Drawing()
    written.extend(drawing.write(out / "compensation.png", figure_study, study))
    if study.samples:
        written.extend(drawing.write(out / "compensation_sampled.png", figure_sampled, study))
    return written
