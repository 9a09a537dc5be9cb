"""The plant of Eq. 1 and its actuator limits (Figure 1).

x_i' = x_{i+1} (i < n),  x_n' = f(x, t) + b u + d(t),  y = x_1,  u = sat(v),
with u = sat(v) clipped to [u_min, u_max] (in the compiled loop, :mod:`smcde.engine`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike, NDArray

from ..scenario.expressions import evaluate_on_grid
from ..scenario.input_gain import gain_names, gain_value
from ..scenario.spec import Scenario
from ..scenario.substitution import substitute as substitute_values

__all__ = ["Plant", "authority", "substitute"]


def substitute(expr: sp.Expr, values: Mapping[str, float]) -> sp.Expr:
    """``expr`` with the named parameters replaced by numbers, in bounded time.

    Not ``expr.subs``: that evaluates the constants the substitution forms exactly
    (exp(exp(a)) with a = 1e9 never finishes). Every constant sub-tree is evaluated
    in float with a finiteness check instead (:func:`smcde.scenario.substitution.substitute`).

    Raises
    ------
    ScenarioError
        If a constant formed from the values is not a finite real number.
    """
    return substitute_values(expr, values)


def authority(b: ArrayLike, u_min: ArrayLike, u_max: ArrayLike) -> NDArray[np.float64]:
    """|b| max(0, min(u_max, -u_min)): the largest disturbance the actuator can cancel on
    both sides of u = 0.

    0 when the interval does not hold zero (a thrust, a heater): such an actuator cannot
    push both ways from u = 0. The measure is informational; the feasibility report's
    condition (the required input inside [u_min, u_max]) holds for any interval.

    Examples
    --------
    >>> float(authority(23.0, -0.43, 0.43))
    9.89
    >>> float(authority(23.0, 0.0, 0.6))
    0.0
    """
    return np.abs(b) * np.maximum(np.minimum(u_max, np.negative(u_min)), 0.0)


@dataclass(frozen=True)
class Plant:
    """The true plant of Eq. 1 (the controller sees only f-hat and b-hat).

    Attributes
    ----------
    order : int
        n >= 1.
    f : sympy.Expr
        f(x, t; p) as parsed, the parameters still symbols (see :meth:`f_at`).
    parameters : tuple of str
        Names of ``[plant.params]``, sorted: the order of every parameter vector.
    values : dict of str to float
        The true parameter values.
    b : float
        True input gain, b != 0.
    u_min, u_max : float
        Actuator limits, any u_min < u_max (zero inside the interval or not).
    disturbance : sympy.Expr
        d(t), an expression of t only, parameters substituted.
    disturbance_bound : float or None
        ``plant.disturbance_bound`` as written (None: derived from d, see
        :class:`smcde.model.problem.Problem`).
    x0 : ndarray, shape (n,)
        Initial state.
    b_expression : sympy.Expr or None
        ``plant.b`` written as an expression of the parameters (``b`` is its value at
        ``values``), or None for a number (:mod:`smcde.scenario.input_gain`).
    """

    order: int
    f: sp.Expr
    parameters: tuple[str, ...]
    values: dict[str, float]
    b: float
    u_min: float
    u_max: float
    disturbance: sp.Expr
    disturbance_bound: float | None
    x0: NDArray[np.float64] = field(repr=False)
    b_expression: sp.Expr | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Plant:
        """The true plant of a validated scenario, from its parsed expressions."""
        p = scenario.plant
        return cls(
            order=p.order,
            f=scenario.parsed["plant.f"].expr,
            parameters=tuple(sorted(p.params)),
            values=dict(p.params),
            b=float(p.b),
            u_min=float(p.u_min),
            u_max=float(p.u_max),
            disturbance=substitute(scenario.parsed["plant.disturbance"].expr, p.params),
            disturbance_bound=p.disturbance_bound,
            x0=np.array(p.x0, dtype=float),
            b_expression=scenario.parsed["plant.b"].expr if p.b_expression else None,
        )

    @property
    def b_parameters(self) -> tuple[str, ...]:
        """The parameters b depends on (empty when ``plant.b`` is a number)."""
        return () if self.b_expression is None else gain_names(self.b_expression)

    def b_at(self, values: Mapping[str, float]) -> float:
        """b with the given parameter values (the others true); ``b`` if b is a number."""
        if self.b_expression is None:
            return self.b
        return gain_value(self.b_expression, {**self.values, **values})

    def f_at(self, values: Mapping[str, float]) -> sp.Expr:
        """f with the given parameter values substituted (others stay symbols)."""
        return substitute(self.f, values)

    @property
    def f_true(self) -> sp.Expr:
        """f with the true parameter values."""
        return self.f_at(self.values)

    @property
    def authority(self) -> float:
        """|b| min(u_max, -u_min), see :func:`authority`."""
        return float(authority(self.b, self.u_min, self.u_max))

    def disturbance_on_grid(self, t: np.ndarray) -> np.ndarray:
        """d(t) evaluated on a grid, shape (N,)."""
        return evaluate_on_grid(self.disturbance, t)
