"""The metrics of B runs from the kernel's accumulators, the code single runs, batches
and Monte Carlo share.

Settling rule (one rule for single runs, batches and Monte Carlo, :func:`settling`):
with k* the first sample after the last sample where |y - y_d| > mu (k* = 0 if
there is none), the run has *settled* when the rest of the run, t_final - t_k*,
is at least its last quarter, i.e. 4 k* <= 3 (N - 1) for N samples; then
``time_to_accuracy`` = t_k*. Otherwise ``time_to_accuracy`` is None (NaN in
batches) and ``settled`` is false: a run that comes within mu only near its end
(e.g. a crossing just before t_final) has not shown that it stays there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .kernel import ACCUMULATORS

__all__ = ["settling", "summarize", "time_to_accuracy"]


def settling(last_outside: ArrayLike, samples: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The settling rule: first sample index within mu for good, and whether it counts.

    Parameters
    ----------
    last_outside : array_like of int
        Index of the last sample with |y - y_d| > mu, -1 if none (the kernel's
        ``last_outside`` accumulator).
    samples : array_like of int
        N, samples in the run (t_final = (N - 1) Ts).

    Returns
    -------
    first : ndarray of int
        k* = last_outside + 1.
    settled : ndarray of bool
        4 k* <= 3 (N - 1): within mu for at least the last quarter of the run
        (integer arithmetic, so single runs and batches agree exactly).

    Examples
    --------
    >>> settling([-1, 74, 75, 95], 101)
    (array([ 0, 75, 76, 96]), array([ True,  True, False, False]))
    """
    last = np.asarray(last_outside, dtype=np.int64)
    count = np.asarray(samples, dtype=np.int64)
    first = last + 1
    return first, 4 * first <= 3 * (count - 1)


def time_to_accuracy(t: np.ndarray, error: np.ndarray, mu: float) -> float | None:
    """Earliest t_k after which |error| <= mu for the rest of the run, or None.

    The rule of :func:`settling`, on a uniform grid t: reported only when the rest
    of the run from t_k is at least its last quarter; the metrics of single runs
    and batches use the same rule (from the kernel's last sample outside mu).

    Examples
    --------
    >>> time_to_accuracy(np.arange(5.0), np.array([1.0, 0.0, 0.0, 0.0, 0.0]), 0.5)
    1.0
    >>> time_to_accuracy(np.arange(5.0), np.array([1.0, 0.0, 1.0, 1.0, 0.0]), 0.5) is None
    True
    """
    outside = np.flatnonzero(np.abs(np.asarray(error)) > mu)
    last = int(outside[-1]) if outside.size else -1
    first, settled = settling(last, len(t))
    return float(t[int(first)]) if bool(settled) else None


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
        The scalar ``metrics.json`` keys (``time_to_accuracy`` NaN where not
        ``settled``, see :func:`settling`; diverged runs have not settled) and
        ``integral_squared_error`` (sum (y - y_d)^2 Ts), ``diverged``, ``diverged_at``,
        ``success`` (not diverged and max |y - y_d| <= mu over the second half).
    """
    f = {name: acc[:, i] for i, name in enumerate(ACCUMULATORS)}
    samples = f["samples"]
    diverged = status != 0
    first, settled = settling(f["last_outside"], samples)
    settled &= ~diverged
    with np.errstate(invalid="ignore", divide="ignore"):
        out = {
            "rms_tracking_error": np.sqrt(f["sum_sq"] / samples),
            "max_abs_tracking_error": f["max_abs"].copy(),
            "rms_tracking_error_second_half": np.sqrt(f["sum_sq_half"] / f["count_half"]),
            "max_abs_tracking_error_second_half": np.where(f["count_half"] > 0,
                                                           f["max_abs_half"], np.nan),
            "time_to_accuracy": np.where(settled, first * ts, np.nan),
            "saturated_fraction": f["saturated"] / samples,
            "control_total_variation": f["total_variation"].copy(),
            "max_abs_lambda_1": f["max_abs_lambda_1"].copy(),
            "integral_squared_error": f["sum_sq"] * ts,
        }
    out["settled"] = settled
    out["diverged"] = diverged
    out["diverged_at"] = f["diverged_at"].copy()
    out["success"] = ~diverged & (out["max_abs_tracking_error_second_half"] <= mu)
    return out
