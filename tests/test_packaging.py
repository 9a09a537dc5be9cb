"""Packaging: one version, the licence, the test configuration, and the SymPy pin.

The SymPy pin (pyproject.toml) exists because the bit-exact C export relies on how
SymPy prints: :class:`smcde.export.c_printer.ReferencePrinter` subclasses SymPy's
``C99CodePrinter`` and prints y_d^(i) in the term order of the NumPy code
``sympy.lambdify`` generates, which is what the simulation evaluates. The tests below
fail, saying so, when an installed SymPy prints differently.
"""

from __future__ import annotations

import ast
import inspect
import math
import operator
import tomllib
import warnings
from importlib import metadata
from pathlib import Path

import pytest
import sympy as sp
from packaging.requirements import Requirement
from packaging.version import Version

import smcde
from smcde.export.c_printer import ReferencePrinter

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]

T = sp.Symbol("t", real=True)  # as smcde's expressions hold t

# --- the version --------------------------------------------------------------------


def test_the_version_is_the_installed_one():
    installed = metadata.version("smcde")
    assert smcde.__version__ == installed, (
        f"smcde.__version__ is {smcde.__version__} but the installed metadata says "
        f"{installed}: reinstall (pip install -e .) after changing the version")
    Version(smcde.__version__)  # a valid PEP 440 version


def test_the_version_is_written_once():
    assert "version" not in PROJECT, "pyproject.toml must not repeat the version"
    assert "version" in PROJECT["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "smcde.__version__"}
    # setuptools reads the attribute without importing smcde only if it is a literal
    tree = ast.parse((ROOT / "src" / "smcde" / "__init__.py").read_text(encoding="utf-8"))
    values = [node.value for node in tree.body if isinstance(node, ast.Assign)
              and any(getattr(t, "id", None) == "__version__" for t in node.targets)]
    assert len(values) == 1, "__version__ must be assigned once in smcde/__init__.py"
    assert isinstance(values[0], ast.Constant) and isinstance(values[0].value, str), (
        "__version__ must stay a plain string literal: setuptools reads it statically")
    assert values[0].value == smcde.__version__


# --- the licence and the metadata ---------------------------------------------------


def test_the_license_is_mit_and_shipped():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Copyright (c) 2026 The smcde developers" in text
    assert "Permission is hereby granted, free of charge" in text
    assert PROJECT["license"] == "MIT"
    assert PROJECT["license-files"] == ["LICENSE"]
    # PEP 639: no licence classifier beside a licence expression
    assert not [c for c in PROJECT["classifiers"] if c.startswith("License ::")]


def test_the_installed_sympy_is_within_the_pin():
    pins = [Requirement(r) for r in PROJECT["dependencies"]]
    sympy_pin = next(r for r in pins if r.name == "sympy")
    assert any(s.operator == "<" for s in sympy_pin.specifier), "sympy needs an upper bound"
    assert sympy_pin.specifier.contains(sp.__version__), (
        f"SymPy {sp.__version__} is outside {sympy_pin}")


def test_deprecations_reached_from_smcde_fail():
    """The filterwarnings of pyproject.toml are in force (a warning made in smcde.*)."""
    with pytest.raises(DeprecationWarning):
        warnings.warn_explicit("old API", DeprecationWarning, "x.py", 1,
                               module="smcde.engine.simulate")
    with pytest.raises(FutureWarning):
        warnings.warn_explicit("changing API", FutureWarning, "x.py", 1, module="smcde")


# --- the SymPy printers the C export relies on --------------------------------------

CHANGED = ("SymPy {v} prints differently from SymPy 1.14, which the bit-exact C export "
           "was verified with: re-verify it with tests/export/test_c_code.py (and update "
           "the reference strings of tests/test_packaging.py) before raising the sympy "
           "bound in pyproject.toml")

#: y_d^(i)-like expressions and the C text ReferencePrinter gives for them: the output of
#: SymPy 1.14. A change means the bit-exact C export must be re-verified with
#: tests/export/test_c_code.py.
CASES = [
    ("-sin(3*t)/2 + t**2", "pow(t, 2.0) - 0.5*sin(3.0*t)"),
    ("1 - t + t**3/6 - 2*exp(-t)",
     "(0.16666666666666666)*pow(t, 3.0) - t + 1.0 - 2.0*exp(-t)"),
    ("3*t*cos(2*t)/4 - exp(t/5)/3",
     "(0.75)*t*cos(2.0*t) - 0.3333333333333333*exp((0.2)*t)"),
    ("1/(1 + t**2)", "1.0/(pow(t, 2.0) + 1.0)"),
    ("sqrt(1 + t**2)", "sqrt(pow(t, 2.0) + 1.0)"),
    ("1/sqrt(1 + t**2)", "1.0/sqrt(pow(t, 2.0) + 1.0)"),
    ("t/sqrt(1 + t**2)", "t/sqrt(pow(t, 2.0) + 1.0)"),
    ("(t + 1)**2 - t**-2", "pow(t + 1.0, 2.0) - 1.0/pow(t, 2.0)"),
    ("Abs(sin(t)) - sign(t)*t/3", "-0.3333333333333333*t*smcde_sign(t) + fabs(sin(t))"),
    ("Min(sin(t), cos(t)) + Max(t, -t/2, 1)",
     "smcde_max(smcde_max(1.0, t), -0.5*t) + smcde_min(sin(t), cos(t))"),
    ("pi*exp(-t**2/2)*sin(E*t) - 0.1*t",
     "-0.1*t + 3.141592653589793*exp(-0.5*pow(t, 2.0))*sin(2.718281828459045*t)"),
    ("log(1 + t**2)*tanh(t) + cosh(t/4)",
     "log(pow(t, 2.0) + 1.0)*tanh(t) + cosh((0.25)*t)"),
    ("diff(sin(t)*exp(-t/2), t, 2)", "-((0.75)*sin(t) + cos(t))*exp(-0.5*t)"),
    ("diff(atan(t)/(1 + t), t)",
     "1.0/((t + 1.0)*(pow(t, 2.0) + 1.0)) - atan(t)/pow(t + 1.0, 2.0)"),
]
IDS = [text for text, _ in CASES]


def _expr(text: str) -> sp.Expr:
    return sp.sympify(text, locals={"t": T})


def _c(expr: sp.Expr) -> str:
    return ReferencePrinter({T: "t"}, "smcde").doprint(expr)


@pytest.mark.parametrize(("text", "expected"), CASES, ids=IDS)
def test_sympy_prints_the_c_of_y_d_as_1_14_did(text, expected):
    got = _c(_expr(text))
    assert got == expected, f"{CHANGED.format(v=sp.__version__)}: {text} -> {got!r}"


#: C names and NumPy names of the same operation, and NumPy's names of numbers.
_SAME = {"fabs": "abs", "smcde_sign": "sign", "smcde_min": "minimum",
         "smcde_max": "maximum", "asin": "arcsin", "acos": "arccos", "atan": "arctan",
         "atan2": "arctan2"}
_NUMBERS = {"pi": math.pi, "e": math.e}
_FOLD = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
         ast.Div: operator.truediv, ast.Pow: operator.pow}


def _tree(node: ast.AST) -> object:
    """The operations of a C or NumPy text as nested tuples, in their order.

    The leaves are normalised (names as NumPy's, numbers as floats, NumPy's constant
    ``1/2`` as C's ``0.5``, ``pow(a, b)`` as ``a**b``, ``x**(-1.0)`` as ``1.0/x``, and
    ``reduce(maximum, [a, b, c])`` as ``maximum(maximum(a, b), c)``); the order of the
    terms and factors is kept, so a different order gives a different tree.
    """
    match node:
        case ast.Constant(value=value):
            return float(value)
        case ast.Name(id=name):
            return _NUMBERS.get(name, _SAME.get(name, name))
        case ast.UnaryOp(op=ast.USub(), operand=operand):
            inner = _tree(operand)
            return -inner if isinstance(inner, float) else ("neg", inner)
        case ast.BinOp(left=left, op=op, right=right):
            a, b = _tree(left), _tree(right)
            if isinstance(a, float) and isinstance(b, float):
                return _FOLD[type(op)](a, b)
            if isinstance(op, ast.Pow) and b == -1.0:
                return ("Div", 1.0, a)
            return (type(op).__name__, a, b)
        case ast.Call(func=ast.Name(id="pow"), args=[base, exponent]):
            return ("Pow", _tree(base), _tree(exponent))
        case ast.Call(func=ast.Name(id="reduce"), args=[ast.Name(id=fn), ast.List(elts=items)]):
            out = _tree(items[0])
            for item in items[1:]:
                out = (fn, out, _tree(item))
            return out
        case ast.Call(func=ast.Name(id=fn), args=args):
            return (_SAME.get(fn, fn), *(_tree(a) for a in args))
    raise AssertionError(f"unexpected node in printed code: {ast.dump(node)}")


def _numpy_source(expr: sp.Expr) -> str:
    """The expression of the code ``lambdify`` generates, as smcde calls it."""
    fn = sp.lambdify((T,), expr, modules="numpy")
    tree = ast.parse(inspect.getsource(fn))
    return ast.unparse(next(n for n in ast.walk(tree) if isinstance(n, ast.Return)).value)


@pytest.mark.parametrize(("text", "expected"), CASES, ids=IDS)
def test_the_c_and_the_numpy_printers_keep_one_order(text, expected):
    expr = _expr(text)
    c_text, numpy_text = _c(expr), _numpy_source(expr)
    c_tree = _tree(ast.parse(c_text, mode="eval").body)
    numpy_tree = _tree(ast.parse(numpy_text, mode="eval").body)
    assert c_tree == numpy_tree, (
        f"{CHANGED.format(v=sp.__version__)}: the C printer and lambdify's NumPy printer "
        f"no longer compute {text} in one order:\n  C:     {c_text}\n  NumPy: {numpy_text}")


def test_the_order_check_sees_a_swapped_sum():
    """_tree keeps the order: the same terms in another order are another tree."""
    a = _tree(ast.parse("pow(t, 2.0) - 0.5*sin(3.0*t)", mode="eval").body)
    b = _tree(ast.parse("-1/2*sin(3*t) + t**2", mode="eval").body)
    assert a != b
    assert a == _tree(ast.parse("t**2 - 1/2*sin(3*t)", mode="eval").body)
