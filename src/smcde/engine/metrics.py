"""Tracking metrics of a closed-loop run (``metrics.json``).

The key names are a promised interface: rms and max |tracking_error| over the run
and over its second half, ``time_to_accuracy``, ``settled``, ``saturated_fraction``,
``control_total_variation``, ``max_abs_lambda_1`` and ``feasibility``.

The metrics come from the kernel's accumulators through
:func:`smcde.engine.summary.summarize` (the settling rule is there), the same code as
for batches.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..analysis.feasibility import FeasibilityReport, feasibility_report
from ..control.observers.registry import declaration
from ..runtime.arguments import instance
from .simulate import SimulationResult
from .step_response import step_metrics
from .summary import summarize

__all__ = ["Metrics", "compute_metrics"]


@dataclass(frozen=True, repr=False)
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
        Earliest t after which |tracking_error| <= mu for the rest of the run, when
        that rest is at least the last quarter of the run; None otherwise.
    settled : bool
        ``time_to_accuracy`` is reported: within mu from t_k* on, t_final - t_k* >=
        t_final / 4 (see the module docstring).
    saturated_fraction : float
        Share of samples with v outside [u_min, u_max].
    control_total_variation : float
        sum |u_{k+1} - u_k|, a chattering index.
    max_abs_lambda_1 : float
        Largest |lambda_1|, the size of the compensation.
    feasibility : FeasibilityReport
    step_response : dict or None
        When y_d is constant from some time on: ``start``, ``target``, ``overshoot``
        (%), ``rise_time`` (10-90 %) and ``settling_time`` (to mu), seconds
        (:mod:`smcde.engine.step_response`); None otherwise.
    sensing : dict or None
        With ``[sensor]``: ``measured`` (1-based states), ``observer`` and its
        ``observer_source``, and the estimate's error x_hat - x per state:
        ``max_abs_estimation_error_second_half`` and ``rms_estimation_error`` (lists of
        n); None without one (the states are measured exactly).
    """

    rms_tracking_error: float
    max_abs_tracking_error: float
    rms_tracking_error_second_half: float
    max_abs_tracking_error_second_half: float
    mu: float
    time_to_accuracy: float | None
    settled: bool
    saturated_fraction: float
    control_total_variation: float
    max_abs_lambda_1: float
    feasibility: FeasibilityReport
    step_response: dict | None = None
    sensing: dict | None = None

    def to_dict(self) -> dict:
        """JSON-ready mapping with the promised ``metrics.json`` keys
        (``step_response`` only when the reference has a step, ``sensing`` only with a
        sensor)."""
        out = asdict(self)
        for key in ("step_response", "sensing"):
            if out[key] is None:
                del out[key]
        return out

    def __repr__(self) -> str:
        tta = "never" if self.time_to_accuracy is None else f"{self.time_to_accuracy:.4g} s"
        step = "" if self.step_response is None else (
            f", overshoot {self.step_response['overshoot']:.3g} %")
        return (f"Metrics(rms |y - y_d| {self.rms_tracking_error:.4g}, max "
                f"{self.max_abs_tracking_error:.4g}, max in the 2nd half "
                f"{self.max_abs_tracking_error_second_half:.4g}, time to mu = {self.mu:g}: "
                f"{tta}, saturated {100 * self.saturated_fraction:.1f} %{step}, "
                f"{self.feasibility.classification})")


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
    instance("result", result, SimulationResult, what="a SimulationResult (smcde.simulate)")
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
        settled=bool(m["settled"][0]),
        saturated_fraction=float(m["saturated_fraction"][0]),
        control_total_variation=float(m["control_total_variation"][0]),
        max_abs_lambda_1=float(m["max_abs_lambda_1"][0]),
        feasibility=feasibility_report(problem),
        step_response=step_metrics(result.t, result.y, result.y_d, mu),
        sensing=_sensing(result),
    )


def _kalman_settings(problem) -> dict:
    """The Kalman filter's disturbance order and d_hat setting, and the boundary layer
    with its source (widened for the noise when the scenario left it out)."""
    obs, c = problem.observer, problem.scenario.controller
    out = {"boundary_layer": float(c.boundary_layer),
           "boundary_layer_source": obs.gain_sources.get(
               "boundary_layer", "default: 0.05" if c.boundary_layer_default
               else "controller.boundary_layer")}
    if declaration(obs.code).estimates_disturbance:
        out.update(observer_disturbance_order=obs.disturbance_order,
                   disturbance_feedforward=obs.feedforward)
    return out


def _sensing(result: SimulationResult) -> dict | None:
    """The sensor, the observer and the estimate's error of a run with ``[sensor]``."""
    if result.x_hat is None:
        return None
    error = result.x_hat - result.x
    half = result.t >= result.t[-1] / 2
    return {"measured": list(result.scenario.sensor.measured),
            "observer": result.problem.observer.kind,
            "observer_source": result.problem.observer.source,
            **_kalman_settings(result.problem),
            "max_abs_estimation_error_second_half": np.max(np.abs(error[half]), axis=0).tolist(),
            "rms_estimation_error": np.sqrt(np.mean(error ** 2, axis=0)).tolist()}
