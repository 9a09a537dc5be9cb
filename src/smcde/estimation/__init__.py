"""Estimation (Section 3.2): the identification experiment, logged data, the criterion
J (Eq. 10), DE / PSO / least squares (SciPy's private DE API isolated in
``scipy_de``), the DE-versus-PSO comparison, and the pipeline that estimates before
a controller with ``b_hat = "estimate"`` is resolved."""

from .comparison import Comparison, compare_optimizers
from .estimate import EstimationResult, estimate
from .pipeline import resolve

__all__ = ["Comparison", "EstimationResult", "compare_optimizers", "estimate",
           "resolve"]
