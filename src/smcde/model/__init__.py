"""The model: the plant (Eq. 1), the reference (Assumption 2.1), the stiffness of f,
and the resolved :class:`Problem` built from the plant and the controller's
declarations (:mod:`smcde.control`).

Pure mathematics on a validated scenario; no simulation loop (that is
:mod:`smcde.engine`) and no questions asked of the problem (that is
:mod:`smcde.analysis`).
"""

from .problem import ControllerValues, Problem

__all__ = ["ControllerValues", "Problem"]
