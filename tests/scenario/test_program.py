"""Compiled expression programs evaluate like NumPy, NaN and overflow included."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from smcde.scenario.expressions import T, parse_expression, state_symbols
from smcde.scenario.program import compile_program, evaluate

X = state_symbols(2)
EXPRESSIONS = ["sin(x1) + cos(x2) * tan(t)", "asin(x1/10) + acos(x2/10) + atan(t)",
               "atan2(x1, x2)", "sinh(x1) - cosh(x2) + tanh(t)", "exp(x1) * log(x2)",
               "sqrt(x1) + abs(x2) + sign(x1 - x2)", "min(x1, x2, t) + max(x1, 1, x2, t)",
               "x1**3 - x2**(-2) + x1**0.5 + (x2/3)**(1/3)", "-a*x2 + pi*e/x1", "2**x1"]


@pytest.mark.parametrize("text", EXPRESSIONS)
def test_program_matches_numpy_lambdify(text):
    expr = parse_expression(text, key="plant.f", order=2, parameters=["a"]).expr
    prog = compile_program(expr, X, ("a",))
    ref = sp.lambdify((*X, T, sp.Symbol("a", real=True)), expr, modules="numpy")
    rng = np.random.default_rng(0)
    points = list(rng.uniform(-5, 5, size=(200, 3))) + [
        np.array([np.nan, 1.0, 0.5]), np.array([709.5, 2.0, 1.0]), np.array([710.2, 0.5, 1.0]),
        np.array([-710.2, 0.0, 1.0]), np.array([0.0, 0.0, 0.0])]
    stack = np.empty(len(prog.code) + 1)
    for x1, x2, t in points:
        with np.errstate(all="ignore"):
            value = complex(ref(x1, x2, t, 2.5))
        expected = value.real if value.imag == 0 else np.nan  # complex results: undefined
        got = evaluate(prog.code, prog.consts, np.array([x1, x2]), t, np.array([2.5]), stack)
        if np.isnan(expected):
            assert np.isnan(got), (text, x1, x2, t, got)
        else:
            assert got == pytest.approx(expected, rel=1e-12, abs=1e-12), (text, x1, x2, t)
