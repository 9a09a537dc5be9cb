"""Tracking metrics of a closed-loop run (``metrics.json``).

The key names are a promised interface: rms and max |tracking_error| over the run
and over its second half, ``time_to_accuracy``, ``saturated_fraction``,
``control_total_variation``, ``max_abs_lambda_1`` and ``feasibility``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..model.feasibility import FeasibilityReport, feasibility
from .simulate import SimulationResult

__all__ = ["Metrics", "compute_metrics", "time_to_accuracy"]


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run.

    Attributes
    ----------
    rms_tracking_error, max_abs_tracking_error : float
        Over the whole run, of tracking_error = y - y_d.
    rms_tracking_error_second_half, max_abs_tracking_error_second_half : float
        Over t >= t_final / 2.
    mu : float
        Prescribed accuracy of Section 2.
    time_to_accuracy : float or None
        Earliest t after which |tracking_error| <= mu for the rest of the run.
    saturated_fraction : float
        Share of samples with v outside [u_min, u_max].
    control_total_variation : float
        sum |u_{k+1} - u_k|, a chattering index.
    max_abs_lambda_1 : float
        Largest |lambda_1|, the size of the compensation.
    feasibility : FeasibilityReport
    """

    rms_tracking_error: float
    max_abs_tracking_error: float
    rms_tracking_error_second_half: float
    max_abs_tracking_error_second_half: float
    mu: float
    time_to_accuracy: float | None
    saturated_fraction: float
    control_total_variation: float
    max_abs_lambda_1: float
    feasibility: FeasibilityReport

    def to_dict(self) -> dict:
        """JSON-ready mapping with the promised ``metrics.json`` keys."""
        return asdict(self)


def time_to_accuracy(t: np.ndarray, error: np.ndarray, mu: float) -> float | None:
    """Earliest t_k after which |error| <= mu at every later sample, or None.

    Examples
    --------
    >>> time_to_accuracy(np.arange(4.0), np.array([1.0, 0.0, 1.0, 0.0]), 0.5)
    3.0
    """
    outside = np.flatnonzero(np.abs(error) > mu)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def compute_metrics(result: SimulationResult) -> Metrics:
    """Metrics of a run, with the feasibility report of its scenario.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    Metrics
    """
    sc = result.scenario
    err = result.tracking_error
    half = result.t >= result.t[-1] / 2
    lo, hi = sc.plant.u_min, sc.plant.u_max
    return Metrics(
        rms_tracking_error=_rms(err),
        max_abs_tracking_error=float(np.max(np.abs(err))),
        rms_tracking_error_second_half=_rms(err[half]),
        max_abs_tracking_error_second_half=float(np.max(np.abs(err[half]))),
        mu=sc.reference.mu,
        time_to_accuracy=time_to_accuracy(result.t, err, sc.reference.mu),
        saturated_fraction=float(np.mean((result.v > hi) | (result.v < lo))),
        control_total_variation=float(np.sum(np.abs(np.diff(result.u)))),
        max_abs_lambda_1=float(np.max(np.abs(result.lambda_[:, 0]))),
        feasibility=feasibility(sc, b_hat=result.b_hat, params_hat=_params_hat(result)),
    )


def _params_hat(result: SimulationResult) -> dict[str, float]:
    values = dict(result.scenario.controller.params)
    if result.estimation is not None:
        values.update({k: v for k, v in result.estimation.x.items() if k != "b"})
    return values


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))
