"""``plant.b`` as a number or as an expression of ``[plant.params]``.

A DC motor's input gain is b = kt / (Rm Jr): a study over the inertia must change b
with it. ``plant.b`` may therefore be written as an expression of the declared
parameters (and constants), e.g. ``b = "kt / (Rm * Jr)"``. It may not depend on t
or on the states: the compiled loop, the feasibility bounds, the estimators and the
C export all take b (and b_hat) as one number per run, so a b(t) or b(x) would be
honoured in some places and silently frozen in others.

The value of the expression at a set of parameter values is computed in one place,
:func:`gain_value`, by the NumPy function of the expression on float64 scalars, and a
batch computes each row's b with the same function on that row's scalars
(:func:`gain_rows`), so the nominal row of a batch has bit for bit the b of the
single run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from ..errors import ExpressionError, Finding
from .compiled import numpy_function
from .expressions import Expression, T, parse_expression

__all__ = ["parse_gain", "gain_value", "gain_rows", "gain_names", "GAIN_REFUSAL"]

#: Why b may not depend on t or the states (the end of the refusal message).
GAIN_REFUSAL = ("b may depend only on [plant.params]: the compiled loop, the feasibility "
                "bounds, the estimators and the C export take b as one number per run")


def parse_gain(text: str, key: str, order: int, parameters: Sequence[str]) -> Expression:
    """Parse ``plant.b`` written as an expression of the parameters.

    Raises
    ------
    ExpressionError
        Bad syntax, an unknown name, or a dependence on t or the states.

    Examples
    --------
    >>> parse_gain("kt / (Rm * Jr)", "plant.b", 2, ("Jr", "Rm", "kt")).expr
    kt/(Jr*Rm)
    >>> parse_gain("kt * t", "plant.b", 2, ("kt",))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    smcde.errors.ExpressionError: plant.b: depends on t, but b may depend only on ...
    """
    parsed = parse_expression(text, key=key, order=order, parameters=tuple(parameters),
                              allow_state=True)
    names = {s.name for s in parsed.expr.free_symbols}
    moving = sorted(name for name in names if name not in parameters)
    if moving:
        raise ExpressionError(key, text, f"depends on {', '.join(moving)}, but {GAIN_REFUSAL}")
    return parsed


def gain_names(expr: sp.Expr) -> tuple[str, ...]:
    """The parameters an expression of b depends on, sorted."""
    return tuple(sorted(s.name for s in expr.free_symbols if s != T))


def _function(expr: sp.Expr):
    names = gain_names(expr)
    return names, numpy_function(expr, tuple(sp.Symbol(n, real=True) for n in names))


def gain_value(expr: sp.Expr, values: Mapping[str, float]) -> float:
    """b at the given parameter values (NaN or inf where the expression is not finite).

    Examples
    --------
    >>> import sympy as sp
    >>> kt, jr = sp.symbols("kt Jr", real=True)
    >>> gain_value(kt / jr, {"kt": 0.5, "Jr": 0.25})
    2.0
    """
    names, fn = _function(expr)
    with np.errstate(all="ignore"):
        return float(fn(*(np.float64(values[n]) for n in names)))


def gain_rows(expr: sp.Expr, columns: Mapping[str, Any], size: int) -> np.ndarray:
    """b for each of ``size`` rows: ``columns[name]`` is one value or ``size`` values.

    Each row is computed as :func:`gain_value` computes one (the same function on
    float64 scalars), so a row with the nominal values gives the nominal b exactly.
    """
    names, fn = _function(expr)
    table = [np.broadcast_to(np.asarray(columns[n], dtype=float), (size,)) for n in names]
    out = np.empty(size)
    with np.errstate(all="ignore"):
        for i in range(size):
            out[i] = fn(*(np.float64(col[i]) for col in table))
    return out


def gain_problem(key: str, text: str, value: float, values: Mapping[str, float]
                 ) -> Finding | None:
    """A finding if the value of b's expression is not a finite nonzero number."""
    if np.isfinite(value) and value != 0:
        return None
    given = ", ".join(f"{k} = {values[k]!r}" for k in sorted(values))
    return Finding(key, f"= {text!r} is {value!r}{' at ' + given if given else ''}: "
                        "expected a finite nonzero number (b != 0)")
