"""The RK4 integration of the plant (Eq. 1) under a held input.

:func:`rk4_hold` advances x_i' = x_{i+1}, x_n' = f(x, t; p) + b u + d(t) over one
hold interval with S classical RK4 steps, f run from its stack program and d taken
at the stage times from a precomputed table. :func:`open_loop` calls it once per
logged interval for a whole population of parameter sets (the identification
experiment and the output-error criterion). The closed-loop kernel performs the
same operations in the same order written out in its loop, because a call with
array arguments at every sample costs atomic reference counts (2.4 ms per
paper-motor run inline, 6.8-16 ms through a call, measured); a test replays a
closed-loop run through :func:`open_loop` and requires the same state bit for bit.

Stage-time table layout (``d_fine``): for hold interval i with S steps of size h,
entry ``base + 2 j + q`` holds d at t_i + j h + q h / 2 (q = 0, 1, 2), with
``base = 2 S i``; consecutive intervals share their end point.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..runtime.threads import current_kernel_threads
from ..scenario.program import CONST, evaluate

__all__ = ["rk4_hold", "open_loop", "open_loop_rows"]


@njit(cache=True, error_model="numpy")
def rk4_hold(x, bu, d_fine, base, d_scale, substeps, h, t0, code, consts, p, is_const,
             f_const, stack, k1, k2, k3, k4, xs):
    """Advance ``x`` in place over one hold interval of ``substeps`` RK4 steps.

    Parameters
    ----------
    x : ndarray, shape (n,)
        State at t0, overwritten with the state at t0 + substeps h.
    bu : float
        b u, held over the interval.
    d_fine, base, d_scale
        d at the stage times (see the module docstring), scaled by ``d_scale``.
    substeps, h, t0
        S, the step and the interval's start time.
    code, consts, p
        The stack program of f and its parameter vector.
    is_const, f_const
        f is the constant ``f_const`` (the interpreter is skipped).
    stack : ndarray
        Scratch for the interpreter, at least ``len(code) + 1``.
    k1, k2, k3, k4, xs : ndarray, shape (n,)
        Scratch for the stages and the stage state.
    """
    n = x.shape[0]
    half = h / 2
    sixth = h / 6
    for j in range(substeps):
        i0 = base + 2 * j
        d0 = d_scale * d_fine[i0]
        d1 = d_scale * d_fine[i0 + 1]
        d2 = d_scale * d_fine[i0 + 2]
        tj = t0 + j * h
        for i in range(n - 1):
            k1[i] = x[i + 1]
        fx = f_const if is_const else evaluate(code, consts, x, tj, p, stack)
        k1[n - 1] = fx + bu + d0
        for i in range(n):
            xs[i] = x[i] + half * k1[i]
        for i in range(n - 1):
            k2[i] = xs[i + 1]
        fx = f_const if is_const else evaluate(code, consts, xs, tj + half, p, stack)
        k2[n - 1] = fx + bu + d1
        for i in range(n):
            xs[i] = x[i] + half * k2[i]
        for i in range(n - 1):
            k3[i] = xs[i + 1]
        fx = f_const if is_const else evaluate(code, consts, xs, tj + half, p, stack)
        k3[n - 1] = fx + bu + d1
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        for i in range(n - 1):
            k4[i] = xs[i + 1]
        fx = f_const if is_const else evaluate(code, consts, xs, tj + h, p, stack)
        k4[n - 1] = fx + bu + d2
        for i in range(n):
            x[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def open_loop(code, consts, params, b, t, u, x0, substeps, sample_time, d_fine, out):
    """Integrate a population under a zero-order-held input; fills ``out``.

    The members are shared out to the batch threads (:mod:`smcde.runtime.threads`) in
    blocks, each integrated by the compiled :func:`open_loop_rows` without the GIL.

    Parameters
    ----------
    code, consts
        The stack program of f(x, t; p).
    params : ndarray, shape (P, k)
        Parameter vector of each member.
    b : ndarray, shape (P,)
    t, u : ndarray, shape (N,)
        Sample times and inputs; u[i] is held on [t_i, t_{i+1}).
    x0 : ndarray, shape (P, n)
    substeps : int
        RK4 steps per interval.
    sample_time : float
        For a uniform grid t_i = i Ts, Ts: the step is then Ts / S exactly as in the
        closed-loop kernel (t[i+1] - t[i] can differ from Ts in the last bit);
        0 takes each interval's own length.
    d_fine : ndarray, shape (2 S (N - 1) + 1,)
        d at the stage times of every interval (zeros for no disturbance).
    out : ndarray, shape (P, N, n)
        The state at every t_i.
    """
    members = x0.shape[0]
    threads = current_kernel_threads()
    if threads <= 1 or members <= 1:
        open_loop_rows(code, consts, params, b, t, u, x0, substeps, sample_time, d_fine, out,
                       0, members)
        return
    from concurrent.futures import ThreadPoolExecutor

    step = -(-members // (4 * threads))  # a few blocks per thread balance their loads
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(open_loop_rows, code, consts, params, b, t, u, x0, substeps,
                               sample_time, d_fine, out, s, min(s + step, members))
                   for s in range(0, members, step)]
        for future in futures:
            future.result()


@njit(cache=True, nogil=True, error_model="numpy")
def open_loop_rows(code, consts, params, b, t, u, x0, substeps, sample_time, d_fine, out,
                   start, stop):
    """Members ``start:stop`` of :func:`open_loop`, compiled, without the GIL."""
    n = x0.shape[1]
    count = t.shape[0]
    is_const = code.shape[0] == 1 and code[0, 0] == CONST
    f_const = consts[code[0, 1]] if is_const else 0.0
    for m in range(start, stop):
        x = x0[m].copy()
        stack = np.empty(code.shape[0] + 1)
        k1, k2, k3, k4, xs = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        p = params[m]
        for i in range(count):
            for j in range(n):
                out[m, i, j] = x[j]
            if i == count - 1:
                break
            h = sample_time / substeps if sample_time > 0 else (t[i + 1] - t[i]) / substeps
            rk4_hold(x, b[m] * u[i], d_fine, 2 * substeps * i, 1.0, substeps, h, t[i], code,
                     consts, p, is_const, f_const, stack, k1, k2, k3, k4, xs)
