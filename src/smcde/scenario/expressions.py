"""Safe parsing of scenario expressions (f, d, y_d) into SymPy, and fast callables.

The text is parsed with :func:`ast.parse` (which only builds a syntax tree and runs
nothing), every node is checked against a small grammar, and the SymPy expression
is built from the checked tree. The text itself never reaches ``eval``, ``exec`` or
``sympy.sympify``. Callables are made with :func:`sympy.lambdify` from the SymPy
expression, so the generated code only contains names from the whitelist below.

Grammar: numbers, the names allowed by the caller (``t``, ``x1..xn`` or
``x_1..x_n``, declared parameters), the constants ``pi`` and ``e``, the binary
operators ``+ - * / **``, unary ``+``/``-``, parentheses, and calls of the
whitelisted functions with positional arguments.
"""

from __future__ import annotations

import ast
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from ..errors import ExpressionError
from .compiled import numpy_function

__all__ = ["state_gradient", "FUNCTIONS", "CONSTANTS", "MAX_LENGTH", "MAX_DEPTH", "Expression",
           "parse_expression", "state_symbols", "derivatives", "DERIVATIVE_BUDGET", "T"]

#: Maximum expression length in characters (checked before parsing).
MAX_LENGTH = 2000
#: Maximum nesting depth of the syntax tree (a run of + and - or of * and / is one level).
MAX_DEPTH = 60

#: Whitelisted functions: name -> (SymPy function, accepted argument counts).
FUNCTIONS: dict[str, tuple[Callable[..., sp.Expr], tuple[int, ...]]] = {
    "sin": (sp.sin, (1,)),
    "cos": (sp.cos, (1,)),
    "tan": (sp.tan, (1,)),
    "asin": (sp.asin, (1,)),
    "acos": (sp.acos, (1,)),
    "atan": (sp.atan, (1,)),
    "atan2": (sp.atan2, (2,)),
    "sinh": (sp.sinh, (1,)),
    "cosh": (sp.cosh, (1,)),
    "tanh": (sp.tanh, (1,)),
    "exp": (sp.exp, (1,)),
    "log": (sp.log, (1,)),
    "sqrt": (sp.sqrt, (1,)),
    "abs": (sp.Abs, (1,)),
    "sign": (sp.sign, (1,)),
    "min": (sp.Min, (2, 3, 4)),
    "max": (sp.Max, (2, 3, 4)),
}

#: Whitelisted constants.
CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "e": sp.E}

#: The time symbol.
T = sp.Symbol("t", real=True)

_BINOPS: dict[type, Callable[[sp.Expr, sp.Expr], sp.Expr]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}

#: operators of one precedence level, whose runs count as one level of nesting
_LEVEL = {ast.Add: "sum", ast.Sub: "sum", ast.Mult: "product", ast.Div: "product"}

_FLOAT_BINOPS: dict[type, Callable[[float, float], float]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}

_FLOAT_FUNCTIONS: dict[str, Callable[..., float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin,
    "acos": math.acos, "atan": math.atan, "atan2": math.atan2, "sinh": math.sinh,
    "cosh": math.cosh, "tanh": math.tanh, "exp": math.exp, "log": math.log,
    "sqrt": math.sqrt, "abs": abs, "sign": lambda v: float((v > 0) - (v < 0)),
    "min": min, "max": max,
}

_HINTS: dict[type, str] = {
    ast.BitXor: "'^' is not a power operator here; use '**'",
    ast.Attribute: "attribute access is not allowed",
    ast.Subscript: "subscripts are not allowed",
    ast.Lambda: "lambdas are not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.Compare: "comparisons are not allowed",
    ast.BoolOp: "boolean operators are not allowed",
    ast.IfExp: "conditional expressions are not allowed",
    ast.NamedExpr: "assignment expressions are not allowed",
    ast.JoinedStr: "strings are not allowed",
    ast.Starred: "starred arguments are not allowed",
}


def state_symbols(order: int) -> tuple[sp.Symbol, ...]:
    """The state symbols ``x1..xn`` of a plant of the given order (Eq. 1)."""
    return tuple(sp.Symbol(f"x{i}", real=True) for i in range(1, order + 1))


@dataclass(frozen=True)
class Expression:
    """A checked scenario expression.

    Attributes
    ----------
    key : str
        Scenario key it came from.
    text : str
        Source text as written.
    expr : sympy.Expr
        The SymPy expression, over ``t``, ``x1..xn`` and parameter symbols.
    """

    key: str
    text: str
    expr: sp.Expr



def evaluate_on_grid(expr: sp.Expr, t: np.ndarray) -> np.ndarray:
    """Evaluate a SymPy expression of ``t`` only on a grid, always returning shape (N,)."""
    t = np.asarray(t, dtype=float)
    extra = expr.free_symbols - {T}
    if extra:
        names = ", ".join(sorted(s.name for s in extra))
        raise ValueError(f"expression {expr} depends on {names}, not only on t")
    try:
        fn = numpy_function(expr, (T,))
        with np.errstate(all="ignore"):
            values = np.asarray(fn(t), dtype=float)
    except (NameError, TypeError, ValueError, KeyError, ZeroDivisionError) as exc:
        raise ExpressionError("", str(expr), f"cannot be evaluated on the time grid "
                              f"({type(exc).__name__}: {exc})") from None
    return np.broadcast_to(values, t.shape).copy()


#: Largest size (SymPy operation count) of a derivative of y_d.
MAX_DERIVATIVE_OPS = 5000


#: Wall-clock budget (seconds) for differentiating y_d n times.
DERIVATIVE_BUDGET = 10.0


def derivatives(expr: sp.Expr, order: int, *, key: str, text: str = "",
                budget: float = DERIVATIVE_BUDGET) -> tuple[sp.Expr, ...]:
    """expr and its time derivatives up to ``order`` (Assumption 2.1), checked.

    The time is checked after every order: the size bound keeps each step bounded,
    and past ``budget`` seconds the remaining orders are refused, not computed.

    Raises
    ------
    ExpressionError
        If a derivative contains a Dirac delta (y_d is not ``order`` times
        differentiable: a kink or a jump), grows beyond MAX_DERIVATIVE_OPS, or the
        derivatives take longer than ``budget`` seconds.
    """
    out = [expr]
    start = time.perf_counter()
    for i in range(1, order + 1):
        if time.perf_counter() - start >= budget:
            raise ExpressionError(key, text or str(expr), f"differentiating took more than "
                                  f"{budget:g} s (stopped before the derivative of order {i} "
                                  f"of {order}); write a simpler y_d")
        d = sp.diff(out[-1], T)
        if d.has(sp.DiracDelta):
            raise ExpressionError(key, text or str(expr), f"y_d must be {order} times "
                                  f"differentiable (Assumption 2.1); its derivative of order "
                                  f"{i} has a Dirac delta (a kink or jump in y_d)")
        if sp.count_ops(d) > MAX_DERIVATIVE_OPS:
            raise ExpressionError(key, text or str(expr), f"the derivative of order {i} has "
                                  f"more than {MAX_DERIVATIVE_OPS} operations")
        out.append(d)
    return tuple(out)


def parse_expression(
    text: object,
    *,
    key: str,
    order: int = 0,
    parameters: Iterable[str] = (),
    allow_state: bool = True,
) -> Expression:
    """Parse a scenario expression without evaluating any of its text.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"-9.81*sin(x1) - a*x2"``.
    key : str
        Scenario key, used in error messages (e.g. ``plant.f``).
    order : int
        Plant order n: the names ``x1..xn`` and ``x_1..x_n`` are allowed.
    parameters : iterable of str
        Names of declared parameters (``[plant.params]``).
    allow_state : bool
        If False, only ``t``, parameters and constants are allowed (for d and y_d).

    Returns
    -------
    Expression

    Raises
    ------
    ExpressionError
        If the text is not a string, is too long or too deep, does not parse, or
        contains anything outside the grammar. The message names the key, the
        text and the position.

    Examples
    --------
    >>> parse_expression("-9.81*sin(x1)", key="plant.f", order=2).expr
    -9.81*sin(x1)
    """
    if not isinstance(text, str):
        raise ExpressionError(key, repr(text), f"expected a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(key, text, f"expression longer than {MAX_LENGTH} characters")
    if not text.strip():
        raise ExpressionError(key, text, "empty expression")
    # before ast.parse, which NFKC-normalises identifiers (a full-width t would be read as t)
    bad = next((i for i, ch in enumerate(text) if not ch.isascii()), None)
    if bad is not None:
        raise ExpressionError(key, text, f"non-ASCII character {text[bad]!r} "
                              f"(U+{ord(text[bad]):04X}); expressions are written in ASCII", bad)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        pos = (exc.offset - 1) if exc.offset else None
        raise ExpressionError(key, text, f"syntax error ({exc.msg})", pos) from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(key, text, f"cannot parse ({type(exc).__name__})") from None

    names: dict[str, sp.Expr] = dict(CONSTANTS)
    names["t"] = T
    params = list(parameters)
    for p in params:
        names[p] = sp.Symbol(p, real=True)
    if allow_state:
        for i, sym in enumerate(state_symbols(order), start=1):
            names[f"x{i}"] = sym
            names[f"x_{i}"] = sym
    builder = _Builder(key, text.strip(), names, allow_state, order)
    expr = builder.build(tree.body, depth=1)
    return Expression(key=key, text=text, expr=sp.sympify(expr))


class _Builder:
    """Walk a checked syntax tree and build the SymPy expression."""

    def __init__(
        self, key: str, text: str, names: dict[str, sp.Expr], allow_state: bool, order: int
    ):
        self.key, self.text, self.names = key, text, names
        self.allow_state, self.order = allow_state, order

    def fail(self, node: ast.AST, reason: str) -> ExpressionError:
        return ExpressionError(self.key, self.text, reason, getattr(node, "col_offset", None))

    def operator_offset(self, node: ast.BinOp) -> int | None:
        """Where the operator of ``node`` is in the text (not where its left operand starts)."""
        start = getattr(node.left, "end_col_offset", None)
        stop = getattr(node.right, "col_offset", None)
        if start is None or stop is None:
            return getattr(node, "col_offset", None)
        gap = self.text[start:stop]
        stripped = gap.lstrip(" ()")
        return start + len(gap) - len(stripped)

    def build(self, node: ast.AST, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise self.fail(node, f"expression nested deeper than {MAX_DEPTH} levels")
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                kind = "strings" if isinstance(value, (str, bytes)) else repr(value)
                raise self.fail(node, f"{kind} are not allowed; only real numbers")
            if isinstance(value, int) and abs(value) < 2**53:
                return sp.Integer(value)
            try:
                number = float(value)
            except OverflowError:
                number = math.inf
            if not math.isfinite(number):
                raise self.fail(node, "number is not finite (too large)")
            return sp.Float(number)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            operand = self.build(node.operand, depth + 1)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return self.chain(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, ast.BinOp):
            reason = _HINTS.get(type(node.op), f"operator {type(node.op).__name__} is not allowed")
            raise ExpressionError(self.key, self.text, reason, self.operator_offset(node))
        reason = _HINTS.get(type(node), f"{type(node).__name__} is not allowed")
        raise self.fail(node, reason)

    def chain(self, node: ast.BinOp, depth: int) -> sp.Expr:
        """A run of one precedence level (``a + b - c``, ``a * b / c``) is one level deep
        (a flat sum of 60 harmonics is not nesting): its left edge walked, then combined."""
        level = _LEVEL.get(type(node.op))
        links, head = [], node
        while isinstance(head, ast.BinOp) and type(head.op) in _BINOPS and (
                head is node or (level is not None and _LEVEL.get(type(head.op)) == level)):
            links.append(head)
            head = head.left
        value = self.build(head, depth + 1)
        for link in reversed(links):
            right = self.build(link.right, depth + 1)
            if value.is_number and right.is_number:
                value = self.fold(link, _FLOAT_BINOPS[type(link.op)], value, right)
                continue
            try:
                value = self.checked(link, _BINOPS[type(link.op)](value, right))
            except ValueError as exc:
                raise self.fail(link, str(exc)) from None
        return value

    def name(self, node: ast.Name) -> sp.Expr:
        ident = node.id
        if ident.startswith("__"):
            raise self.fail(node, f"dunder name {ident!r} is not allowed")
        if ident in self.names:
            return self.names[ident]
        if ident in FUNCTIONS:
            raise self.fail(node, f"function {ident!r} must be called, e.g. {ident}(t)")
        if _looks_like_state(ident):
            if not self.allow_state:
                raise self.fail(node, f"state {ident!r} is not allowed here: only t")
            raise self.fail(node, f"state {ident!r} does not exist for order {self.order}")
        allowed = ", ".join(sorted(n for n in self.names if not n.startswith("x_")))
        raise self.fail(node, f"unknown name {ident!r}; allowed names: {allowed}")

    def call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(node, "only calls of whitelisted functions by name are allowed")
        fname = node.func.id
        if fname not in FUNCTIONS:
            allowed = ", ".join(sorted(FUNCTIONS))
            raise self.fail(node, f"unknown function {fname!r}; allowed: {allowed}")
        if node.keywords:
            raise self.fail(node, "keyword arguments are not allowed")
        fn, counts = FUNCTIONS[fname]
        if len(node.args) not in counts:
            expected = " or ".join(str(c) for c in counts)
            raise self.fail(node, f"{fname}() takes {expected} argument(s), got {len(node.args)}")
        args = [self.build(a, depth + 1) for a in node.args]
        if all(a.is_number for a in args):
            return self.fold(node, _FLOAT_FUNCTIONS[fname], *args)
        try:
            return self.checked(node, fn(*args))
        except (ValueError, TypeError) as exc:
            raise self.fail(node, f"{fname}(): {exc}") from None

    def fold(self, node: ast.AST, fn: Callable[..., float], *args: sp.Expr) -> sp.Expr:
        """Evaluate a constant sub-expression in floating point (SymPy would do it
        exactly, which for exp(exp(1e9)) never finishes)."""
        try:
            value = fn(*(float(a) for a in args))
        except (OverflowError, ZeroDivisionError, ValueError, TypeError) as exc:
            raise self.fail(node, f"constant sub-expression cannot be evaluated "
                                  f"({type(exc).__name__}: {exc})") from None
        if isinstance(value, complex) or not math.isfinite(value):
            raise self.fail(node, "constant sub-expression is not a finite real number")
        return sp.Float(value)

    def checked(self, node: ast.AST, expr: sp.Expr) -> sp.Expr:
        """Refuse results SymPy made infinite, undefined or complex (e.g. 1/(t - t))."""
        if expr.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.I):
            raise self.fail(node, "sub-expression is infinite, undefined or complex")
        return expr


def _looks_like_state(ident: str) -> bool:
    rest = ident[2:] if ident.startswith("x_") else ident[1:]
    return ident.startswith("x") and rest.isdigit()


@lru_cache(maxsize=1024)
def state_gradient(expr: sp.Expr, symbol: sp.Symbol) -> sp.Expr:
    """d expr / d symbol where it is defined: the DiracDelta of a sign() switch is 0.

    A switch has no linear rate, and NumPy cannot evaluate DiracDelta. Kept per
    (expression, symbol) for the process (SymPy expressions are immutable).

    Examples
    --------
    >>> x = state_symbols(1)[0]
    >>> state_gradient(-2 * sp.sign(x) - 3 * x, x)
    -3
    """
    return sp.diff(expr, symbol).replace(lambda e: isinstance(e, sp.DiracDelta),
                                         lambda e: sp.S.Zero)
