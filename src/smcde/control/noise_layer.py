"""The boundary layer a noisy sensor needs: phi from the Kalman filter's own covariance.

With ``switching = "sat"`` or ``"tanh"`` the law's slope in s is eta / phi + k (Eq. 14),
so the noise of the estimated s reaches u multiplied by eta / phi. When a scenario
leaves ``controller.boundary_layer`` out, has a ``[sensor]`` and runs the extended
Kalman filter, the layer is widened so that the estimate's noise stays inside it::

    phi = max(phi_min, 5 sigma_s),   sigma_s^2 = c^T P[:n, :n] c,
    phi_min = min(0.05, c_1 mu)

P the stationary posterior covariance of the filter (the discrete algebraic Riccati
equation of its F = I + Ts J + Ts^2 J^2 / 2, measured rows, Q and R), the largest over 16
points of the reference (J at x = y_d^(0..n-1)(t_j)), and c the surface of Eq. 2. A
wider layer costs tracking unless the disturbance is cancelled otherwise: the Kalman
filter's d_hat in the law (``controller.disturbance_feedforward``) does that. The factor
5 is measured, not derived: on ``benchmarks/sensing``'s arm (a 2048-count encoder, 5 mrad
noise) factor 3 gave TV(u) 9.4x that of the true states, 5 gives 6.3x, at about 3x the
true-state error with d_hat in the law (Slotine & Li 1991, Applied Nonlinear Control,
Section 7.3: the layer's thickness is chosen against the noise and the unmodelled
dynamics). The floor phi_min follows the surface's scale: inside the layer |s| <= phi
the error settles to |e| <= phi / c_1 (s = c_1 e + ... + e^(n-1), c_n = 1, has DC gain
c_1 from e to s), so a layer wider than c_1 mu (``reference.mu``, the accuracy
|y - y_d| <= mu of Section 2) gives up the accuracy the scenario asks for before any noise
is considered; 0.05, the layer without a sensor, caps it, so a plant on the scale of
the paper's motor (c_1 mu = 10 x 0.01 = 0.1) keeps 0.05 and an exact sensor leaves phi
as it was, while a plant in metres (a maglev, c_1 = 200 /s, mu = 1e-5 m) gets a floor in
its own units, 2e-3 m/s rather than 0.05 m/s. Other observers keep 0.05: their noise is
not modelled.
When the rule sets the layer (even where max() keeps 0.05),
``controller.disturbance_feedforward`` defaults to true: the two were measured
together; with a layer the scenario gives, d_hat in the law measured worse on two of
the three benchmark plants, so it then defaults to false.

It lives in :mod:`smcde.control`, not in :mod:`smcde.analysis`: the widened layer is a
default of the controller (``controller.boundary_layer`` left out), so the resolution
of the problem (:mod:`smcde.model.problem`) and of the observer's settings
(:mod:`smcde.control.sensing`) need it; a module above the resolver could not supply it.
It asks only the controller's f-hat, gains and Ts and the sensor's noise.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import sympy as sp

from ..scenario.codes import Law, Observer, Switching
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, state_gradient, state_symbols
from .observers.registry import declaration

__all__ = ["DEFAULT_LAYER", "LAYER_FACTOR", "layer_floor", "stationary_s_std", "noise_layer",
           "layer_widens", "pinned_settings"]

#: the boundary layer without a sensor (``controller.boundary_layer``'s default)
DEFAULT_LAYER = 0.05
#: phi = LAYER_FACTOR sigma_s (measured, see the module docstring)
LAYER_FACTOR = 5.0
#: reference points at which the filter is linearised
POINTS = 16


def layer_widens(scenario, observer: Observer | str) -> bool:
    """Whether the rule applies: ``controller.boundary_layer`` left out, law ``smc`` with
    ``sat`` or ``tanh``, a sensor with noise or quantisation, and an observer that
    estimates the disturbance (the Kalman filter; its declaration says so)."""
    c = scenario.controller
    return (declaration(observer).estimates_disturbance and c.boundary_layer_default
            and Law.of(c.law) == Law.SMC
            and Switching.of(c.switching) in (Switching.SAT, Switching.TANH)
            and scenario.sensor.present and not scenario.sensor.exact)


def _transition(jac_row: np.ndarray, n: int, order: int, ts: float) -> np.ndarray:
    big = n + order
    j = np.zeros((big, big))
    for i in range(n - 1):
        j[i, i + 1] = 1.0
    j[n - 1, :n] = jac_row
    j[n - 1, n] = 1.0
    if order == 2:
        j[n, n + 1] = 1.0
    return np.eye(big) + ts * j + 0.5 * ts * ts * (j @ j)


def stationary_s_std(f_hat: sp.Expr, c, measured, order: int, ts: float, q: float,
                     r: np.ndarray, yd: np.ndarray, t: np.ndarray) -> float | None:
    """max over reference points of sqrt(c^T P c), P the filter's stationary posterior.

    Parameters
    ----------
    f_hat : sympy expression
        f with the controller's parameters (in x1..xn and t).
    c : sequence of float
        The surface coefficients (Eq. 2).
    measured : sequence of int
        1-based measured states.
    order : int
        The filter's disturbance order r.
    ts, q : float
        The sample time and the last state's variance per sample (``obs_q``).
    r : ndarray, shape (m,)
        The measurement variances.
    yd, t : ndarray
        y_d^(0..n) on the sample grid and the sample times.

    Returns
    -------
    float or None
        None when the Riccati equation has no stabilising solution at some point.
    """
    n = len(c)
    states = state_symbols(n)
    grads = tuple(state_gradient(f_hat, s) for s in states)
    fn = numpy_function(tuple(sp.sympify(g) for g in grads), (*states, T))
    big = n + order
    h = np.zeros((len(measured), big))
    for row, i in enumerate(measured):
        h[row, i - 1] = 1.0
    qm = np.zeros((big, big))
    qm[-1, -1] = q
    qm += 1e-300 * np.eye(big)
    cv = np.zeros(big)
    cv[:n] = c
    worst = 0.0
    for k in np.unique(np.linspace(0, len(t) - 1, POINTS).astype(int)):
        with np.errstate(all="ignore"):
            row = np.array([float(np.broadcast_to(v, ())) for v in
                            fn(*yd[k, :n], t[k])], dtype=float)
        if not np.all(np.isfinite(row)):
            return None
        f = _transition(row, n, order, ts)
        try:
            prior = scipy.linalg.solve_discrete_are(f.T, h.T, qm, np.diag(r))
        except (np.linalg.LinAlgError, ValueError):
            return None
        gain = prior @ h.T @ np.linalg.inv(h @ prior @ h.T + np.diag(r))
        post = prior - gain @ h @ prior
        value = float(cv @ post @ cv)
        if not np.isfinite(value):
            return None
        worst = max(worst, np.sqrt(max(value, 0.0)))
    return worst


def layer_floor(c, mu: float) -> float:
    """The least widened layer, phi_min = min(0.05, c_1 mu) (module docstring).

    Parameters
    ----------
    c : sequence of float
        The surface coefficients (Eq. 2), c_1 first.
    mu : float
        ``reference.mu``, the accuracy |y - y_d| <= mu (Section 2).

    Examples
    --------
    >>> layer_floor([10.0, 1.0], 0.01)   # the paper's motor: 0.05 as before
    0.05
    >>> round(layer_floor([200.0, 1.0], 1e-5), 12)   # a maglev in metres
    0.002
    """
    return min(DEFAULT_LAYER, float(c[0]) * float(mu))


def noise_layer(sigma_s: float | None, floor: float = DEFAULT_LAYER) -> tuple[float, str]:
    """The widened layer and its rule, from :func:`stationary_s_std` and
    :func:`layer_floor` (``floor``, 0.05 unless given)."""
    if sigma_s is None:
        if floor == DEFAULT_LAYER:
            return DEFAULT_LAYER, ("default: 0.05 (the Kalman filter's stationary covariance "
                                   "has no solution here, so the layer is not widened)")
        return floor, (f"default: min(0.05, c_1 mu) = {floor:.4g} (the Kalman filter's "
                       "stationary covariance has no solution here, so the layer is not "
                       "widened)")
    phi = max(floor, LAYER_FACTOR * sigma_s)
    least = "0.05" if floor == DEFAULT_LAYER else f"min(0.05, c_1 mu) = {floor:.4g}"
    return phi, (f"default with a noisy sensor: max({least}, 5 sigma_s), sigma_s = "
                 f"{sigma_s:.4g} the Kalman filter's stationary std of s")


def pinned_settings(problem, tuned=()) -> dict:
    """The ``controller.*`` values a study writes into a scenario whose gains it changed,
    so that the scenario runs as its candidates did: a layer this rule widened for the
    nominal sensor (from the Kalman filter's Q and R, which may be among the changed
    gains ``tuned``), and the d_hat setting and disturbance order that came with it."""
    c = problem.scenario.controller
    if problem.observer.gain_sources.get("boundary_layer", "default: 0.05") == "default: 0.05":
        return {}  # the rule did not apply (it depends on the sensor and law, not on Q)
    out = {"controller.disturbance_feedforward": bool(c.disturbance_feedforward),
           "controller.observer_disturbance_order": int(c.observer_disturbance_order)}
    if "boundary_layer" not in tuned:
        out["controller.boundary_layer"] = float(c.boundary_layer)
    return out
