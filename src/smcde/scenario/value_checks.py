"""Validation checks that need numbers: parameters substituted, y_d on the run's grid.

Both run inside :func:`smcde.scenario.schema.validate`, after the expressions are
parsed, so a scenario that would hang or blame the wrong part later is refused with
the other problems, naming the key.

* :func:`check_substitutions`: f and d with ``[plant.params]`` (and f with
  ``[controller.params]``, the controller's f-hat) substituted in bounded time
  (:mod:`smcde.scenario.substitution`); a constant that is not a finite float is
  refused (exp(exp(a)) with a = 1e9).
* :func:`check_reference`: y_d and its n derivatives (Assumption 2.1) evaluated with
  NumPy at t = 0 and on at most :data:`MAX_POINTS` samples of the run's grid
  t_k = k Ts; the first order and time where a value is not finite is refused
  (sqrt(t), log(t), 1/t at t = 0), instead of a divergence later blamed on f.
* :func:`check_sensor_scales`: the sensor's noise, quantization step, bias and outlier
  error and the extended Kalman filter's measurement noise are measured against the
  scale of the signal they act on, known before a run: for the channel x_i the largest
  of max |y_d^(i-1)| on the grid (x_i tracks it), |x_i(0)| and ``reference.mu``. A
  value above :data:`PLAUSIBLE_FACTOR` times that scale is refused naming the key: it
  buries the signal (a reading that says nothing of it) and overflows the arithmetic
  (1e300 squared), which the run would report as a divergence blamed on f.
* :func:`scale_findings`: values off their signal's scale by orders of magnitude but
  below the refusal, warned of (:class:`smcde.errors.ScaleWarning`) naming the key, its
  value and the signal's range: a sensor noise std, quantization step or |bias| above
  :data:`WARN_FRACTION` of the measured channel's scale; ``reference.mu`` above 10 x the
  reference's range max |y_d| (when that is not 0; |y - y_d| <= mu then says nothing;
  10 x so that a short run, whose range can be about mu, does not warn);
  an actuator reach |b| max(|u_min|, |u_max|) above :data:`WARN_REACH` times what the
  reference needs, max |y_d^(n)| (the n-th derivative the input must produce).
* :func:`command_scales`: with ``reference.source = "command"`` the same warnings, the
  signals' scales taken from the command: y's is the command's range (the larger of
  max |r| on the run's grid and, when both are stated, max(|command_min|,
  |command_max|)), the filtered reference's derivatives' an estimate from the command's
  span D (max r - min r, the stated range included) and the filter: y_d^(i) ~ w^i D,
  at most the rate limit R (i = 1) and the acceleration limit A (i = 2), w times the
  previous one above (a step of D through the filter's n + 1 poles at -w moves y_d^(i)
  by at most w^i D for i <= n: the derivatives of order < n + 1 of its impulse
  response in units of w, (w t)^n e^(-w t) / n!, stay within 1; checked to n = 12), and
  the sensor's refusals above :data:`PLAUSIBLE_FACTOR` times these scales too.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import sympy as sp

from ..errors import ExpressionError, Finding, ScenarioError
from .compiled import numpy_function
from .expressions import T, evaluate_on_grid
from .rules import MAX_STEPS
from .substitution import substitute

__all__ = ["WARN_FRACTION", "WARN_REACH", "scale_findings", "MAX_POINTS", "MAX_GRID_SECONDS",
           "PLAUSIBLE_FACTOR", "check_substitutions", "check_reference", "check_sensor_scales",
           "reference_scales", "reference_grid", "DIVERGENCE_FACTOR",
           "default_state_limit", "evaluation_time", "command_scales", "CommandScales"]

#: Largest number of grid samples y_d and its derivatives are evaluated on.
MAX_POINTS = 2000
#: Longest predicted evaluation of y_d^(0..n) on the whole grid (seconds), scaled from
#: the time NumPy takes on the MAX_POINTS samples (per-call overhead makes it high).
MAX_GRID_SECONDS = 120.0
#: A sensor error (noise std, quantization step, |bias|, outlier std) or the EKF's
#: measurement noise std may be at most this many times the scale of its signal: a
#: signal-to-noise ratio of -60 dB, far beyond any sensor that still measures.
PLAUSIBLE_FACTOR = 1000.0
#: A sensor error above this fraction of its signal's scale is warned of: a reading
#: whose error is a tenth of what it measures is rarely meant (a unit slip is likelier).
WARN_FRACTION = 0.1
#: An actuator whose reach |b| u exceeds this many times what the reference needs is
#: warned of (six orders of magnitude: a limit in the wrong unit, not a margin).
WARN_REACH = 1e6


def check_substitutions(problems: list[Finding], parsed: Mapping[str, Any],
                        plant_params: Mapping[str, float],
                        controller_params: Mapping[str, float]) -> None:
    """Append a problem for each expression whose parameter substitution is not finite."""
    cases = [("plant.f", plant_params), ("plant.disturbance", plant_params)]
    if controller_params:
        cases.append(("plant.f", {**plant_params, **controller_params}))
    seen: set[str] = set()
    for key, values in cases:
        if key not in parsed or not values or key in seen:
            continue
        try:
            substitute(parsed[key].expr, values, key=key)
        except ScenarioError as exc:
            seen.add(key)
            problems.extend(exc.problems)


def reference_grid(t_final: float, sample_time: float) -> np.ndarray:
    """At most MAX_POINTS times t_k = k Ts in [0, t_final], always with t = 0 and the end."""
    n = int(round(t_final / sample_time))
    k = np.unique(np.round(np.linspace(0, n, min(n + 1, MAX_POINTS))).astype(np.int64))
    return k * float(sample_time)


def evaluation_time(expr: sp.Expr, t: np.ndarray) -> float:
    """Seconds NumPy takes to evaluate ``expr`` on ``t`` (compiled beforehand)."""
    fn = numpy_function(expr, (T,))
    with np.errstate(all="ignore"):
        fn(t)  # warm: the first call may allocate caches
        started = time.perf_counter()
        fn(t)
    return time.perf_counter() - started


def check_reference(problems: list[Finding], derivatives: tuple[sp.Expr, ...],
                    t_final: float | None, sample_time: float | None) -> None:
    """Append a problem if y_d or one of its derivatives is not finite on the grid
    (:func:`reference_findings`, checked once per y_d and grid in a process)."""
    problems.extend(reference_findings(derivatives, t_final, sample_time))


@lru_cache(maxsize=256)
def reference_findings(derivatives: tuple[sp.Expr, ...], t_final: float | None,
                       sample_time: float | None) -> tuple[Finding, ...]:
    """The problems of y_d on the grid: a derivative not finite, or too slow to evaluate.

    Parameters
    ----------
    derivatives : tuple of sympy.Expr
        y_d, y_d', ..., y_d^(n), expressions of t only.
    t_final, sample_time : float or None
        ``[simulation]``; None (already reported invalid) skips the check.
    """
    problems: list[Finding] = []
    if not t_final or not sample_time or not 1 <= t_final / sample_time <= MAX_STEPS:
        return ()  # the grid itself is invalid: reported with simulation.t_final
    t = reference_grid(t_final, sample_time)
    n = len(derivatives) - 1
    samples = int(round(t_final / sample_time)) + 1
    seconds = 0.0
    for i, expr in enumerate(derivatives):
        try:
            values = evaluate_on_grid(expr, t)
            if samples > len(t):  # time the evaluation alone (not the compile) to scale it
                seconds += evaluation_time(expr, t)
        except (ExpressionError, ValueError) as exc:
            problems.append(Finding("reference.y_d", f"its derivative of order {i} cannot be "
                                    f"evaluated on the time grid ({exc})"))
            return tuple(problems)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            what = " (y_d itself)" if i == 0 else ""
            problems.append(Finding(
                "reference.y_d", f"its derivative of order {i}{what} is not finite at "
                f"t = {t[bad[0]]:g} s "
                f"(value {values[bad[0]]}): y_d must be {n} times differentiable with finite "
                f"values on [0, t_final = {t_final:g} s] (Assumption 2.1), checked on "
                f"{len(t)} samples of the grid"))
            return tuple(problems)
    predicted = seconds * samples / len(t)
    if predicted > MAX_GRID_SECONDS:
        problems.append(Finding(
            "reference.y_d", f"evaluating y_d and its {n} derivatives on the "
            f"{samples} samples of the run would take about {predicted:.0f} s (measured "
            f"{1e3 * seconds:.3g} ms on {len(t)} samples), more than {MAX_GRID_SECONDS:g} s: "
            "shorten simulation.t_final, lengthen simulation.sample_time, or simplify y_d"))
    return tuple(problems)


@lru_cache(maxsize=256)
def reference_scales(derivatives: tuple[sp.Expr, ...], t_final: float | None,
                     sample_time: float | None) -> tuple[float, ...] | None:
    """max |y_d^(i)| on the grid of :func:`reference_grid`, i = 0..n (None: the grid or a
    derivative is invalid, reported by :func:`reference_findings`)."""
    if not t_final or not sample_time or not 1 <= t_final / sample_time <= MAX_STEPS:
        return None
    t = reference_grid(t_final, sample_time)
    out = []
    for expr in derivatives:
        try:
            values = evaluate_on_grid(expr, t)
        except (ExpressionError, ValueError):
            return None
        if not np.isfinite(values).all():
            return None
        out.append(float(np.max(np.abs(values))))
    return tuple(out)


@dataclass(frozen=True)
class CommandScales:
    """The signals' scales of a command scenario (:func:`command_scales`).

    ``scales`` is max |y_d^(i)| (i = 0..n) as :func:`reference_scales` gives it for an
    expression, here y's range and the filter's derivatives' estimates; ``sources``
    (n + 1 strings) says where each comes from, for the warnings' text.
    """

    scales: tuple[float, ...]
    sources: tuple[str, ...]


def command_scales(command: sp.Expr, t_final: float | None, sample_time: float | None,
                   order: int | None, bandwidth: float | None, *, rate_limit=None,
                   accel_limit=None, low=None, high=None) -> CommandScales | None:
    """The signals' scales of a ``reference.source = "command"`` scenario (module
    docstring): y's from the command's range, its derivatives' from the span and the
    filter. None when the command cannot be evaluated on the grid (refused elsewhere).

    Parameters
    ----------
    command : sympy.Expr
        r(t), ``reference.command``.
    t_final, sample_time : float or None
        The run's grid.
    order : int or None
        n (the scales are y_d^(0..n)).
    bandwidth : float or None
        ``reference.filter_bandwidth`` w, rad/s.
    rate_limit, accel_limit : float or None
        ``reference.rate_limit`` R and ``reference.accel_limit`` A.
    low, high : float or None
        ``reference.command_min`` and ``command_max``: used when both are stated.

    Examples
    --------
    >>> import sympy as sp
    >>> t = sp.Symbol("t", real=True)
    >>> c = command_scales(0.5 * sp.sin(t), 10.0, 0.01, 2, 20.0)
    >>> [round(v, 2) for v in c.scales]   # max |r|, w D and w^2 D (D = 1, w = 20)
    [0.5, 20.0, 400.0]
    >>> command_scales(0.5 * sp.sin(t), 10.0, 0.01, 2, 20.0, rate_limit=2.0, low=-2.0,
    ...                high=1.0).scales
    (2.0, 2.0, 40.0)
    """
    if not order or not bandwidth:
        return None
    grid = _command_extent(command, t_final, sample_time)
    if grid is None:
        return None
    r_min, r_max = grid
    reach, span = max(abs(r_min), abs(r_max)), r_max - r_min
    source = f"max |r| = {reach:.4g} on the run's grid"
    if low is not None and high is not None:
        if max(abs(low), abs(high)) > reach:
            reach = max(abs(low), abs(high))
            source = (f"max(|reference.command_min|, |reference.command_max|) = {reach:.4g}, "
                      "the stated range of the command")
        span = max(span, high - low)
    scales, sources = [reach], [source]
    for i in range(1, order + 1):
        value = bandwidth * (span if i == 1 else scales[-1])
        limit, key = ((rate_limit, "rate_limit") if i == 1 else
                      (accel_limit, "accel_limit") if i == 2 else (None, ""))
        if limit is not None and limit < value:
            value, why = float(limit), f"reference.{key}"
        elif i == 1:
            why = (f"w D: the command's span D = {span:.4g} through the reference filter "
                   f"at w = {bandwidth:g} rad/s")
        else:
            why = f"w x the estimate of y_d^({i - 1}), w = {bandwidth:g} rad/s"
        scales.append(float(value))
        sources.append(f"max |{_signal(i + 1)}| ~ {value:.4g} ({why})")
    return CommandScales(tuple(scales), tuple(sources))


@lru_cache(maxsize=256)
def _command_extent(command: sp.Expr, t_final: float | None, sample_time: float | None
                    ) -> tuple[float, float] | None:
    """(min r, max r) on the grid of :func:`reference_grid` (None: not finite there)."""
    if not t_final or not sample_time or not 1 <= t_final / sample_time <= MAX_STEPS:
        return None
    try:
        values = evaluate_on_grid(command, reference_grid(t_final, sample_time))
    except (ExpressionError, ValueError):
        return None
    if not np.isfinite(values).all():
        return None
    return float(np.min(values)), float(np.max(values))


#: the default ``simulation.state_limit`` is this many times the signals' scale
DIVERGENCE_FACTOR = 1e6


def default_state_limit(scales: tuple[float, ...] | None, order: int | None,
                        mu: float | None) -> float:
    """The default ``simulation.state_limit``: |x_i| beyond it ends a run as diverged
    and, in the exported controllers, makes a reading a fault.

    :data:`DIVERGENCE_FACTOR` times the signals' scale, the largest of ``reference.mu``
    and max |y_d^(i-1)| on the run's grid over the states i = 1..n (``scales`` may hold
    fewer: a command's, max |r|): a plant in micrometres gets a limit in micrometres, one
    in pascals one in pascals. ``plant.x0`` is left out, so a start far off the
    reference's scale is still reported as one. 1e6 when the reference's scale is
    unknown (an invalid grid, reported elsewhere).

    >>> default_state_limit((1.0, 2.0, 4.0), 2, 0.05)
    2000000.0
    >>> default_state_limit((1e-3, 2e-3, 4e-3), 2, 1e-5)
    2000.0
    >>> default_state_limit(None, None, None)
    1000000.0
    """
    if scales is None or not order or not mu or not scales:
        return DIVERGENCE_FACTOR
    return DIVERGENCE_FACTOR * float(max(mu, *scales[:order]))


def _signal(i: int) -> str:
    return "y_d" if i == 1 else f"y_d^({i - 1})"


def check_sensor_scales(problems: list[Finding], sensor: Mapping[str, Any],
                        controller: Mapping[str, Any], scales: tuple[float, ...] | None,
                        x0: tuple[float, ...] | None, mu: float | None, *,
                        sources: tuple[str, ...] | None = None) -> None:
    """Append a problem for each sensor or observer value above :data:`PLAUSIBLE_FACTOR`
    times the scale of its signal (see the module docstring).

    Parameters
    ----------
    sensor : mapping
        The checked ``[sensor]`` values (``measured``: 1-based channels).
    controller : mapping
        The checked ``[controller]`` values (``observer_measurement_noise``).
    scales : tuple of float or None
        :func:`reference_scales` (None: nothing is checked).
    x0 : tuple of float or None
        ``plant.x0``.
    mu : float or None
        ``reference.mu``.
    sources : tuple of str, optional
        Where each scale comes from, for the text (:attr:`CommandScales.sources` for a
        command); default max |y_d^(i)| on the run's grid.
    """
    measured = sensor.get("measured")
    if scales is None or not measured or x0 is None or len(x0) < max(measured) or \
            not mu or len(scales) < max(measured):
        return
    scale = {i: max(scales[i - 1], abs(x0[i - 1]), mu) for i in measured}
    if sources is None:
        sources = tuple(f"max |{_signal(i + 1)}| on the run's grid" for i in range(len(scales)))

    def refuse(key: str, value: Any, i: int) -> None:
        problems.append(Finding(key, f"= {value!r} is invalid: expected at most "
                                     f"{PLAUSIBLE_FACTOR:g} x the scale of the measured "
                                     f"x_{i}, i.e. <= {PLAUSIBLE_FACTOR * scale[i]:.4g} (its "
                                     f"scale {scale[i]:.4g} is the largest of "
                                     f"{sources[i - 1]}, |x0_{i}| and reference.mu); a "
                                     "larger value buries the signal"))

    for key, absolute in (("noise_std", False), ("quantization", False), ("bias", True)):
        values = sensor.get(key)
        if values is None:
            continue
        for i, value in zip(measured, values):
            if (abs(value) if absolute else value) > PLAUSIBLE_FACTOR * scale[i]:
                shown = values[0] if len(set(values)) == 1 else list(values)
                refuse(f"sensor.{key}", shown, i)
                break
    widest = max(measured, key=lambda i: scale[i])  # one value for every channel
    for key, section in (("sensor.outlier_std", sensor),
                         ("controller.observer_measurement_noise", controller)):
        value = section.get(key.split(".")[1])
        if isinstance(value, (int, float)) and value > PLAUSIBLE_FACTOR * scale[widest]:
            refuse(key, value, widest)


def scale_findings(sensor: Mapping[str, Any], scales: tuple[float, ...] | None,
                   x0: tuple[float, ...] | None, mu: float | None, b: Any,
                   u_min: float | None, u_max: float | None, *,
                   sources: tuple[str, ...] | None = None) -> list[Finding]:
    """The values to warn of (module docstring): each a :class:`Finding` naming the key,
    its value and the signal's range, below the refusals of :func:`check_sensor_scales`.

    Parameters
    ----------
    sensor : mapping
        The checked ``[sensor]`` values (``present``, ``measured`` 1-based).
    scales : tuple of float or None
        :func:`reference_scales`, max |y_d^(i)| for i = 0..n (None: nothing is checked).
    x0, mu : as for :func:`check_sensor_scales`.
    b : float or other
        ``plant.b`` (a number is checked, an expression is not).
    u_min, u_max : float or None
        The actuator's limits.
    sources : tuple of str, optional
        Where each scale comes from, for the text (:attr:`CommandScales.sources` for a
        command); default max |y_d^(i)| on the run's grid.

    Examples
    --------
    >>> [f.key for f in scale_findings({}, (1e-3, 2e-3, 4e-3), (0.0, 0.0), 0.05, 20.0,
    ...                                -3.0, 3.0)]
    ['reference.mu']
    """
    out: list[Finding] = []
    if scales is None or x0 is None or not mu or len(x0) + 1 != len(scales):
        return out
    if sources is None:
        sources = tuple(f"max |{_signal(i + 1)}| = {scales[i]:.4g} on the run's grid"
                        for i in range(len(scales)))
    measured = sensor.get("measured") or ()
    if sensor.get("present") and measured and max(measured) <= len(x0):
        for key, absolute in (("noise_std", False), ("quantization", False), ("bias", True)):
            values = sensor.get(key)
            if values is None:
                continue
            for i, value in zip(measured, values):
                scale = max(scales[i - 1], abs(x0[i - 1]), mu)
                size = abs(value) if absolute else value
                if WARN_FRACTION * scale < size <= PLAUSIBLE_FACTOR * scale:
                    out.append(Finding(f"sensor.{key}", (
                        f"= {value!r} is {size / scale:.3g} x the scale of the measured x_{i} "
                        f"({scale:.4g}: the largest of {sources[i - 1]}, |x0_{i}| and "
                        f"reference.mu), more than {WARN_FRACTION:g} x: check its unit")))
                    break
    reach_y = max(scales[0], abs(x0[0]))
    if reach_y > 0 and mu > 10.0 * reach_y:  # off by an order of magnitude, not a short run
        out.append(Finding("reference.mu", (
            f"= {mu!r} is more than 10 x the reference's range {reach_y:.4g} (the larger of "
            f"{sources[0]} and |x0_1|): |y - y_d| <= mu then asks nothing; check its unit")))
    need = scales[-1]
    if isinstance(b, (int, float)) and not isinstance(b, bool) and need > 0 and \
            u_max is not None:
        reach = abs(float(b)) * max(abs(u_max), abs(u_min if u_min is not None else -u_max))
        if reach > WARN_REACH * need:
            key = "plant.u_max" if u_min is None or abs(u_max) >= abs(u_min) else "plant.u_min"
            value = u_max if key == "plant.u_max" else u_min
            out.append(Finding(key, (
                f"= {value!r} gives |b| |u| up to {reach:.4g}, {reach / need:.3g} x what the "
                f"reference needs ({sources[-1]}), more than {WARN_REACH:g} x: check the "
                "units of plant.u_max, plant.u_min and plant.b")))
    return out
