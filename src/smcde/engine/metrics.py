"""Tracking metrics of a closed-loop run (``metrics.json``).

The key names are a promised interface: rms and max |tracking_error| over the run
and over its second half, ``time_to_accuracy``, ``saturated_fraction``,
``control_total_variation``, ``max_abs_lambda_1`` and ``feasibility``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..model.feasibility import FeasibilityReport, feasibility
from .kernel import ACCUMULATORS
from .simulate import SimulationResult

__all__ = ["Metrics", "compute_metrics", "summarize", "time_to_accuracy"]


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


def _time_from_last_outside(last: np.ndarray, samples: np.ndarray, ts: float) -> np.ndarray:
    """t after the last sample outside mu (0 if none), NaN if that was the final sample."""
    tta = np.where(last < 0, 0.0, (last + 1) * ts)
    return np.where(last >= samples - 1, np.nan, tta)


def time_to_accuracy(t: np.ndarray, error: np.ndarray, mu: float) -> float | None:
    """Earliest t_k after which |error| <= mu at every later sample, or None.

    The same rule as the metrics of a run (from the kernel's last sample outside mu).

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


def summarize(acc: np.ndarray, status: np.ndarray, ts: float, mu: float
              ) -> dict[str, np.ndarray]:
    """Tracking metrics of B runs from the kernel's accumulators, shape (B,) each.

    Parameters
    ----------
    acc : ndarray, shape (B, len(ACCUMULATORS))
    status : ndarray, shape (B,)
        The kernel's return values (non-zero: diverged).
    ts, mu : float
        Sample time and accuracy.

    Returns
    -------
    dict of str to ndarray
        The scalar ``metrics.json`` keys (``time_to_accuracy`` NaN where never
        reached) and ``integral_squared_error`` (sum (y - y_d)^2 Ts), ``diverged``,
        ``diverged_at``, ``success`` (not diverged and max |y - y_d| <= mu over the
        second half).
    """
    f = {name: acc[:, i] for i, name in enumerate(ACCUMULATORS)}
    samples = f["samples"]
    diverged = status != 0
    with np.errstate(invalid="ignore", divide="ignore"):
        out = {
            "rms_tracking_error": np.sqrt(f["sum_sq"] / samples),
            "max_abs_tracking_error": f["max_abs"].copy(),
            "rms_tracking_error_second_half": np.sqrt(f["sum_sq_half"] / f["count_half"]),
            "max_abs_tracking_error_second_half": np.where(f["count_half"] > 0,
                                                           f["max_abs_half"], np.nan),
            "time_to_accuracy": np.where(diverged, np.nan, _time_from_last_outside(
                f["last_outside"], samples, ts)),
            "saturated_fraction": f["saturated"] / samples,
            "control_total_variation": f["total_variation"].copy(),
            "max_abs_lambda_1": f["max_abs_lambda_1"].copy(),
            "integral_squared_error": f["sum_sq"] * ts,
        }
    out["diverged"] = diverged
    out["diverged_at"] = f["diverged_at"].copy()
    out["success"] = ~diverged & (out["max_abs_tracking_error_second_half"] <= mu)
    return out


def compute_metrics(result: SimulationResult) -> Metrics:
    """Metrics of a run, with the feasibility report of its problem.

    Derived from the kernel's accumulators by :func:`summarize`, the same code as
    for batches.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    Metrics
    """
    problem = result.problem
    mu = float(problem.scenario.reference.mu)
    m = summarize(result.accumulators[None, :], np.zeros(1), problem.sample_time, mu)
    tta = float(m["time_to_accuracy"][0])
    return Metrics(
        rms_tracking_error=float(m["rms_tracking_error"][0]),
        max_abs_tracking_error=float(m["max_abs_tracking_error"][0]),
        rms_tracking_error_second_half=float(m["rms_tracking_error_second_half"][0]),
        max_abs_tracking_error_second_half=float(m["max_abs_tracking_error_second_half"][0]),
        mu=mu,
        time_to_accuracy=None if np.isnan(tta) else tta,
        saturated_fraction=float(m["saturated_fraction"][0]),
        control_total_variation=float(m["control_total_variation"][0]),
        max_abs_lambda_1=float(m["max_abs_lambda_1"][0]),
        feasibility=feasibility(problem),
    )
