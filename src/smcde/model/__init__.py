"""The model: plant (Eq. 1), reference (Assumption 2.1), auxiliary system (Eq. 11),
control law (Eqs. 2 and 14), feasibility, and the resolved :class:`Problem`.

Pure mathematics on a validated scenario; no simulation loop (that is
:mod:`smcde.engine`).
"""

from .feasibility import FeasibilityReport, feasibility
from .problem import ControllerValues, Problem, resolve

__all__ = ["ControllerValues", "FeasibilityReport", "Problem", "feasibility", "resolve"]
