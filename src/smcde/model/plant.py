"""The plant of Eq. 1 and its actuator limits (Figure 1).

x_i' = x_{i+1} (i < n),  x_n' = f(x, t) + b u + d(t),  y = x_1,  u = sat(v),
with u = sat(v) clipped to [u_min, u_max] inside the compiled loop (kernel.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..scenario.expressions import T, evaluate_on_grid, parse_expression, state_symbols
from ..scenario.spec import Scenario

__all__ = ["Plant", "f_expression", "f_callable"]


@dataclass(frozen=True)
class Plant:
    """The true plant of Eq. 1 (the controller sees only f-hat and b-hat).

    Attributes
    ----------
    order : int
        n >= 1.
    f : sympy.Expr
        f(x, t) with the true parameter values substituted.
    b : float
        True input gain, b != 0.
    u_min, u_max : float
        Actuator limits, u_min < 0 < u_max.
    disturbance : sympy.Expr
        d(t), an expression of t only.
    x0 : ndarray, shape (n,)
        Initial state.
    """

    order: int
    f: sp.Expr
    b: float
    u_min: float
    u_max: float
    disturbance: sp.Expr
    x0: np.ndarray

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Plant:
        """Build the true plant of a validated scenario."""
        p = scenario.plant
        return cls(
            order=p.order,
            f=f_expression(scenario, p.params),
            b=p.b,
            u_min=p.u_min,
            u_max=p.u_max,
            disturbance=_subs(parse_expression(
                p.disturbance, key="plant.disturbance", parameters=p.params, allow_state=False
            ).expr, p.params),
            x0=np.array(p.x0, dtype=float),
        )

    def disturbance_on_grid(self, t: np.ndarray) -> np.ndarray:
        """d(t) evaluated on a grid, shape (N,)."""
        return evaluate_on_grid(self.disturbance, t)


def f_expression(scenario: Scenario, params: dict[str, float]) -> sp.Expr:
    """``plant.f`` of a scenario with the given parameter values substituted."""
    p = scenario.plant
    expr = parse_expression(p.f, key="plant.f", order=p.order, parameters=p.params).expr
    return _subs(expr, params)


def f_callable(expr: sp.Expr, order: int) -> Callable[..., float]:
    """A fast scalar callable ``f(x1, ..., xn, t)`` of an f expression."""
    return sp.lambdify((*state_symbols(order), T), expr, modules="math")


def _subs(expr: sp.Expr, params: dict[str, float]) -> sp.Expr:
    return expr.subs({sp.Symbol(k, real=True): v for k, v in params.items()})
