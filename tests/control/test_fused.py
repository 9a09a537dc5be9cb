"""The fused programs of the many-input loop compute the doubles of the unfused ones."""

from __future__ import annotations

import numpy as np
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from smcde.control.fused import (
    BINARY,
    BINARY_OPERAND,
    LOAD,
    PAIR,
    UNARY,
    UNARY_OPERAND,
    evaluate_fused,
    fuse,
    fuse_table,
)
from smcde.scenario.program import compile_program, evaluate

X = sp.symbols("x1:4", real=True)
P = ("a", "b")
_PARAMS = tuple(sp.Symbol(p, real=True) for p in P)
_LEAVES = [*X, *_PARAMS, sp.Symbol("t", real=True), sp.Integer(2), sp.Rational(3, 7),
           sp.Float(0.3)]
_UNARY = [sp.sin, sp.cos, sp.exp, sp.tanh, sp.atan, sp.Abs, sp.sqrt, sp.log]


def _expressions():
    leaf = st.sampled_from(_LEAVES)

    def extend(inner):
        return st.one_of(
            st.tuples(st.sampled_from(_UNARY), inner).map(lambda p: p[0](p[1])),
            st.tuples(inner, inner).map(lambda p: p[0] + p[1]),
            st.tuples(inner, inner).map(lambda p: p[0] * p[1]),
            st.tuples(inner, inner).map(lambda p: p[0] / (1 + p[1] ** 2)),
            st.tuples(inner, inner).map(lambda p: p[0] ** 2 - p[1] ** 3),
            st.tuples(inner, inner).map(lambda p: sp.Min(p[0], p[1]) + sp.atan2(p[1], p[0])))
    return st.recursive(leaf, extend, max_leaves=12)


def _same(a: float, b: float) -> bool:
    return (np.isnan(a) and np.isnan(b)) or a == b


@settings(max_examples=150, deadline=None)
@given(_expressions(), st.lists(st.floats(-3, 3), min_size=6, max_size=6))
def test_fused_program_is_the_program_bit_for_bit(expr, values):
    program = compile_program(expr, X, P)
    fused = fuse(program.code)
    assert fused.shape[0] <= program.code.shape[0]
    x, params, t = np.array(values[:3]), np.array(values[3:5]), values[5]
    stack = np.empty(program.code.shape[0] + 1)
    expected = evaluate(program.code, program.consts, x, t, params, stack)
    got = evaluate_fused(fused, 0, fused.shape[0], program.consts, x, t, params,
                         np.empty(program.code.shape[0] + 1))
    assert _same(float(got), float(expected)), (expr, got, expected)


def test_fuse_forms():
    # x1 * cos(a) + 2, written out: STATE, PARAM, COS, MUL, CONST, ADD (SymPy's order)
    code = compile_program(2 + X[0] * sp.cos(_PARAMS[0]), X, P).code
    forms = fuse(code)[:, 0].tolist()
    assert set(forms) <= {LOAD, BINARY, BINARY_OPERAND, UNARY, UNARY_OPERAND, PAIR}
    assert len(forms) < code.shape[0]
    # a lone load stays a load
    assert fuse(compile_program(X[1], X, P).code).tolist() == [[LOAD, 0, 1, 1, 0, 0]]


def test_fuse_table_keeps_the_programs_apart():
    programs = [compile_program(e, X, P) for e in (X[0] * X[1], sp.sin(X[2]), 3 * X[0] + 1)]
    code = np.concatenate([p.code for p in programs])
    starts = np.cumsum([0] + [p.code.shape[0] for p in programs])
    table, fused_starts = fuse_table(code, starts)
    x, params = np.array([0.7, -1.3, 2.1]), np.array([0.0, 0.0])
    for q, p in enumerate(programs):
        got = evaluate_fused(table, fused_starts[q], fused_starts[q + 1], p.consts, x, 0.0,
                             params, np.empty(8))
        assert got == evaluate(p.code, p.consts, x, 0.0, params, np.empty(8))
