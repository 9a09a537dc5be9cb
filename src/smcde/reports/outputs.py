"""A run's output folder: resolved scenario, trajectory, metrics, figures.

Every file is written atomically; ``metrics.json`` records the package and
dependency versions next to the metrics so a result can be traced to its code.
"""

from __future__ import annotations

import json
import math
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from ..errors import SmcdeError
from ..estimation.estimate import EstimationResult
from ..files import atomic_write_text, atomic_writer
from ..engine.metrics import Metrics
from .plots import write_figures
from .estimation_plots import write_history
from ..engine.simulate import SimulationResult

__all__ = ["prepare_out_dir", "write_simulation", "write_estimation", "versions", "to_json"]

_PACKAGES = ("smcde", "numpy", "scipy", "sympy", "matplotlib")


class OutputDirError(SmcdeError, FileExistsError):
    """The output folder exists and is not empty, and ``force`` was not given."""


def prepare_out_dir(path: str | Path, *, force: bool = False) -> Path:
    """Create ``path``; refuse a non-empty existing folder unless ``force``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputDirError(f"--out {out}: folder is not empty; pass --force to overwrite "
                             "its files, or choose another folder")
    out.mkdir(parents=True, exist_ok=True)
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


def write_simulation(result: SimulationResult, metrics: Metrics, out_dir: str | Path
                     ) -> list[Path]:
    """Write ``scenario.toml``, ``trajectory.csv``, ``metrics.json`` and the figures.

    Returns
    -------
    list of Path
        Every file written.
    """
    out = Path(out_dir)
    written = [atomic_write_text(out / "scenario.toml", result.scenario.to_toml())]
    result.to_csv(out / "trajectory.csv")
    written.append(out / "trajectory.csv")
    data = metrics.to_dict()
    data["run"] = {"scenario": result.scenario.name, "source": result.scenario.source,
                   "b": result.scenario.plant.b, "b_hat": result.b_hat,
                   "b_hat_method": result.estimation.method if result.estimation else "given",
                   "versions": versions()}
    written.append(atomic_write_text(out / "metrics.json", to_json(data)))
    written.extend(write_figures(result, out))
    if result.estimation is not None:
        written.extend(write_estimation(result.estimation, out))
    return written


def write_estimation(result: EstimationResult, out_dir: str | Path) -> list[Path]:
    """Write ``estimation.json``, ``history.csv`` (best J per generation) and the figure."""
    out = Path(out_dir)
    data = result.to_dict()
    data["versions"] = versions()
    written = [atomic_write_text(out / "estimation.json", to_json(data))]
    with atomic_writer(out / "history.csv") as handle:
        handle.write("generation,best_J\n")
        for g, value in enumerate(result.history):
            handle.write(f"{g},{value:.17g}\n")
    written.append(out / "history.csv")
    written.append(write_history(result, out / "estimation.png"))
    return written
