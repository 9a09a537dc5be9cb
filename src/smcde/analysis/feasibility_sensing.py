"""What the feasibility report can say when the controller does not see the exact state.

The conditions of :mod:`smcde.analysis.feasibility` are those of Theorem 3.1: the law acts
on the exact state. With a ``[sensor]`` it acts on x_hat; the sliding variable it
drives into the band is s_hat = s + sum c_i (x_hat_i - x_i), so the true s (and so the
error) is bounded by the band plus the size of that sum.

That size is known from the sensor alone when x_hat is a linear function of the last
measurements (an observer whose declaration says ``linear``,
:mod:`smcde.control.observers.registry`): ``none`` (x_hat = the measurement) and the
finite differences (x_hat_i = the r-th backward difference of the nearest lower measured
channel, over Ts^r, :mod:`smcde.control.observers.finite_difference`), without outliers
(their error is not bounded). Then sum c_i (x_hat_i - x_i) =
sum over channels and lags of coef_k eps_{k}, with eps the
measurement error of a channel at lag k, and::

    |sum c_i (x_hat_i - x_i)| <= sum_c [ (q_c / 2) ||coef_c||_1 + |bias_c sum_k coef_c,k| ]
                         + 3 sqrt( sum_c sigma_c^2 ||coef_c||_2^2 )

(rounding to q is an error of at most q / 2; the bias passes through the lag-0 terms
only; Gaussian noise is counted at three standard deviations, so that part holds for
99.7 % of the samples, not always). The finite differences' own truncation error and any
sensor delay are not counted: a delay is reported as not predicted. For the
model-based observers (Levant's differentiator, the high-gain observer, the extended
Kalman filter) the report says
that it does not bound their estimation error: a run's ``metrics.json`` (``sensing``)
measures it.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.observers.registry import DECLARATIONS
from ..model.problem import Problem
from ..scenario.codes import Observer

__all__ = ["sensing_fields", "LINEAR_OBSERVERS"]

#: observers whose x_hat is a linear function of the last measurements (their
#: declarations' ``linear``)
LINEAR_OBSERVERS = tuple(d.code for d in DECLARATIONS if d.linear)


def _coefficients(c: tuple[float, ...], measured: tuple[int, ...], ts: float
                  ) -> list[np.ndarray]:
    """Per measured channel, the weights of its last n measurements in sum c_i x_hat_i."""
    n = len(c)
    out = [np.zeros(n + 1) for _ in measured]
    channel = -1
    for i in range(n):  # 0-based state, as the finite differences' step
        if channel + 1 < len(measured) and measured[channel + 1] - 1 == i:
            channel += 1
        r = i - (measured[channel] - 1)
        for k in range(r + 1):
            out[channel][k] += c[i] * (-1) ** k * math.comb(r, k) / ts ** r
    return out


def sensing_fields(problem: Problem, l1: float, band: float) -> dict:
    """The report's sensing fields (see the module docstring).

    Parameters
    ----------
    l1 : float
        ||1/c(p)||_1 of the error filter: |e| <= l1 |s|.
    band : float
        The quasi-sliding band of s (exact states).

    Returns
    -------
    dict
        ``sensing_exact`` (the law sees the exact state), ``sensing_observer``,
        ``measurement_noise`` (sqrt(sigma^2 + q^2 / 12) per channel),
        ``sensing_s_error`` (the bound on |sum c_i (x_hat_i - x_i)|, None when not predicted),
        ``sensing_s_error_bounded`` (it holds always: no Gaussian part),
        ``sensed_band_error_bound`` (l1 (band + sensing_s_error), or None).
    """
    sensor, kind = problem.scenario.sensor, problem.observer.kind
    code = problem.observer.code
    n = problem.order
    exact = sensor.exact and sensor.measured == tuple(range(1, n + 1)) \
        and code == Observer.NONE
    sigma = np.sqrt(np.square(sensor.noise_std) + np.square(sensor.quantization) / 12.0)
    out = {"sensing_exact": bool(exact), "sensing_observer": kind,
           "measurement_noise": tuple(float(v) for v in sigma), "sensing_s_error": None,
           "sensing_s_error_bounded": False, "sensed_band_error_bound": None}
    if exact:
        out.update(sensing_s_error=0.0, sensing_s_error_bounded=True,
                   sensed_band_error_bound=float(l1 * band))
        return out
    if code not in LINEAR_OBSERVERS or sensor.delay or sensor.outlier_probability:
        return out  # (an outlier's error is unbounded: not predicted, as a delay)
    coefs = _coefficients(tuple(problem.scenario.controller.c), sensor.measured,
                          problem.sample_time)
    worst = sum(q / 2 * float(np.sum(np.abs(w))) + abs(bias * float(np.sum(w)))
                for q, bias, w in zip(sensor.quantization, sensor.bias, coefs))
    gauss = 3.0 * math.sqrt(sum((s * float(np.linalg.norm(w))) ** 2
                                for s, w in zip(sensor.noise_std, coefs)))
    error = worst + gauss
    out.update(sensing_s_error=float(error), sensing_s_error_bounded=not any(sensor.noise_std),
               sensed_band_error_bound=float(l1 * (band + error)))
    return out
