"""smcde: sliding-mode tracking control with input saturation compensation.

Implements Ma & Zhang (2017): the plant of Eq. 1, the sliding surface of Eq. 2 on
the error compensated by the auxiliary system of Eq. 11, and the control law of
Theorem 3.1 (Eq. 14), for any order n.
"""

from .engine.batch import BatchResult, simulate_batch
from .estimation.comparison import Comparison, compare_optimizers
from .errors import DataError, ExpressionError, ScenarioError, SimulationError, SmcdeError
from .estimation.estimate import EstimationResult, estimate
from .model.feasibility import FeasibilityReport, feasibility
from .engine.metrics import Metrics, compute_metrics
from .scenario.spec import Scenario, builtin_scenarios, load_scenario, scenario_from_dict
from .engine.simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "BatchResult",
    "simulate_batch",
    "Comparison",
    "DataError",
    "EstimationResult",
    "compare_optimizers",
    "estimate",
    "ExpressionError",
    "FeasibilityReport",
    "Metrics",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "SimulationResult",
    "SmcdeError",
    "builtin_scenarios",
    "compute_metrics",
    "feasibility",
    "load_scenario",
    "scenario_from_dict",
    "simulate",
]
