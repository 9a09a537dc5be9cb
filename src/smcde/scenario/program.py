"""Compiled expressions: a SymPy expression as a stack program for the compiled loop.

The closed-loop kernel must evaluate f(x, t; p) four times per RK4 step without
calling back into Python. Generating and compiling Numba code per expression
would cost a second or more of compilation for every new f and defeat Numba's
on-disk cache; instead each expression is translated once into a short postfix
program (opcodes and constants) that one cached, compiled interpreter runs. Any
f from the expression grammar then works at compiled speed with no compilation
at run time.

It lives in the model because the controller sample (:mod:`smcde.control.controller`)
evaluates f-hat itself, and the plant integration of the engine runs the same
program with the true parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from numba import config, njit, types
from numba.extending import overload

from ..errors import SmcdeError

__all__ = ["Program", "compile_program", "evaluate", "evaluate_times", "f_value",
           "constant_value", "constant_double", "GRID_BLOCK"]

# opcodes
CONST, STATE, TIME, PARAM, ADD, MUL, POW = 0, 1, 2, 3, 4, 5, 6
SIN, COS, TAN, ASIN, ACOS, ATAN, SINH, COSH, TANH, EXP, LOG, SQRT, ABS, SIGN = range(8, 22)
ATAN2, MIN, MAX, INV, HEAVISIDE = 22, 23, 24, 25, 26

#: Samples :func:`evaluate_times` runs one operation over: 1 where Numba would vectorise
#: the loops of math functions with Intel's SVML (other doubles than the C library's).
GRID_BLOCK = 1 if config.USING_SVML else 1024

_UNARY = {sp.sin: SIN, sp.cos: COS, sp.tan: TAN, sp.asin: ASIN, sp.acos: ACOS,
          sp.atan: ATAN, sp.sinh: SINH, sp.cosh: COSH, sp.tanh: TANH, sp.exp: EXP,
          sp.log: LOG, sp.Abs: ABS, sp.sign: SIGN}


@dataclass(frozen=True)
class Program:
    """A postfix program: ``code`` is (opcode, argument) pairs, ``consts`` the numbers.

    Attributes
    ----------
    code : ndarray of int64, shape (L, 2)
    consts : ndarray of float64

    The interpreter's stack needs at most ``len(code) + 1`` entries (every opcode
    pushes at most one value).
    """

    code: np.ndarray
    consts: np.ndarray


def compile_program(expr: sp.Expr, states: tuple[sp.Symbol, ...],
                    params: tuple[str, ...] = (), *, fold: bool = True) -> Program:
    """Translate ``expr`` over ``t``, the state symbols and parameters into a Program.

    Two rules keep the program's doubles those of the C the export prints (a C
    compiler may rewrite exact cases, ``pow(x, 2.0)`` as ``x*x``, and evaluates calls
    on constants itself, correctly rounded, where the C library need not be):
    ``b**2`` is ``b*b``, and with ``fold`` a sub-expression without symbols
    (``exp(2)``, ``sqrt(3)``, ``2*pi``) is one constant, its value computed by this
    program (:func:`constant_double`).

    Raises
    ------
    SmcdeError
        For an expression node outside the grammar (cannot happen for parsed input).
    """
    state_index = {s: i for i, s in enumerate(states)}
    param_index = {sp.Symbol(p, real=True): i for i, p in enumerate(params)}
    code: list[tuple[int, int]] = []
    consts: list[float] = []

    def push(op: int, arg: int = 0) -> None:
        code.append((op, arg))

    def emit(node: sp.Expr) -> None:
        if node.is_Number or node in (sp.pi, sp.E) or node.is_NumberSymbol:
            consts.append(float(node))
            push(CONST, len(consts) - 1)
        elif fold and not node.free_symbols:
            consts.append(constant_double(node))
            push(CONST, len(consts) - 1)
        elif node in state_index:
            push(STATE, state_index[node])
        elif node.is_Symbol and node.name == "t":
            push(TIME)
        elif node in param_index:
            push(PARAM, param_index[node])
        elif node.is_Add or node.is_Mul:
            args = node.args
            emit(args[0])
            for a in args[1:]:
                emit(a)
                push(ADD if node.is_Add else MUL)
        elif node.is_Pow:
            base, exponent = node.args
            if exponent == -1:
                emit(base)
                push(INV)
            elif exponent == 2:  # as a C compiler computes pow(b, 2.0): b*b
                emit(base)
                emit(base)
                push(MUL)
            elif exponent == sp.Rational(1, 2):
                emit(base)
                push(SQRT)
            else:
                emit(base)
                emit(exponent)
                push(POW)
        elif node.func in _UNARY:
            emit(node.args[0])
            push(_UNARY[node.func])
        elif node.func == sp.atan2:
            emit(node.args[0])
            emit(node.args[1])
            push(ATAN2)
        elif node.func == sp.Heaviside:  # in derivatives of y_d with min or max
            emit(node.args[0])
            emit(node.args[1] if len(node.args) > 1 else sp.S.Half)  # SymPy's H(0) = 1/2
            push(HEAVISIDE)
        elif node.func in (sp.Min, sp.Max):
            emit(node.args[0])
            for a in node.args[1:]:
                emit(a)
                push(MIN if node.func == sp.Min else MAX)
        else:
            raise SmcdeError(f"cannot compile the expression node {node.func.__name__} "
                             f"in {expr}")

    emit(sp.sympify(expr))
    return Program(code=np.array(code, dtype=np.int64).reshape(-1, 2),
                   consts=np.array(consts, dtype=np.float64))


@njit(cache=True, error_model="numpy", inline="always")
def _operate(op, a, b):
    """One operation of a Program on its operand a (and b, for the binary ones)."""
    if op == ADD:
        return a + b
    if op == MUL:
        return a * b
    if op == POW:
        return a ** b
    if op == INV:
        return 1.0 / a
    if op == SQRT:
        return math.sqrt(a) if a >= 0 else np.nan
    if op == SIN:
        return math.sin(a)
    if op == COS:
        return math.cos(a)
    if op == TAN:
        return math.tan(a)
    if op == ASIN:
        return math.asin(a) if abs(a) <= 1 else np.nan
    if op == ACOS:
        return math.acos(a) if abs(a) <= 1 else np.nan
    if op == ATAN:
        return math.atan(a)
    if op == SINH:
        return math.sinh(a)
    if op == COSH:
        return math.cosh(a)
    if op == TANH:
        return math.tanh(a)
    if op == EXP:
        return math.exp(a)
    if op == LOG:
        return math.log(a) if a > 0 else (-np.inf if a == 0 else np.nan)
    if op == ABS:
        return abs(a)
    if op == SIGN:
        return 1.0 if a > 0 else (-1.0 if a < 0 else (0.0 if a == 0 else np.nan))
    if op == ATAN2:
        return math.atan2(a, b)
    if op == MIN:  # NaN propagates, as in NumPy; min(a, b) as Numba's builtin computes it
        return a + b if (a != a or b != b) else (b if b < a else a)
    if op == MAX:
        return a + b if (a != a or b != b) else (b if b > a else a)
    if op == HEAVISIDE:  # as numpy.heaviside(a, b): NaN stays NaN
        return 1.0 if a > 0 else (0.0 if a < 0 else (b if a == 0 else np.nan))
    return np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _binary(op):
    return op == ADD or op == MUL or op == POW or op == ATAN2 or op == MIN or op == MAX \
        or op == HEAVISIDE


@njit(cache=True, error_model="numpy")
def evaluate(code, consts, x, t, params, stack):
    """Run a Program: f(x, t; params). ``stack`` has at least ``len(code) + 1`` entries."""
    top = -1
    for i in range(code.shape[0]):
        op = code[i, 0]
        if op == CONST:
            top += 1
            stack[top] = consts[code[i, 1]]
        elif op == STATE:
            top += 1
            stack[top] = x[code[i, 1]]
        elif op == TIME:
            top += 1
            stack[top] = t
        elif op == PARAM:
            top += 1
            stack[top] = params[code[i, 1]]
        elif _binary(op):
            top -= 1
            stack[top] = _operate(op, stack[top], stack[top + 1])
        else:
            stack[top] = _operate(op, stack[top], 0.0)
    return stack[0]


@njit(cache=True, error_model="numpy")
def evaluate_times(code, consts, t, block):
    """A Program of t only, run at every t[k]: the operations of :func:`evaluate` (and of
    the C the export prints), one operation at a time over ``block`` samples (1: one
    sample at a time, so that no loop is vectorised into a vector math library), so a
    table of y_d made here holds the doubles C computes."""
    count = t.shape[0]
    out = np.empty(count)
    stack = np.empty((code.shape[0] + 1, block))
    for start in range(0, count, block):
        size = min(block, count - start)
        top = -1
        for i in range(code.shape[0]):
            op = code[i, 0]
            # element loops, not slice assignments: those compile Numba's shape-error
            # formatting (seconds of the first call after installation)
            if op == CONST:
                top += 1
                value = consts[code[i, 1]]
                for j in range(size):
                    stack[top, j] = value
            elif op == TIME:
                top += 1
                for j in range(size):
                    stack[top, j] = t[start + j]
            elif op == STATE or op == PARAM:  # not in a program of t only
                top += 1
                for j in range(size):
                    stack[top, j] = np.nan
            elif _binary(op):
                top -= 1
                for j in range(size):
                    stack[top, j] = _operate(op, stack[top, j], stack[top + 1, j])
            else:
                for j in range(size):
                    stack[top, j] = _operate(op, stack[top, j], 0.0)
        for j in range(size):
            out[start + j] = stack[0, j]
    return out


def constant_double(expr: sp.Expr) -> float:
    """The double the program computes for an expression without symbols.

    Examples
    --------
    >>> constant_double(sp.sqrt(2)) == 2 ** 0.5
    True
    """
    program = compile_program(expr, (), fold=False)
    empty = np.empty(0)
    return float(evaluate(program.code, program.consts, empty, 0.0, empty,
                          np.empty(program.code.shape[0] + 1)))


def constant_value(program: Program) -> float | None:
    """The value of a program that is one constant (the paper's f = 0), else None."""
    code = program.code
    if code.shape[0] == 1 and code[0, 0] == CONST:
        return float(program.consts[code[0, 1]])
    return None


def f_value(f_const, code, consts, x, t, params, stack):
    """f(x, t; params): ``f_const`` when it is a number, else the program run."""
    return f_const if f_const is not None else evaluate(code, consts, x, t, params, stack)


@overload(f_value, inline="always")
def _f_value(f_const, code, consts, x, t, params, stack):
    # chosen by type when a loop is compiled: a constant f never types the interpreter
    if isinstance(f_const, (types.NoneType, types.Omitted)):
        return lambda f_const, code, consts, x, t, params, stack: \
            evaluate(code, consts, x, t, params, stack)
    return lambda f_const, code, consts, x, t, params, stack: f_const
