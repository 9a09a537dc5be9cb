"""An independent implementation of the implicit (backward-Euler) controller sample, for tests.

Written from docs/implicit-law.md, not from smcde: nothing here imports smcde. It takes
the scenario's numbers (c, eta, k, m, b_hat, the limits, Ts, the super-twisting gains)
and one sample's logged data (x_k, y_d^(0..n)(t_k), lambda_k, and the law's states w_k,
xi_k) and returns v_k and u_k = sat(v_k) with the quantities the derivation names.

The one-step prediction of the sliding variable (docs/implicit-law.md, section 2)::

    E_i    = x_i - y_d^(i-1) - (A^(i-1))[0,:] lambda            i = 1..n
    s_k    = sum_i c_i E_i                                       (Eq. 2)
    R_k    = y_d^(n) + (A^n)[0,:] lambda - f_hat(x_k, t_k)
    s_{k+1} = p_k + g (b_hat v_k - R_k)    (nominal model, q held over the sample)
    p_k    = sum_j P_j E_j,   P_j = sum_{i<=j} c_i Ts^(j-i) / (j-i)!
    g      = sum_i c_i Ts^(n-i+1) / (n-i+1)!

(``prediction = "euler"``: P = c + Ts [0, c_1..c_{n-1}], g = Ts; the forward-Euler
prediction, which leaves an O(Ts^2) residual even in the nominal case.) The target
sigma~ = s~_{k+1} - xi~_{k+1} is the solution of the implicit inclusion, and

    v_k = (R_k + (sigma~ + xi~ - p_k) / g) / b_hat,   u_k = sat(v_k).

A^i is computed here by matrix powers (not smcde's complete homogeneous polynomials).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["ImplicitLaw", "ImplicitSample", "project", "super_twisting_target",
           "layer_target", "sign_target", "prediction_row"]


def _sign(v: float) -> float:
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


def project(v: float) -> float:
    """The projection onto [-1, 1] (the resolvent of the set-valued sign)."""
    return min(1.0, max(-1.0, v))


def prediction_row(c, ts: float, prediction: str = "exact") -> tuple[np.ndarray, float]:
    """(P, g) of the one-step prediction s_{k+1} = P . E_k + g q_k (module docstring).

    ``"exact"``: the chain of integrators E' = (E_2, .., E_n, q) stepped exactly with q
    held over the sample, P = c^T exp(N Ts), g = c^T Gamma. ``"euler"``: forward Euler.
    """
    c = np.asarray(c, dtype=float)
    n = c.shape[0]
    if prediction == "euler":
        row = c.copy()
        row[1:] += ts * c[:-1]
        return row, ts
    if prediction != "exact":
        raise ValueError(f"prediction = {prediction!r}: expected 'exact' or 'euler'")
    row = np.array([sum(c[i] * ts ** (j - i) / math.factorial(j - i) for i in range(j + 1))
                    for j in range(n)])
    g = sum(c[i] * ts ** (n - i) / math.factorial(n - i) for i in range(n))
    return row, float(g)


def sign_target(sigma: float, g: float, eta: float, k: float) -> tuple[float, float]:
    """(sigma~, zeta): sigma~ = sigma_k - g (eta zeta + k sigma~), zeta in Sgn(sigma~).

    zeta = proj_[-1,1](sigma_k / (g eta)) (eta > 0), sigma~ = (sigma_k - g eta zeta) /
    (1 + g k): 0 whenever |sigma_k| <= g eta.
    """
    zeta = project(sigma / (g * eta)) if eta > 0 else 0.0
    target = (sigma - g * eta * zeta) / (1.0 + g * k)
    if abs(sigma) <= g * eta:
        target = 0.0  # the interior: exactly 0 (the formula gives 0 up to rounding)
    return target, zeta


def layer_target(sigma: float, g: float, eta: float, k: float, phi: float
                 ) -> tuple[float, float]:
    """(sigma~, sat(sigma~ / phi)) for sigma~ = sigma_k - g (eta sat(sigma~/phi) + k sigma~)."""
    if abs(sigma) <= phi * (1.0 + g * k) + g * eta:
        target = sigma / (1.0 + g * k + g * eta / phi)
        return target, target / phi
    zeta = _sign(sigma)
    return (sigma - g * eta * zeta) / (1.0 + g * k), zeta


def super_twisting_target(a: float, g: float, ts: float, k1: float, k2: float, k: float
                          ) -> tuple[float, float]:
    """(sigma~, zeta) solving sigma~ (1 + g k) + g k1 |sigma~|^(1/2) sign(sigma~)
    + g Ts k2 zeta = a, zeta in Sgn(sigma~) (a = sigma_k + g w_k).

    Interior |a| <= g Ts k2: sigma~ = 0, zeta = a / (g Ts k2). Outside: sign(sigma~) =
    sign(a) and r = |sigma~|^(1/2) is the positive root of (1 + g k) r^2 + g k1 r = b,
    b = |a| - g Ts k2, written without cancellation.
    """
    threshold = g * ts * k2
    if abs(a) <= threshold:
        return 0.0, (a / threshold if threshold > 0 else 0.0)
    zeta = _sign(a)
    b = abs(a) - threshold
    r = 2.0 * b / (g * k1 + math.sqrt((g * k1) ** 2 + 4.0 * (1.0 + g * k) * b))
    return zeta * r * r, zeta


class ImplicitSample(NamedTuple):
    """One sample: the sliding variable s_k, sigma_k = s_k - xi_k, the predicted target
    sigma~_{k+1}, the switching value zeta, v, u = sat(v), delta_u = u - v, w_{k+1}, and
    ``prediction``: s_{k+1} as the nominal model predicts it for this v (without the
    ``miss`` added), from which the next sample's miss is s_{k+1} - prediction."""

    s: float
    sigma: float
    target: float
    zeta: float
    v: float
    u: float
    delta_u: float
    w_next: float
    prediction: float = float("nan")


@dataclass(frozen=True)
class ImplicitLaw:
    """The implicit controller sample of a scenario's numbers (docs/implicit-law.md).

    ``law`` "smc" (Eq. 14, ``switching`` "sign" or "sat" with ``phi``) or
    "super-twisting" (k1, k2; ``compensation`` "clamping" or "back-calculation" with
    ``k_aw`` change how w advances); ``kappa`` is the chen-ge-ren decay (xi~ = xi_k /
    (1 + Ts kappa)). ``prediction`` "exact" (default) or "euler".
    """

    c: tuple
    eta: float
    k: float
    m: tuple
    b_hat: float
    u_min: float
    u_max: float
    ts: float
    law: str = "smc"
    switching: str = "sign"
    phi: float = 0.05
    k1: float = 0.0
    k2: float = 0.0
    k_aw: float = 0.0
    compensation: str = "paper"
    kappa: float = 0.0
    prediction: str = "exact"
    rows: np.ndarray = field(init=False, repr=False)
    row_p: np.ndarray = field(init=False, repr=False)
    g: float = field(init=False)

    def __post_init__(self):
        c = np.asarray(self.c, dtype=float)
        m = np.asarray(self.m, dtype=float)
        n = c.shape[0]
        if abs(c[-1] - 1.0) > 0 or m.shape[0] != n:
            raise ValueError("c must end with 1 and m have n entries")
        a = np.diag(-m) + np.diag(np.ones(n - 1), 1)
        rows = np.array([np.linalg.matrix_power(a, i)[0] for i in range(n + 1)])
        row_p, g = prediction_row(c, self.ts, self.prediction)
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "row_p", row_p)
        object.__setattr__(self, "g", g)

    def errors(self, x, yd, lam) -> tuple[np.ndarray, float]:
        """(E, R): E_i = x_i - y_d^(i-1) - lambda_1^(i-1) and R without f_hat."""
        x, yd, lam = (np.asarray(a, dtype=float) for a in (x, yd, lam))
        n = x.shape[0]
        e = x - yd[:n] - self.rows[:n] @ lam
        return e, float(yd[n] + self.rows[n] @ lam)

    def sample(self, x, yd, lam, *, f_hat: float = 0.0, w: float = 0.0, xi: float = 0.0,
               miss: float = 0.0) -> ImplicitSample:
        """The implicit sample at x_k, y_d^(0..n)(t_k), lambda_k, w_k, xi_k.

        ``miss`` (0: the law of docs/implicit-law.md): the extension of its section 6,
        s_k minus the previous sample's ``prediction``, g times a one-sample-old
        estimate of the disturbance, added to this sample's prediction (p_k + miss)."""
        e, r0 = self.errors(x, yd, lam)
        r = r0 - f_hat
        c = np.asarray(self.c, dtype=float)
        s = float(c @ e)
        p = float(self.row_p @ e)
        g = self.g
        sigma = s - xi
        xi_next = xi / (1.0 + self.ts * self.kappa)
        w_next = w
        if self.law == "smc":
            if self.switching == "sign":
                target, zeta = sign_target(sigma, g, self.eta, self.k)
            elif self.switching == "sat":
                target, zeta = layer_target(sigma, g, self.eta, self.k, self.phi)
            else:
                raise ValueError(f"switching = {self.switching!r}: 'sign' or 'sat'")
        else:
            target, zeta = super_twisting_target(sigma + g * w, g, self.ts, self.k1,
                                                 self.k2, self.k)
            w_next = w - self.ts * self.k2 * zeta
        p += miss
        v = (r + (target + xi_next - p) / g) / self.b_hat
        if self.law != "smc" and self.compensation == "clamping":
            step = w_next - w
            if (v > self.u_max and self.b_hat * step > 0) or \
                    (v < self.u_min and self.b_hat * step < 0):
                # conditional integration: the sample re-solved without the integral step
                target, zeta = super_twisting_target(sigma + g * w, g, self.ts, self.k1,
                                                     0.0, self.k)
                w_next = w
                v = (r + (target + xi_next - p) / g) / self.b_hat
        u = min(self.u_max, max(self.u_min, v))
        du = u - v
        if self.law != "smc" and self.compensation == "back-calculation":
            w_next += self.ts * self.k_aw * self.b_hat * du
        return ImplicitSample(s, sigma, target, zeta, v, u, du, w_next,
                              target + xi_next - miss)

    def explicit(self, x, yd, lam, *, f_hat: float = 0.0, w: float = 0.0, xi: float = 0.0
                 ) -> ImplicitSample:
        """Today's explicit sample (smcde.model.controller's docstring), for comparison
        (without the anti-windup variants):
        v = (M_eq - eta sw(sigma) - k sigma - kappa xi) / b_hat, or super-twisting's
        v = (M_eq - k1 |sigma|^(1/2) sign(sigma) + w - k sigma - kappa xi) / b_hat."""
        e, r0 = self.errors(x, yd, lam)
        c = np.asarray(self.c, dtype=float)
        s = float(c @ e)
        m_eq = -float(c[:-1] @ e[1:]) + r0 - f_hat
        sigma = s - xi
        if self.law == "smc":
            zeta = _sign(sigma) if self.switching == "sign" else project(sigma / self.phi)
            reach = self.eta * zeta
        else:
            zeta = _sign(sigma)
            reach = self.k1 * math.sqrt(abs(sigma)) * zeta - w
        v = (m_eq - reach - self.k * sigma - self.kappa * xi) / self.b_hat
        u = min(self.u_max, max(self.u_min, v))
        w_next = w - self.ts * self.k2 * zeta if self.law != "smc" else w
        return ImplicitSample(s, sigma, float("nan"), zeta, v, u, u - v, w_next)
