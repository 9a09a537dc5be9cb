"""The model: plant (Eq. 1), reference (Assumption 2.1), auxiliary system (Eq. 11),
the controller sample (Eqs. 2, 11 and 14, super-twisting, compensators),
feasibility, and the resolved :class:`Problem`.

Pure mathematics on a validated scenario; no simulation loop (that is
:mod:`smcde.engine`).
"""

from .feasibility import FeasibilityReport, feasibility_report
from .problem import ControllerValues, Problem

__all__ = ["ControllerValues", "FeasibilityReport", "Problem", "feasibility_report"]
