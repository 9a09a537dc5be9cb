"""The desired output y_d(t) and its derivatives (Assumption 2.1).

Every derivative up to order n is computed symbolically with SymPy when the
scenario is validated (never by finite differences) and evaluated on the sample
grid at once, by the stack program that runs f (:mod:`smcde.scenario.program`): the
same operations, the same exact constants and the same C library functions as the
generated C controller's ``smcde_reference``, so the two give the same doubles.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from ..errors import SmcdeError
from ..scenario.expressions import derivatives, evaluate_on_grid
from ..scenario.program import GRID_BLOCK, Program, compile_program, evaluate_times
from ..scenario.spec import Scenario

__all__ = ["Reference"]


@dataclass(frozen=True)
class Reference:
    """y_d and its derivatives y_d^(0) .. y_d^(n).

    Attributes
    ----------
    derivatives : tuple of sympy.Expr
        ``derivatives[i]`` is d^i y_d / dt^i, i = 0 .. n.
    """

    derivatives: tuple[sp.Expr, ...]

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Reference:
        """y_d of a validated scenario, with the derivatives computed at validation."""
        return cls(tuple(scenario.parsed["reference.derivatives"]))

    @classmethod
    def from_expression(cls, expr: sp.Expr, order: int) -> Reference:
        """y_d given as a SymPy expression of ``t``, differentiated ``order`` times.

        Raises
        ------
        ExpressionError
            If y_d is not ``order`` times differentiable (see
            :func:`smcde.scenario.expressions.derivatives`).
        """
        return cls(derivatives(expr, order, key="reference.y_d"))

    @property
    def order(self) -> int:
        """The highest derivative kept, n."""
        return len(self.derivatives) - 1

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """y_d^(i)(t) on a grid.

        Parameters
        ----------
        t : ndarray, shape (N,)

        Returns
        -------
        ndarray, shape (N, n + 1)
            Column i is the i-th derivative.
        """
        t = np.ascontiguousarray(t, dtype=float)
        columns = []
        for d in self.derivatives:
            program = _program(d)
            if program is None:  # a node the program lacks: NumPy (the C export refuses it)
                columns.append(evaluate_on_grid(d, t))
            else:
                columns.append(evaluate_times(program.code, program.consts, t, GRID_BLOCK))
        return np.column_stack(columns)


@lru_cache(maxsize=256)
def _program(expr: sp.Expr) -> Program | None:
    """The stack program of a derivative of y_d (a function of t only), or None."""
    try:
        return compile_program(expr, ())
    except SmcdeError:
        return None
