"""The implicit (one-step-ahead) discretisation of the switching term.

With ``controller.discretization = "implicit"`` the controller sample does not
evaluate the set-valued law at s_k; it picks the target sigma~_{k+1} of the sliding
variable that solves the backward-Euler inclusion of the law and the control v_k that
brings the controller's one-step prediction of s there (docs/implicit-law.md, whose
section numbers are cited here)::

    E_i     = x_i - y_d^(i-1) - (A^(i-1))[0, :] lambda                 i = 1..n
    s_k     = sum_i c_i E_i,   p_k = sum_j P_j E_j                       (Eq. 2; (2))
    R_k     = y_d^(n) + (A^n)[0, :] lambda - f_hat(x_k, t_k)
    sigma_k = s_k - xi_k,      xi~ = xi_k / (1 + Ts kappa)   (chen-ge-ren; else 0)
    v_k     = (R_k + (sigma~_{k+1} + xi~ - p_k) / g) / b_hat                  (3)

P_j = sum_{i<=j} c_i Ts^(j-i) / (j-i)! and g = sum_i c_i Ts^(n-i+1) / (n-i+1)! are the
exact one-step prediction of s along the chain of integrators the error obeys
(:func:`prediction_tables`, once per variant). The target:

- sign law (Eq. 14): zeta = proj_[-1,1](sigma_k / (g eta)), sigma~ = (sigma_k - g eta
  zeta) / (1 + g k), exactly 0 when |sigma_k| <= g eta (Acary & Brogliato 2010; (4));
- boundary layer ``sat``: the closed form of section 3;
- super-twisting (Brogliato, Polyakov & Efimov 2020): with a = sigma_k + g w_k,
  sigma~ = 0 and zeta = a / (g Ts k2) when |a| <= g Ts k2, else zeta = sign(a) and
  |sigma~|^(1/2) the positive root of (1 + g k) r^2 + g k1 r = |a| - g Ts k2 ((5), (6));
  w_{k+1} = w_k - Ts k2 zeta; ``clamping`` re-solves with k2 = 0 when the integral step
  would push v further beyond a limit (section 4).

The inclusion is solved for v, before the saturation u = sat(v) (section 5): with the
auxiliary system of Eq. 11 and b_hat = b the deficit goes into lambda, not into s.

With ``controller.disturbance_estimate = "one-sample"`` (section 6) the controller keeps
the model's prediction s^_k of s_k, made at the previous sample from the applied u,
and the estimate d_k of the lumped unmodelled term Delta = f - f_hat + (b - b_hat) u + d::

    d_k       = (1 - alpha) d_(k-1) + alpha (s_k - s^_k) / g     (d_0 = 0, no s^_0)
    R_k      <- R_k - d_k                      (d_k acts as the model's missing part of f)
    s^_(k+1)  = p_k + g (b_hat u_k - drive_k - R_k)         (R_k without d_k; drive_k the
                                                  Eq. 11 input b_hat delta_u or its part
                                                  beyond the dead zone, else 0)

(:func:`predicted_s`). The prediction is of the loop with the applied u, so a saturation
deficit the auxiliary system does not absorb is no part of the miss.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..scenario.codes import Compensation, DisturbanceEstimate, Law, Switching

__all__ = ["prediction_tables", "implicit_command", "sign_target", "layer_target",
           "twisting_target", "predicted_s", "ESTIMATE_SIZE"]

#: entries of the controller state z the disturbance estimate keeps: d_k, s^_(k+1) and
#: 1.0 once s^ holds a prediction (0 before the first sample)
ESTIMATE_SIZE = 3


def prediction_tables(c: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, g) of the one-step prediction s~_{k+1} = P . E_k + g q_k, per row of c.

    Parameters
    ----------
    c : ndarray, shape (B, n)
        The surface's coefficients (c_n = 1), one row per variant.
    ts : float
        The sample time.

    Returns
    -------
    P : ndarray, shape (B, n)
        P_j = sum_{i<=j} c_i Ts^(j-i) / (j-i)! (c^T exp(N Ts)).
    g : ndarray, shape (B,)
        g = sum_i c_i Ts^(n-i+1) / (n-i+1)! (c^T Gamma), positive.

    Examples
    --------
    >>> p, g = prediction_tables(np.array([[10.0, 1.0]]), 0.001)
    >>> p.tolist(), round(float(g[0]), 9)
    ([[10.0, 1.01]], 0.001005)
    """
    c = np.atleast_2d(np.asarray(c, dtype=float))
    n = c.shape[1]
    p = np.zeros_like(c)
    g = np.zeros(c.shape[0])
    for j in range(n):
        for i in range(j + 1):
            p[:, j] += c[:, i] * ts ** (j - i) / math.factorial(j - i)
    for i in range(n):
        g += c[:, i] * ts ** (n - i) / math.factorial(n - i)
    return np.ascontiguousarray(p), g


@njit(cache=True, error_model="numpy", inline="always")
def sign_target(sigma, g, eta, k):
    """(sigma~, zeta) of the implicit sign law (docs/implicit-law.md, (4))."""
    if eta > 0:
        q = sigma / (g * eta)
        zeta = 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
    else:
        zeta = 0.0
    if abs(sigma) <= g * eta:
        return 0.0, zeta  # the interior: exactly 0
    return (sigma - g * eta * zeta) / (1.0 + g * k), zeta


@njit(cache=True, error_model="numpy", inline="always")
def layer_target(sigma, g, eta, k, phi):
    """(sigma~, sat(sigma~ / phi)) of the implicit boundary layer (section 3)."""
    if abs(sigma) <= phi * (1.0 + g * k) + g * eta:
        target = sigma / (1.0 + g * k + g * eta / phi)
        return target, target / phi
    zeta = 1.0 if sigma > 0 else -1.0
    return (sigma - g * eta * zeta) / (1.0 + g * k), zeta


@njit(cache=True, error_model="numpy", inline="always")
def twisting_target(a, g, ts, k1, k2, k):
    """(sigma~, zeta) solving (1 + g k) sigma~ + g k1 |sigma~|^(1/2) sign(sigma~)
    + g Ts k2 zeta = a, zeta in Sgn(sigma~) (section 4, (6))."""
    threshold = g * ts * k2
    if abs(a) <= threshold:
        return 0.0, (a / threshold if threshold > 0 else 0.0)
    zeta = 1.0 if a > 0 else -1.0
    b = abs(a) - threshold
    gk1 = g * k1
    r = 2.0 * b / (gk1 + math.sqrt(gk1 * gk1 + 4.0 * (1.0 + g * k) * b))
    return zeta * r * r, zeta


@njit(cache=True, error_model="numpy", inline="always")
def implicit_command(law, comp, kind, ts, x, yd, sample, lam, c, rows, pred_p, g, eta, k, phi,
                     b_hat, f_hat, k1, k2, w, xi, decay, u_min, u_max, estimate=0, at=0,
                     alpha=1.0):
    """e, s, sigma, v, w_{k+1}, p_k, R_k and d_k of the implicit sample (the module
    docstring).

    The arguments are those of :func:`smcde.control.controller.command` with ``pred_p``
    (n,) and ``g`` (:func:`prediction_tables`), ``comp`` (for ``clamping``), ``k2`` and
    the limits. w_{k+1} is without the back-calculation term (added after u is known).
    ``estimate`` is the :class:`~smcde.scenario.codes.DisturbanceEstimate` code; with
    ``one-sample`` the estimate's states are ``lam[at:at + 3]`` (d_(k-1), s^_k, primed)
    and ``alpha`` its gain. R_k is returned without d_k (0 without the estimate).
    """
    n = x.shape[0]
    s = 0.0
    p = 0.0
    e0 = 0.0
    for i in range(n):
        lam1 = 0.0
        for j in range(n):
            lam1 += rows[i, j] * lam[j]
        ei = x[i] - yd[sample, i] - lam1
        if i == 0:
            e0 = ei
        s += c[i] * ei
        p += pred_p[i] * ei
    lam1_n = 0.0
    for j in range(n):
        lam1_n += rows[n, j] * lam[j]
    r = yd[sample, n] + lam1_n - f_hat
    r0 = r
    d = 0.0
    if estimate == DisturbanceEstimate.ONE_SAMPLE:
        d = lam[at]
        if lam[at + 2] > 0:  # s^_k exists: the miss of the last prediction, over g
            d = (1.0 - alpha) * d + alpha * ((s - lam[at + 1]) / g)
        r = r - d
    sigma = s - xi
    xi_next = xi / (1.0 + ts * decay)
    w_next = w
    if law == Law.SMC:
        if kind == Switching.SIGN:
            target, zeta = sign_target(sigma, g, eta, k)
        else:  # Switching.SAT (tanh is refused by the schema)
            target, zeta = layer_target(sigma, g, eta, k, phi)
    else:
        a = sigma + g * w
        target, zeta = twisting_target(a, g, ts, k1, k2, k)
        w_next = w - ts * k2 * zeta
    v = (r + (target + xi_next - p) / g) / b_hat
    if law == Law.SUPER_TWISTING and comp == Compensation.CLAMPING:
        step = w_next - w
        if (v > u_max and b_hat * step > 0) or (v < u_min and b_hat * step < 0):
            target, zeta = twisting_target(sigma + g * w, g, ts, k1, 0.0, k)
            w_next = w
            v = (r + (target + xi_next - p) / g) / b_hat
    return e0, s, sigma, v, w_next, p, r0, d


@njit(cache=True, error_model="numpy", inline="always")
def predicted_s(comp, p, g, r0, b_hat, u, du, dead):
    """s^_(k+1) = p_k + g (b_hat u_k - drive_k - R_k): the nominal model's s at the next
    sample for the applied u (docs/implicit-law.md, section 6).

    drive_k is what enters lambda_1^(n) through Eq. 11: b_hat delta_u (``paper``), its part
    beyond the dead zone ``dead`` (``deadzone``), else 0; R_k is without the estimate.
    """
    drive = 0.0
    if comp == Compensation.PAPER:
        drive = b_hat * du
    elif comp == Compensation.DEADZONE:
        excess = abs(du) - dead
        drive = b_hat * (excess if du > 0 else -excess) if excess > 0 else 0.0
    return p + g * (b_hat * u - drive - r0)
