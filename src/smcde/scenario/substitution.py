"""Substituting parameter values into a parsed expression in bounded time.

``expr.subs({a: 1e9})`` lets SymPy evaluate every sub-expression that became a
number exactly: ``exp(exp(1e9))`` then asks mpmath for about 1.4e9 bits and never
finishes. The parser folds literal constants in floating point
(:meth:`smcde.scenario.expressions._Builder.fold`); :func:`substitute` gives the
constants formed from parameters the same guard. It rebuilds the tree bottom-up
and evaluates every sub-tree whose arguments are all numbers in float, with a
finiteness check, *before* SymPy sees it, so no exact arithmetic on a large
constant ever starts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import sympy as sp

from ..errors import ScenarioError

__all__ = ["substitute", "fold_constants"]

_MATH: dict[type, Callable[..., float]] = {
    sp.sin: math.sin, sp.cos: math.cos, sp.tan: math.tan, sp.asin: math.asin,
    sp.acos: math.acos, sp.atan: math.atan, sp.atan2: math.atan2, sp.sinh: math.sinh,
    sp.cosh: math.cosh, sp.tanh: math.tanh, sp.exp: math.exp, sp.log: math.log,
    sp.Abs: abs, sp.sign: lambda v: float((v > 0) - (v < 0)),
    sp.Min: min, sp.Max: max,
    sp.Add: lambda *a: math.fsum(a), sp.Mul: lambda *a: math.prod(a),
    sp.Pow: lambda a, b: a**b,
}


def substitute(expr: sp.Expr, values: Mapping[str, float], *, key: str = "") -> sp.Expr:
    """``expr`` with the named parameters replaced by numbers, constants folded in float.

    Parameters
    ----------
    expr : sympy.Expr
        A parsed expression (parameters are real symbols named as in ``values``).
    values : mapping of str to float
        Parameter values; names that do not occur in ``expr`` are ignored.
    key : str, optional
        Scenario key for the error message (e.g. ``plant.disturbance``).

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ScenarioError
        If a constant formed by the substitution is not a finite real number
        (an overflow such as exp(exp(1e9)), a division by zero, a complex power).

    Examples
    --------
    >>> import sympy as sp
    >>> a, t = sp.Symbol("a", real=True), sp.Symbol("t", real=True)
    >>> substitute(sp.exp(a) * sp.sin(t), {"a": 0.0})
    1.0*sin(t)
    """
    if not values:
        return expr
    mapping = {sp.Symbol(k, real=True): sp.Float(float(v)) for k, v in values.items()}
    return fold_constants(expr, mapping, key=key, values=values)


def fold_constants(expr: sp.Expr, mapping: Mapping[sp.Symbol, sp.Expr] | None = None, *,
                   key: str = "", values: Mapping[str, float] | None = None) -> sp.Expr:
    """Replace symbols by ``mapping`` and fold every constant sub-tree in float, bottom-up."""
    mapping = dict(mapping or {})
    cache: dict[sp.Basic, sp.Basic] = {}

    def walk(node: sp.Basic) -> sp.Basic:
        if node in cache:
            return cache[node]
        if node in mapping:
            out = mapping[node]
        elif not node.args:
            out = node
        else:
            args = [walk(a) for a in node.args]
            if all(_is_constant(a) for a in args):
                out = _evaluate(node, args, key, values)
            elif node.func in (sp.Add, sp.Mul) and sum(map(_is_constant, args)) > 1:
                # fold the numeric part of a sum or product in float too: 1e300 * 1e300 * t
                numbers = [a for a in args if _is_constant(a)]
                rest = [a for a in args if not _is_constant(a)]
                out = node.func(_evaluate(node.func(*numbers, evaluate=False), numbers, key,
                                          values), *rest)
            elif all(a is b for a, b in zip(args, node.args)):
                out = node
            else:
                out = node.func(*args)
        cache[node] = out
        return out

    return walk(expr)


def _is_constant(node: sp.Basic) -> bool:
    return isinstance(node, (sp.Number, sp.NumberSymbol))


def _evaluate(node: sp.Basic, args: list[sp.Basic], key: str,
              values: Mapping[str, float] | None) -> sp.Expr:
    fn = _MATH.get(node.func)
    where = f"{key}: " if key else ""
    given = ", ".join(f"{k} = {v!r}" for k, v in (values or {}).items())
    context = f" with {given}" if given else ""
    if fn is None:
        raise ScenarioError(f"{where}cannot evaluate the constant {node.func.__name__}(...) "
                            f"formed by substituting the parameters{context}")
    try:
        value = fn(*(float(a) for a in args))
    except (OverflowError, ZeroDivisionError, ValueError, TypeError) as exc:
        value = exc
    if isinstance(value, Exception) or isinstance(value, complex) \
            or not math.isfinite(value):
        reason = f" ({type(value).__name__}: {value})" if isinstance(value, Exception) else ""
        shown = str(node)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        raise ScenarioError(f"{where}the constant {shown}{context} is not a finite real "
                            f"number{reason}; every constant formed from parameters must "
                            "evaluate to a finite float")
    return sp.Float(value)
