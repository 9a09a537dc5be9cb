"""Expressions made callable once: lambdified functions and grids kept across calls.

Resolving a scenario evaluates y_d and its derivatives on the sample grid, d(t) at
the RK4 stage times, and f's Jacobian along the reference. :func:`numpy_function`
lambdifies an expression once per (expression, arguments) for the whole process,
so resolving the same or a changed scenario again (a user's parameter loop,
``with_values``) does not print and compile the same code again; and
:func:`on_uniform_grid` keeps the values of a time-only expression on a uniform
grid (read-only, bounded in total size), so an unchanged y_d or d is not evaluated
again. Parsed expressions are immutable (SymPy) and are the keys: a changed
expression is a new key, never a stale value.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from functools import lru_cache

import numpy as np
import sympy as sp

__all__ = ["numpy_function", "on_uniform_grid", "GRID_CACHE_BYTES"]

#: Total size of the grids :func:`on_uniform_grid` keeps (least recently used go first);
#: a grid larger than a quarter of it is computed and not kept.
GRID_CACHE_BYTES = 64 * 2**20

_GRIDS: OrderedDict = OrderedDict()
_GRID_BYTES = [0]


@lru_cache(maxsize=2048)
def numpy_function(expr: sp.Expr, symbols: tuple[sp.Symbol, ...]) -> Callable:
    """``sympy.lambdify(symbols, expr, modules="numpy")``, made once per process.

    ``expr`` may also be a tuple of expressions (one function returning each).

    Examples
    --------
    >>> t = sp.Symbol("t", real=True)
    >>> numpy_function(sp.sin(t), (t,)) is numpy_function(sp.sin(t), (t,))
    True
    """
    return sp.lambdify(symbols, list(expr) if isinstance(expr, tuple) else expr,
                       modules="numpy")


def on_uniform_grid(key: object, count: int, step: float,
                    compute: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``compute(k * step for k < count)``, kept read-only under ``key`` (an expression).

    The grid is built as ``np.arange(count) * step``, as the callers build theirs, so
    a kept value is bit for bit what ``compute`` gives on it.
    """
    index = (key, int(count), float(step))
    try:
        found = _GRIDS.pop(index)
    except (KeyError, TypeError):  # TypeError: an unhashable key is never kept
        found = None
    if found is not None:
        _GRIDS[index] = found
        return found
    values = np.ascontiguousarray(compute(np.arange(count) * step))
    values.setflags(write=False)
    if values.nbytes <= GRID_CACHE_BYTES // 4:
        try:
            _GRIDS[index] = values
        except TypeError:
            return values
        _GRID_BYTES[0] += values.nbytes
        while _GRID_BYTES[0] > GRID_CACHE_BYTES:
            _, old = _GRIDS.popitem(last=False)
            _GRID_BYTES[0] -= old.nbytes
    return values
