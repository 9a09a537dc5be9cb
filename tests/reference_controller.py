"""An independent controller, written from the paper and the update rules, for tests.

Nothing here calls smcde's controller code: e and M come from matrix powers of A
(Eqs. 13-14), Eq. 11 is stepped with SciPy's ``expm`` of the augmented matrix,
f-hat is SymPy's ``lambdify`` (math module, not the stack program), and the
compensators and the super-twisting integral follow smcde.control.laws' text. Only
data is taken from the resolved problem: the gains, b_hat, the limits and the y_d
table (y_d^(0..n) on the grid).

Arithmetic is ordered differently from the compiled sample (matrix products, NumPy
sums), so agreement is to rounding (about 1e-12 relative), not bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from scipy.linalg import expm


def sign(v: float) -> float:
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


def switching(kind: str, s: float, phi: float) -> float:
    if kind == "sign":
        return sign(s)
    if kind == "sat":
        return min(1.0, max(-1.0, s / phi))
    return math.tanh(s / phi)


class ReferenceController:
    """The sampled controller of a resolved problem, one sample per :meth:`step`."""

    def __init__(self, problem):
        sc = problem.scenario
        ctl, plant = sc.controller, problem.plant
        self.n = n = problem.order
        self.law, self.comp, self.switching = ctl.law, ctl.compensation, ctl.switching
        self.c = np.array(ctl.c, dtype=float)
        self.eta, self.k, self.phi = float(ctl.eta), float(ctl.k), float(ctl.boundary_layer)
        self.b_hat = float(problem.controller.b_hat)
        self.lo, self.hi = float(plant.u_min), float(plant.u_max)
        self.gains = dict(problem.controller.gains)
        self.ts = problem.sample_time
        self.yd = problem.yd
        m = np.array(ctl.m, dtype=float)
        a = np.diag(-m) + np.diag(np.ones(n - 1), 1)
        self.powers = [np.linalg.matrix_power(a, i)[0] for i in range(n + 1)]
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[n - 1, n] = a, 1.0
        zoh = expm(big * self.ts)
        self.phi_m, self.gamma = zoh[:n, :n], zoh[:n, n]
        if self.comp not in ("paper", "deadzone"):
            self.gamma = np.zeros(n)
        x = sp.symbols(f"x1:{n + 1}", real=True)
        t = sp.Symbol("t", real=True)
        self.f_hat = sp.lambdify((*x, t), problem.f_hat, modules="math")
        self.reset()

    def reset(self) -> None:
        self.lam, self.w, self.xi = np.zeros(self.n), 0.0, 0.0

    @property
    def states(self) -> np.ndarray:
        """[lambda_1..lambda_n, w, xi], the layout of DiscreteController.evaluate."""
        return np.concatenate([self.lam, [self.w, self.xi]])

    def step(self, k: int, x, yd_row=None) -> dict[str, float]:
        """u_k from x(t_k); the states advance. Returns e, s, sigma, v, u, delta_u."""
        n, g = self.n, self.gains
        x = np.asarray(x, dtype=float)
        yd = self.yd[k] if yd_row is None else np.asarray(yd_row, dtype=float)
        t = k * self.ts
        e = [x[i] - yd[i] - self.powers[i] @ self.lam for i in range(n)]
        s = float(self.c @ np.array(e))
        m_eq = (-sum(self.c[i - 1] * e[i] for i in range(1, n)) + yd[n]
                + self.powers[n] @ self.lam - self.f_hat(*x, t))
        sigma = s - self.xi
        decay = g["aux_gain"] if self.comp == "chen-ge-ren" else 0.0
        if self.law == "smc":
            reach = self.eta * switching(self.switching, sigma, self.phi)
        else:
            reach = g["k1"] * math.sqrt(abs(sigma)) * sign(sigma) - self.w
        v = (m_eq - reach - self.k * sigma - decay * self.xi) / self.b_hat
        u = min(max(v, self.lo), self.hi)
        du = u - v
        out = {"e": e[0], "s": s, "sigma": sigma, "v": v, "u": u, "delta_u": du,
               "w": self.w, "xi": self.xi, "lambda_1": self.lam[0]}
        drive = self.b_hat * du
        if self.comp == "deadzone":
            drive = self.b_hat * sign(du) * max(abs(du) - g["deadzone"], 0.0)
        self.lam = self.phi_m @ self.lam + self.gamma * drive
        if self.comp == "chen-ge-ren":
            dv = self.b_hat * du
            rho = ((abs(sigma * dv) + dv * dv / 2) / self.xi ** 2
                   if abs(self.xi) >= g["aux_threshold"] else 0.0)
            self.xi = (self.xi + self.ts * dv) / (1 + self.ts * (g["aux_gain"] + rho))
        if self.law == "super-twisting":
            inc = -self.ts * g["k2"] * sign(sigma)
            if self.comp == "clamping" and ((v > self.hi and self.b_hat * inc > 0)
                                            or (v < self.lo and self.b_hat * inc < 0)):
                inc = 0.0
            self.w = self.w + inc + self.ts * g["antiwindup_gain"] * self.b_hat * du
        return out


def replay(problem, x_log) -> dict[str, np.ndarray]:
    """The reference controller fed the logged states x(t_k), k = 0..N-1."""
    ref = ReferenceController(problem)
    rows = [ref.step(k, x) for k, x in enumerate(np.asarray(x_log))]
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}
