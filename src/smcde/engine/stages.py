"""One RK4 step of the plant for n = 1, 2, 3 with the state in local variables.

The closed-loop kernel's generic step (:mod:`smcde.engine.kernel`) keeps the state and
the four stages in slices of one work array, so LLVM must assume that every store may
change every later load, and reloads them. These steps compute the very operations of
:func:`smcde.engine.integrate.rk4_hold`, in its order, on scalars; the stage state is
written to ``xs`` only for f's stack program to read. Measured on the paper motor
(n = 2, 2000 variants on one core): 0.63 ms of CPU per variant against 0.84 ms for the
generic step. Orders above 3 take the generic step.
"""

from __future__ import annotations

from numba import njit

from ..scenario.program import f_value

__all__ = ["step_1", "step_2", "step_3", "SCALAR_ORDERS"]

#: orders with a step on scalars
SCALAR_ORDERS = 3


@njit(cache=True, error_model="numpy", inline="always")
def step_1(f_const, code, consts, p, stack, xs, tj, h, half, sixth, bu, d0, d1, d2, a):
    """x' = f + b u + d for n = 1: the new x_1."""
    xs[0] = a
    k1a = f_value(f_const, code, consts, xs, tj, p, stack) + bu + d0
    xs[0] = a + half * k1a
    k2a = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    xs[0] = a + half * k2a
    k3a = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    xs[0] = a + h * k3a
    k4a = f_value(f_const, code, consts, xs, tj + h, p, stack) + bu + d2
    return a + sixth * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)


@njit(cache=True, error_model="numpy", inline="always")
def step_2(f_const, code, consts, p, stack, xs, tj, h, half, sixth, bu, d0, d1, d2, a, b):
    """x_1' = x_2, x_2' = f + b u + d: the new (x_1, x_2)."""
    xs[0] = a
    xs[1] = b
    k1a = b
    k1b = f_value(f_const, code, consts, xs, tj, p, stack) + bu + d0
    sa = a + half * k1a
    sb = b + half * k1b
    xs[0] = sa
    xs[1] = sb
    k2a = sb
    k2b = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    sa = a + half * k2a
    sb = b + half * k2b
    xs[0] = sa
    xs[1] = sb
    k3a = sb
    k3b = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    sa = a + h * k3a
    sb = b + h * k3b
    xs[0] = sa
    xs[1] = sb
    k4a = sb
    k4b = f_value(f_const, code, consts, xs, tj + h, p, stack) + bu + d2
    return (a + sixth * (k1a + 2.0 * k2a + 2.0 * k3a + k4a),
            b + sixth * (k1b + 2.0 * k2b + 2.0 * k3b + k4b))


@njit(cache=True, error_model="numpy", inline="always")
def step_3(f_const, code, consts, p, stack, xs, tj, h, half, sixth, bu, d0, d1, d2, a, b, c):
    """x_1' = x_2, x_2' = x_3, x_3' = f + b u + d: the new (x_1, x_2, x_3)."""
    xs[0] = a
    xs[1] = b
    xs[2] = c
    k1a = b
    k1b = c
    k1c = f_value(f_const, code, consts, xs, tj, p, stack) + bu + d0
    sa = a + half * k1a
    sb = b + half * k1b
    sc = c + half * k1c
    xs[0] = sa
    xs[1] = sb
    xs[2] = sc
    k2a = sb
    k2b = sc
    k2c = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    sa = a + half * k2a
    sb = b + half * k2b
    sc = c + half * k2c
    xs[0] = sa
    xs[1] = sb
    xs[2] = sc
    k3a = sb
    k3b = sc
    k3c = f_value(f_const, code, consts, xs, tj + half, p, stack) + bu + d1
    sa = a + h * k3a
    sb = b + h * k3b
    sc = c + h * k3c
    xs[0] = sa
    xs[1] = sb
    xs[2] = sc
    k4a = sb
    k4b = sc
    k4c = f_value(f_const, code, consts, xs, tj + h, p, stack) + bu + d2
    return (a + sixth * (k1a + 2.0 * k2a + 2.0 * k3a + k4a),
            b + sixth * (k1b + 2.0 * k2b + 2.0 * k3b + k4b),
            c + sixth * (k1c + 2.0 * k2c + 2.0 * k3c + k4c))
