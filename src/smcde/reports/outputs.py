"""A run's output folder: resolved scenario, trajectory, metrics, figures.

Every file is written atomically, and the files of one ``write_*`` call as one
set (:func:`smcde.files.output_set`): an interruption leaves the old set or the
new one, never new data beside old figures, and no temporary file.
``metrics.json`` records the package and dependency versions next to the
metrics so a result can be traced to its code.
"""

from __future__ import annotations

import json
import math
import os
import platform
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.metrics import Metrics
from ..engine.simulate import SimulationResult
from ..errors import OutputDirError
from ..estimation.comparison import Comparison
from ..estimation.estimate import EstimationResult
from ..estimation.saved import IDENTITY_KEY, scenario_identity
from ..files import TEMP_PREFIX, atomic_write_text, atomic_writer, output_set, start_run
from ..runtime.lock import hold_folder
from ..scenario.spec import Scenario
from .drawing import Drawing
from .estimation_plots import figure_convergence, figure_estimation
from .plots import write_figures

__all__ = ["prepare_out_dir", "write_simulation", "write_estimation", "write_comparison",
           "comparison_rows", "versions", "to_json", "command_summary"]

#: Rows of the DE-versus-PSO table: summary key, label, number format.
COMPARISON_ROWS = (
    ("reached_fraction", "share reaching the threshold", ".0%"),
    ("median_generations_to_threshold", "median generations to threshold", ".4g"),
    ("median_evaluations_to_threshold", "median evaluations to threshold", ".5g"),
    ("median_final_J", "median final J", ".3g"),
    ("median_max_abs_error", "median max abs(theta_hat - theta)", ".3g"),
    ("worst_max_abs_error", "worst max abs(theta_hat - theta)", ".3g"),
    ("median_wall_time", "median wall time per run [s]", ".3g"),
)

_PACKAGES = ("smcde", "numpy", "scipy", "sympy", "matplotlib")


def prepare_out_dir(path: str | Path, *, force: bool = False, lock: bool = True) -> Path:
    """Create ``path``; refuse a non-empty existing folder unless ``force``.

    The folder is created and a temporary file written to it and removed, so that a
    folder that cannot be written fails here, before a long run, not after it.
    smcde's own bookkeeping (``.smcde*`` names: lock, file list, temporary files)
    does not make a folder non-empty. ``force`` never deletes anything by itself:
    the next set of outputs replaces smcde's files of the earlier run (see
    :func:`smcde.files.output_set`); a user's other files stay.

    With ``lock``, the folder is locked for this process until it ends
    (:func:`smcde.runtime.lock.hold_folder`, which also cleans what a killed run
    left) and a new run of the folder starts (:func:`smcde.files.start_run`).

    Raises
    ------
    OutputDirError
        ``reason`` ``"not a folder"``, ``"not empty"`` or ``"not writable"``.
    FolderLockedError
        With ``lock``: another smcde process holds the folder (its PID is named).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(out, "not a folder")
    if out.is_dir() and not force and any(not p.name.startswith(".smcde")
                                          for p in out.iterdir()):
        raise OutputDirError(out, "not empty")
    try:
        out.mkdir(parents=True, exist_ok=True)
        handle, probe = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}write-test.", dir=out)
        os.close(handle)
        os.unlink(probe)
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise OutputDirError(out, "not writable",
                             getattr(exc, "strerror", None) or str(exc)) from exc
    if lock:
        hold_folder(out)
        start_run(out)
    return out


def versions() -> dict[str, str]:
    """Versions of Python, smcde and its main dependencies."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def to_json(data: Any) -> str:
    """JSON text with non-finite floats written as null (JSON has no NaN)."""
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v
    return json.dumps(clean(data), indent=2) + "\n"


def write_simulation(result: SimulationResult, metrics: Metrics, out_dir: str | Path, *,
                     figures: bool = True, estimation: bool = True,
                     trajectory_every: int | None = 1,
                     drawing: Drawing | None = None) -> list[Path]:
    """Write ``scenario.toml``, ``trajectory.csv``, ``metrics.json``, the figures and the
    estimation's files (when b_hat was estimated).

    ``figures = False`` leaves out every figure; ``estimation = False`` the estimation's
    files (which another folder of the same run already holds). ``trajectory_every = K``
    writes every K-th
    sample to ``trajectory.csv``; None writes no trajectory. ``drawing`` has figures drawn
    ahead (:class:`smcde.reports.drawing.Drawing`). The files are written as one set
    (:func:`smcde.files.output_set`): all of them or, if interrupted, none; files
    smcde wrote into the folder in an earlier run and not written again go.

    Returns
    -------
    list of Path
        Every file written.
    """
    with output_set(out_dir) as out:
        return _write_simulation(result, metrics, out, figures, estimation, trajectory_every,
                                 drawing)


def _write_simulation(result: SimulationResult, metrics: Metrics, out: Path,
                      figures: bool, estimation: bool, every: int | None,
                      drawing: Drawing | None) -> list[Path]:
    written = [atomic_write_text(out / "scenario.toml", result.scenario.to_toml())]
    if every is not None:
        result.to_csv(out / "trajectory.csv", every=every)
        written.append(out / "trajectory.csv")
    data = metrics.to_dict()
    controller = result.problem.controller
    data["run"] = {"scenario": result.scenario.name, "source": result.scenario.source,
                   "b": result.scenario.plant.b,
                   **({"b_expression": result.scenario.plant.b_expression}
                      if result.scenario.plant.b_expression else {}),
                   "b_hat": result.b_hat,
                   "b_hat_method": result.estimation.method if result.estimation else "given",
                   "params_hat": dict(controller.params), "sources": dict(controller.sources),
                   "disturbance_bound": result.problem.disturbance_bound,
                   "substeps": result.problem.substeps,
                   "spectral_radius": result.problem.stiffness.spectral_radius,
                   "names": {"states": [result.scenario.names.state(i)
                                        for i in range(result.problem.order)],
                             "input": result.scenario.names.input_label,
                             "time": result.scenario.names.time_label},
                   "versions": versions()}
    if result.problem.reference.commanded:
        data["run"]["reference"] = command_summary(result.problem)
    written.append(atomic_write_text(out / "metrics.json", to_json(data)))
    if figures:
        written.extend(write_figures(result, out, drawing=drawing))  # a failure: a warning
    if estimation and result.estimation is not None:
        written.extend(write_estimation(result.estimation, out, figures=figures,
                                        scenario=result.scenario, drawing=drawing))
    return written


def command_summary(problem) -> dict[str, Any]:
    """What a run with ``reference.source = "command"`` assumed of the command: the filter,
    the range of the run's good commands, the faults held, max |y_d^(i)| of its output."""
    ref, spec = problem.reference, problem.scenario.reference
    commands = ref.commands
    good = commands[(commands >= ref.filter.low) & (commands <= ref.filter.high)]
    return {"source": "command", "command": spec.command,
            "filter_bandwidth": spec.filter_bandwidth, "rate_limit": spec.rate_limit,
            "accel_limit": spec.accel_limit,
            "command_range": [float(good.min()), float(good.max())] if good.size else None,
            "good_command_range": [ref.filter.low, ref.filter.high],
            "command_faults": ref.faults,
            "max_abs_y_d": [float(v) for v in np.max(np.abs(problem.yd), axis=0)]}


def write_estimation(result: EstimationResult, out_dir: str | Path, *,
                     figures: bool = True, scenario: Scenario | None = None,
                     drawing: Drawing | None = None) -> list[Path]:
    """Write ``estimation.json``, ``history.csv`` (best J per generation) and the figure.

    ``estimation.json`` holds :meth:`EstimationResult.to_dict` (with ``fit``,
    ``uncertainty`` and ``uncertainty_method``), the versions and, given the
    ``scenario`` estimated, its identity (``scenario_identity``: name and table
    hashes, :func:`smcde.estimation.saved.scenario_identity`), which ``simulate
    --estimation`` checks; ``estimation.png`` shows the measured against the model
    output, the residuals and J per generation.
    """
    data = result.to_dict()
    if scenario is not None:
        data[IDENTITY_KEY] = scenario_identity(scenario)
    data["versions"] = versions()
    with output_set(out_dir) as out:
        written = [atomic_write_text(out / "estimation.json", to_json(data))]
        with atomic_writer(out / "history.csv") as handle:
            handle.write("generation,best_J\n")
            for g, value in enumerate(result.history):
                handle.write(f"{g},{value:.17g}\n")
        written.append(out / "history.csv")
        if figures:
            names = scenario.names if scenario is not None else None
            written.extend((drawing or Drawing()).write(out / "estimation.png",
                                                        figure_estimation, result, names))
    return written


def comparison_rows(comparison: Comparison) -> list[tuple[str, str, str]]:
    """The DE-versus-PSO table as (label, DE, PSO) text rows (terminal and report)."""
    s = comparison.summary()
    return [(label, _number(s["de"][key], spec), _number(s["pso"][key], spec))
            for key, label, spec in COMPARISON_ROWS]


def _number(value: float, spec: str) -> str:
    return "never" if value is None or math.isnan(value) else format(value, spec)


def write_comparison(comparison: Comparison, out_dir: str | Path, *, seed: int,
                     figures: bool = True, drawing: Drawing | None = None) -> list[Path]:
    """Write ``comparison.json`` (one schema for ``compare`` and ``reproduce``) and Figure 3
    (unless ``figures`` is false; drawn ahead by ``drawing`` if it was given it)."""
    data = {"summary": comparison.summary(), "threshold": comparison.threshold,
            "repeats": comparison.repeats, "population": comparison.population,
            "names": list(comparison.names),
            "true_values": [float(v) for v in comparison.true_values],
            "lstsq": None if comparison.lstsq is None else [float(v) for v in comparison.lstsq],
            "data": comparison.data, "seed": seed, "versions": versions()}
    with output_set(out_dir) as out:
        written = [atomic_write_text(out / "comparison.json", to_json(data))]
        if figures:
            written.extend((drawing or Drawing()).write(out / "fig3_convergence.png",
                                                        figure_convergence, comparison))
        return written
