"""Stack programs with their operand loads fused into the operations, for the many-input loop.

A program of :mod:`smcde.scenario.program` pushes every operand (``STATE 2``, ``PARAM 0``)
as an instruction of its own before the operation that consumes it. The many-input loop
runs the definitions, f_i and b_ij at every RK4 stage and at every sample, so the
interpreter's dispatch is most of its time. :func:`fuse` rewrites a program as
instructions (form, op, source, argument) in which a load followed by an operation is one
instruction: a binary operation takes its right operand straight from the source
(``MUL`` of the top of the stack and ``x[2]``), a unary one its argument (``cos(x[2])``),
and two loads with the binary operation on them are one (``x[2] * p[0]``).
:func:`evaluate_fused` keeps the top of the stack in a register.

The arithmetic is that of :func:`smcde.scenario.program.evaluate` operation by operation
(the same :func:`~smcde.scenario.program._operate` on the same operands in the same
order): only where the operands are read from changes, so every result is the same
double (tested against :func:`~smcde.scenario.program.evaluate` on random programs).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..scenario.program import (
    ADD,
    ATAN2,
    CONST,
    HEAVISIDE,
    MAX,
    MIN,
    MUL,
    PARAM,
    POW,
    STATE,
    TIME,
    _operate,
)

__all__ = ["fuse", "fuse_table", "evaluate_fused", "definitions_fused", "matrix_fused",
           "LOAD", "BINARY", "BINARY_OPERAND", "UNARY", "UNARY_OPERAND", "PAIR"]

#: The forms of a fused instruction: push the operand; a binary operation on the two
#: top entries; a binary operation on the top entry and the operand; a unary operation
#: on the top entry; a unary operation on the operand (pushed).
#: PAIR: a load, then a binary operation on it and a second operand (push; a op b).
LOAD, BINARY, BINARY_OPERAND, UNARY, UNARY_OPERAND, PAIR = range(6)

_LOADS = (CONST, STATE, TIME, PARAM)
_BINARY_OPS = (ADD, MUL, POW, ATAN2, MIN, MAX, HEAVISIDE)


def fuse(code: np.ndarray) -> np.ndarray:
    """The fused instructions (L', 6) int64 of a program's ``code`` (L, 2): rows (form,
    op, source, argument, source 2, argument 2), a source the load's opcode (CONST,
    STATE, TIME, PARAM) and its argument the index; L' <= L. A load followed by a load
    and a binary operation is one PAIR (the first load's operand is a, the second's b).

    Examples
    --------
    >>> fuse(np.array([[STATE, 2], [PARAM, 0], [MUL, 0]])).tolist()
    [[5, 5, 1, 2, 3, 0]]
    >>> from smcde.scenario.program import COS
    >>> fuse(np.array([[STATE, 2], [COS, 0]])).tolist()
    [[4, 9, 1, 2, 0, 0]]
    """
    single: list[tuple[int, int, int, int]] = []
    i, count = 0, code.shape[0]
    while i < count:
        op, arg = int(code[i, 0]), int(code[i, 1])
        if op in _LOADS:
            if i + 1 < count and int(code[i + 1, 0]) not in _LOADS:
                nxt = int(code[i + 1, 0])
                form = BINARY_OPERAND if nxt in _BINARY_OPS else UNARY_OPERAND
                single.append((form, nxt, op, arg))
                i += 2
                continue
            single.append((LOAD, 0, op, arg))
        else:
            single.append((BINARY if op in _BINARY_OPS else UNARY, op, 0, 0))
        i += 1
    out: list[tuple[int, ...]] = []
    i = 0
    while i < len(single):
        row = single[i]
        if row[0] == LOAD and i + 1 < len(single) and single[i + 1][0] == BINARY_OPERAND:
            nxt = single[i + 1]
            out.append((PAIR, nxt[1], row[2], row[3], nxt[2], nxt[3]))
            i += 2
            continue
        out.append((*row, 0, 0))
        i += 1
    return np.array(out, dtype=np.int64).reshape(-1, 6)


def fuse_table(code: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every program of a code table (rows starts[q]:starts[q+1]) fused: (the fused
    table, its starts)."""
    parts, fused_starts = [], [0]
    for q in range(len(starts) - 1):
        part = fuse(code[starts[q]:starts[q + 1]])
        parts.append(part)
        fused_starts.append(fused_starts[-1] + part.shape[0])
    table = np.concatenate(parts) if parts else np.zeros((0, 6), dtype=np.int64)
    return (np.ascontiguousarray(table, dtype=np.int64),
            np.array(fused_starts, dtype=np.int64))


@njit(cache=True, error_model="numpy", inline="always")
def _operand(source, arg, consts, x, t, params):
    if source == STATE:
        return x[arg]
    if source == PARAM:
        return params[arg]
    if source == CONST:
        return consts[arg]
    return t


@njit(cache=True, error_model="numpy")
def _other(op, a, b):
    """_operate, not inlined: the rarer operations (sin, 1/a, ..) as one call."""
    return _operate(op, a, b)


@njit(cache=True, error_model="numpy", inline="always")
def _run(code, start, stop, consts, x, t, params, stack):
    """The interpreter (inlined into the functions below, which run without reference
    counting: the arrays are the caller's)."""
    top = -1  # the entries below the top; the top itself is ``acc``
    acc = 0.0
    for i in range(start, stop):
        form = code[i, 0]
        if form == LOAD:
            top += 1
            stack[top] = acc
            acc = _operand(code[i, 2], code[i, 3], consts, x, t, params)
            continue
        if form == PAIR:
            top += 1
            stack[top] = acc
            a = _operand(code[i, 2], code[i, 3], consts, x, t, params)
            b = _operand(code[i, 4], code[i, 5], consts, x, t, params)
        elif form == BINARY_OPERAND:
            a = acc
            b = _operand(code[i, 2], code[i, 3], consts, x, t, params)
        elif form == BINARY:
            a = stack[top]
            b = acc
            top -= 1
        elif form == UNARY_OPERAND:
            top += 1
            stack[top] = acc
            a = _operand(code[i, 2], code[i, 3], consts, x, t, params)
            b = 0.0
        else:
            a = acc
            b = 0.0
        op = code[i, 1]
        if op == MUL:  # the frequent operations here, the others in one call
            acc = a * b
        elif op == ADD:
            acc = a + b
        else:
            acc = _other(op, a, b)
    return acc


@njit(cache=True, error_model="numpy", _nrt=False)
def evaluate_fused(code, start, stop, consts, x, t, params, stack):
    """Run the fused program in rows start:stop of ``code``: f(x, t; params), the double
    :func:`~smcde.scenario.program.evaluate` computes for the unfused program.
    ``stack`` has at least as many entries as the program has rows."""
    return _run(code, start, stop, consts, x, t, params, stack)


@njit(cache=True, error_model="numpy", _nrt=False)
def definitions_fused(code, starts, count, consts, x, t, params, stack):
    """x[N + d] <- fused program d at (x, t; params), d = 0 .. count - 1, in order (x has
    N + count entries; each program reads the states and the definitions above it)."""
    base = x.shape[0] - count
    for d in range(count):
        x[base + d] = _run(code, starts[d], starts[d + 1], consts, x, t, params, stack)


@njit(cache=True, error_model="numpy", _nrt=False)
def matrix_fused(code, starts, first, consts, x, t, params, stack, out):
    """out[i, j] <- fused program ``first + i m + j`` at (x, t; params), out (m, m)."""
    m = out.shape[0]
    for i in range(m):
        for j in range(m):
            q = first + i * m + j
            out[i, j] = _run(code, starts[q], starts[q + 1], consts, x, t, params, stack)
