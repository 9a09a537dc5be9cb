"""smcde: sliding-mode tracking control with input saturation compensation.

Implements Ma & Zhang (2017): the plant of Eq. 1, the sliding surface of Eq. 2 on
the error compensated by the auxiliary system of Eq. 11, and the control law of
Theorem 3.1 (Eq. 14), for any order n.
"""

from .errors import ExpressionError, ScenarioError, SimulationError, SmcdeError
from .feasibility import FeasibilityReport, feasibility
from .metrics import Metrics, compute_metrics
from .scenario import Scenario, builtin_scenarios, load_scenario, scenario_from_dict
from .simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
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
