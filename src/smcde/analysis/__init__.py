"""The analysis: questions asked of a resolved problem, before or without a run.

The feasibility report (:func:`feasibility_report`): the authority and the bounds of
Theorem 3.1, the predicted transients of the law (Eq. 14) and of super-twisting, the
sampled and tube checks, and what the sensor and observer allow. It reads the resolved
:class:`~smcde.model.problem.Problem` and calls the controller's arithmetic
(:mod:`smcde.control`); it runs no closed loop, so it sits below the engine, whose
metrics carry the report of their run's problem.
"""

from .feasibility import FeasibilityReport, feasibility_report

__all__ = ["FeasibilityReport", "feasibility_report"]
