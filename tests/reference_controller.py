"""An independent controller, written from the paper and the update rules, for tests.

Nothing here calls smcde's controller code: e and M come from matrix powers of A
(Eqs. 13-14), Eq. 11 is stepped with SciPy's ``expm`` of the augmented matrix,
f-hat is SymPy's ``lambdify`` (math module, not the stack program), and the
compensators and the super-twisting integral follow smcde.control.laws' text. Only
data is taken from the resolved problem: the gains (unless the scenario as written is
given: then they follow the documented rules, :func:`scenario_gains`), b_hat, the
limits and the y_d table (y_d^(0..n) on the grid).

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


def scenario_gains(scenario) -> dict[str, float]:
    """The law's and compensators' gains of a parsed scenario, by the rules of
    smcde.control.laws (``resolve_gains``' notes), not from the resolved problem.

    L = max(max |d'|, D) (1 if both are 0); k1 = 1.5 sqrt(L), k2 = 1.1 L; antiwindup_gain
    = k2 / (|b_hat| (u_max - u_min)) for back-calculation, else 0; deadzone = A / |b_hat|
    with A = eta (Eq. 14) or k1 sqrt(k2) Ts + k2 Ts (super-twisting); aux_gain = m_1;
    aux_threshold = c_1 mu. A gain the scenario gives is kept.
    """
    from .reference_observers import disturbance_numbers

    c, pl = scenario.controller, scenario.plant
    big_d, rate, _ = disturbance_numbers(scenario)
    lip = max(rate, big_d)
    lip = lip if lip > 0 else 1.0
    b_hat, ts = abs(float(c.b_hat)), float(scenario.simulation.sample_time)

    def given(name, default):
        value = getattr(c, name)
        return float(value) if value is not None else float(default)

    g = {"k1": given("k1", 1.5 * math.sqrt(lip)), "k2": given("k2", 1.1 * lip)}
    g["antiwindup_gain"] = given("antiwindup_gain", g["k2"] / (b_hat * (pl.u_max - pl.u_min))
                                 if c.compensation == "back-calculation" else 0.0)
    amplitude = g["k1"] * math.sqrt(g["k2"]) * ts + g["k2"] * ts \
        if c.law == "super-twisting" else float(c.eta)
    g["deadzone"] = given("deadzone", amplitude / b_hat)
    g["aux_gain"] = given("aux_gain", c.m[0])
    g["aux_threshold"] = given("aux_threshold", c.c[0] * scenario.reference.mu)
    return g


class ReferenceController:
    """The sampled controller of a resolved problem, one sample per :meth:`step`.

    ``scenario``, the scenario as written (before resolution), gives the gains by the
    documented rules (:func:`scenario_gains`) instead of the problem's resolved ones.
    """

    def __init__(self, problem, scenario=None):
        sc = problem.scenario
        ctl, plant = sc.controller, problem.plant
        self.n = n = problem.order
        self.law, self.comp, self.switching = ctl.law, ctl.compensation, ctl.switching
        self.c = np.array(ctl.c, dtype=float)
        self.eta, self.k, self.phi = float(ctl.eta), float(ctl.k), float(ctl.boundary_layer)
        self.b_hat = float(problem.controller.b_hat)
        self.lo, self.hi = float(plant.u_min), float(plant.u_max)
        self.gains = dict(problem.controller.gains) if scenario is None else \
            scenario_gains(scenario)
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
