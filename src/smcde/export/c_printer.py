"""C99 text of f-hat and of y_d^(0..n), by SymPy's C code printer, bit for bit.

The generated controller must compute the same doubles as the compiled loop. The
loop runs f-hat, and the table of y_d^(i) on the sample grid is made, by the stack
program of the expression (:func:`smcde.scenario.program.compile_program`): the tree
as SymPy holds it, the arguments of a sum or product combined left to right,
``x**-1`` as ``1.0 / x``, ``x**2`` as ``x*x``, ``x**(1/2)`` as ``sqrt(x)``, every
other power by ``pow``, the numbers as the doubles ``float`` gives and a
sub-expression without symbols (``exp(2)``) as the one double the program computes
for it (a C compiler would fold it itself, correctly rounded, where the C library
need not be). :class:`StackOrderPrinter` prints
exactly that tree, every operation in parentheses, the parameters as named
constants, so C performs the program's operations with the same C library
functions.

Every number is printed as the shortest literal that reads back as the same double
(Python's ``repr``), never a ``M_PI``-style macro (not in C99), and any node the
printer cannot print is refused (:func:`check_printable`).
"""

from __future__ import annotations

import math
import re

import sympy as sp
from sympy.printing.c import C99CodePrinter

from ..errors import ScenarioError
from ..scenario.program import constant_double

__all__ = ["StackOrderPrinter", "check_printable", "literal", "HELPERS", "parameter_names"]

#: Functions of the expression grammar and their C99 names.
_C_FUNCTIONS = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.asin: "asin",
                sp.acos: "acos", sp.atan: "atan", sp.atan2: "atan2", sp.sinh: "sinh",
                sp.cosh: "cosh", sp.tanh: "tanh", sp.exp: "exp", sp.log: "log",
                sp.Abs: "fabs"}

#: Static helper functions (name -> C body) for the nodes C99 has no function for,
#: with the semantics of smcde's interpreter and of NumPy (NaN propagates).
HELPERS = {
    "sign": "static double {p}_sign(double v)\n{{\n"
            "    return v > 0 ? 1.0 : (v < 0 ? -1.0 : (v == 0 ? 0.0 : v));\n}}\n",
    "min": "static double {p}_min(double a, double b)\n{{\n"
           "    return (a != a || b != b) ? a + b : (b < a ? b : a);\n}}\n",
    "max": "static double {p}_max(double a, double b)\n{{\n"
           "    return (a != a || b != b) ? a + b : (b > a ? b : a);\n}}\n",
}

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def literal(value: float) -> str:
    """The shortest C double literal that reads back as ``value`` exactly.

    Examples
    --------
    >>> literal(0.1), literal(25), literal(1e-300)
    ('0.1', '25.0', '1e-300')
    """
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{value!r} has no C99 literal")
    return repr(value)


def check_printable(expr: sp.Expr, key: str, symbols: set[sp.Symbol], what: str = "") -> None:
    """Refuse a node the printers cannot generate, naming ``key`` and the node.

    ``what`` says which expression of ``key`` it is (e.g. a derivative of y_d).

    Raises
    ------
    ScenarioError
        A function outside the expression grammar (e.g. ``Heaviside``, the derivative
        of ``min``/``max`` in y_d), a non-finite number, or an unexpected symbol.
    """
    where = f"{key}{f' ({what})' if what else ''} = {expr}"
    for node in sp.preorder_traversal(expr):
        if node.is_Number:
            if not node.is_finite:
                raise ScenarioError(f"{where}: contains {node}, which has no C value; the "
                                    "C export needs finite numbers")
        elif node.is_Symbol:
            if node not in symbols:
                raise ScenarioError(f"{where}: the symbol {node} is not t, a state x_i or a "
                                    "parameter of f; the C export cannot generate it")
        elif not (node.is_Add or node.is_Mul or node.is_Pow or node.is_NumberSymbol
                  or node.func in _C_FUNCTIONS or node.func in (sp.sign, sp.Min, sp.Max)):
            known = sorted(set(_C_FUNCTIONS.values()) | {"sign", "min", "max"})
            raise ScenarioError(
                f"{where}: {node.func.__name__} cannot be generated as C99 by the export "
                f"(it handles numbers, pi, e, + - * / ** and {', '.join(known)})"
                + ("; it comes from differentiating y_d: y_d must be smooth (no min, max "
                   "or abs kink) up to the plant's order" if node.func == sp.Heaviside else ""))


class _LeafPrinter(C99CodePrinter):
    """C99CodePrinter with exact number literals, no math macros, named symbols."""

    def __init__(self, names: dict[sp.Symbol, str], prefix: str):
        super().__init__({"strict": True})
        self.math_macros = {}  # M_PI and friends are not C99: every number is a literal
        self._names = names
        self._prefix = prefix
        self.used_helpers: set[str] = set()

    def _number(self, value: float) -> str:
        text = literal(value)
        return f"({text})" if text.startswith("-") else text

    def _print_Float(self, expr):
        return self._number(float(expr))

    def _print_Integer(self, expr):
        return self._number(float(expr))

    def _print_Rational(self, expr):
        return self._number(float(expr))

    def _print_NumberSymbol(self, expr):
        return self._number(float(expr))

    _print_Pi = _print_Exp1 = _print_NumberSymbol

    def _print_Symbol(self, expr):
        return self._names[expr]

    def _print_sign(self, expr):
        self.used_helpers.add("sign")
        return f"{self._prefix}_sign({self._print(expr.args[0])})"

    def _minmax(self, expr, name: str) -> str:
        self.used_helpers.add(name)
        text = self._print(expr.args[0])
        for arg in expr.args[1:]:  # pairwise, left to right, as the interpreter does
            text = f"{self._prefix}_{name}({text}, {self._print(arg)})"
        return text

    def _print_Min(self, expr):
        return self._minmax(expr, "min")

    def _print_Max(self, expr):
        return self._minmax(expr, "max")

    def _print_Function(self, expr):
        name = _C_FUNCTIONS.get(expr.func)
        if name is None:  # check_printable refuses these first
            raise ScenarioError(f"cannot print {expr.func.__name__} as C99")
        return f"{name}({', '.join(self._print(a) for a in expr.args)})"

    _print_Abs = _print_Function


class StackOrderPrinter(_LeafPrinter):
    """The operations of smcde's stack program of an expression, in C99.

    Parameters
    ----------
    names : dict of Symbol to str
        The C text of each symbol (``x[0]``, ``t``, a parameter constant).
    prefix : str
        The prefix of the helper functions.

    Examples
    --------
    >>> x1, x2 = sp.symbols("x1 x2", real=True)
    >>> StackOrderPrinter({x1: "x[0]", x2: "x[1]"}, "smcde").doprint(-2 * x2 + sp.sin(x1) / 2)
    '((0.5*sin(x[0])) + ((-2.0)*x[1]))'
    """

    def _print(self, expr, **kwargs):
        if isinstance(expr, sp.Expr) and not expr.free_symbols and not (
                expr.is_Number or expr.is_NumberSymbol):
            # one constant, as the program folds it (scenario.program.constant_double)
            value = constant_double(expr)
            if math.isfinite(value):
                return self._number(value)
            return "NAN" if math.isnan(value) else ("INFINITY" if value > 0 else "(-INFINITY)")
        return super()._print(expr, **kwargs)

    def _print_Add(self, expr, order=None):
        return "(" + " + ".join(self._print(a) for a in expr.args) + ")"

    def _print_Mul(self, expr, **kwargs):
        return "(" + "*".join(self._print(a) for a in expr.args) + ")"

    def _print_Pow(self, expr, rational=False):
        base, exponent = expr.args
        if exponent == -1:
            return f"(1.0/{self._print(base)})"
        if exponent == 2:  # the program's b*b
            text = self._print(base)
            return f"({text}*{text})"
        if exponent == sp.Rational(1, 2):
            return f"sqrt({self._print(base)})"
        return f"pow({self._print(base)}, {self._print(exponent)})"


def parameter_names(parameters: tuple[str, ...], prefix: str) -> list[str]:
    """C names of f's parameters: ``<prefix>_param_<name>``, or by index if not ASCII."""
    return [f"{prefix}_param_{name}" if _IDENTIFIER.match(name) else f"{prefix}_param_{i}"
            for i, name in enumerate(parameters)]

