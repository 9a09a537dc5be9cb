"""smcde: sliding-mode tracking control with input saturation compensation.

Implements Ma & Zhang (2017): the plant of Eq. 1, the sliding surface of Eq. 2 on
the error compensated by the auxiliary system of Eq. 11, and the control law of
Theorem 3.1 (Eq. 14), for any order n; and beyond it, the super-twisting law and
further input-saturation compensators, compared on the user's own plant
(:func:`compare_compensation`).

The layers, each a subpackage, with data flowing one way: ``scenario`` (TOML,
validation, expressions) -> ``control`` (the law, the controller sample, the auxiliary
system, the sensor model, the observers) -> ``model`` (the plant and the resolved
:class:`Problem`) -> ``analysis`` (feasibility) -> ``engine`` (compiled loop, batches,
metrics) -> ``estimation`` -> ``studies`` -> ``reports`` -> ``cli``, on the
infrastructure of ``runtime`` and ``files``. The names below are the public API.
"""

#: set before the submodules are imported: some of them (generated code) record it.
#: The one place the version is written: pyproject.toml reads this literal at build
#: time ([tool.setuptools.dynamic], without importing smcde), so keep it a plain string.
__version__ = "0.1.0"

from .analysis.feasibility import FeasibilityReport
from .api import feasibility, simulate, simulate_batch
from .engine.batch import BatchResult
from .engine.metrics import Metrics, compute_metrics
from .engine.simulate import SimulationResult
from .engine.simulate import csv_columns as trajectory_columns
from .errors import (
    DataError,
    DependencyError,
    EstimationError,
    ExpressionError,
    ScenarioError,
    SimulationError,
    SmcdeError,
)
from .estimation.comparison import Comparison, compare_optimizers
from .estimation.estimate import EstimationResult, estimate
from .estimation.pipeline import resolve
from .export.c_code import export_c
from .export.control_interop import ControlModels, plant_from_control, to_control
from .export.fmu import FmuExport, write_fmu
from .export.stepping import ControllerState, DiscreteController
from .model.problem import Problem
from .reports.plots import write_figures
from .scenario.load import builtin_scenarios, load_scenario
from .scenario.spec import Scenario, scenario_from_dict
from .studies.compensation import CompensationStudy, compare_compensation
from .studies.montecarlo import MonteCarloResult, montecarlo
from .studies.sampling import parse_vary
from .studies.tune import TuneResult, tune

__all__ = [
    "BatchResult",
    "Comparison",
    "CompensationStudy",
    "ControlModels",
    "ControllerState",
    "DiscreteController",
    "DataError",
    "DependencyError",
    "EstimationError",
    "EstimationResult",
    "ExpressionError",
    "FeasibilityReport",
    "FmuExport",
    "Metrics",
    "MonteCarloResult",
    "Problem",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "SimulationResult",
    "SmcdeError",
    "TuneResult",
    "builtin_scenarios",
    "compare_compensation",
    "compare_optimizers",
    "compute_metrics",
    "estimate",
    "export_c",
    "feasibility",
    "load_scenario",
    "montecarlo",
    "parse_vary",
    "plant_from_control",
    "resolve",
    "scenario_from_dict",
    "simulate",
    "simulate_batch",
    "to_control",
    "trajectory_columns",
    "tune",
    "write_figures",
    "write_fmu",
]

# a wheel's ahead-of-time loops (smcde/warmup.py; the stamp: smcde/runtime/stamp.py), dropped
# if NumPy, Numba or llvmlite changed since the build (Numba loads a cached loop only when
# first called)
from .runtime.stamp import check_stamp as _check_stamp  # noqa: E402

_check_stamp()
