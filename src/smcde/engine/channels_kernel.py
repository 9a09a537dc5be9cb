"""The compiled closed loop of a square multi-input plant (Numba).

The sampling conventions of :mod:`smcde.engine.kernel`: per sample k (t_k = k Ts) the
controller sample (:func:`smcde.control.channels.channels_sample`) from x(t_k), then
``substeps`` classical RK4 steps of

    x_q' = x_{q+1} inside channel i's block,  y_i^(n_i)' = f_i(x, t) + (B(x) u)_i + d_i(t),

with u held (zero-order hold) and d_i taken at the RK4 stage times (``d_fine``). B is
evaluated at every stage state (it may depend on x); (B u)_i is summed from its first
term, and the last row of a block is f_i + (B u)_i + d_i in that order, the operations of
the single-input steps (:mod:`smcde.engine.stages`), so a one-channel plant integrates to
the same doubles.

Accumulated per channel, in the layout of :data:`smcde.engine.kernel.ACCUMULATORS` (one
row per channel; ``saturated`` and ``total_variation`` are those of input i, the input of
channel i), so :func:`smcde.engine.summary.summarize` turns each row into the
single-input metrics.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from ..control.channels import RCOND_MIN, channels_sample, definitions_into, input_matrix
from ..control.fused import evaluate_fused
from .kernel import ACCUMULATORS

__all__ = ["ChannelsShared", "run_channels", "channels_work_length", "STATUS_DIVERGED",
           "STATUS_SINGULAR", "plant_derivative"]

#: ``run_channels`` return values besides 0 (success)
STATUS_DIVERGED, STATUS_SINGULAR = 1, 2

#: What the loop takes besides the controller: ``yd`` (m, N, n_max + 1), ``d_fine``
#: (m, 2 S (N - 1) + 1), ``substeps`` S, ``limit`` the state limit, ``mu`` (m,), ``x0``
#: (N_x,), ``p_true`` (P,) the plant's parameters.
ChannelsShared = namedtuple("ChannelsShared", ["yd", "d_fine", "substeps", "limit", "mu",
                                               "x0", "p_true"])

_SUM_SQ, _MAX_ABS, _SUM_SQ_H, _MAX_ABS_H, _COUNT_H, _LAST_OUT, _SAT, _TV, _LAM1, _SAMPLES, \
    _DIVERGED = range(len(ACCUMULATORS))


def channels_work_length(states: int, m: int, n_max: int, longest: int,
                         definitions: int = 0) -> int:
    """Length of the work array: x and the stage state (N_x + D each: the definitions
    after the states), k1..k4 (N_x each), z (N_x + 2 m), e, s, sigma, w, v, u, du,
    u_{k-1}, (B u) (m each), B_hat, its LU, B (m^2 each), the solve's column (2 m),
    Eq. 11's scratch (n_max) and the stack (``longest`` + 1)."""
    return 6 * states + 2 * definitions + (states + 2 * m) + 9 * m + 3 * m * m + 2 * m + \
        n_max + longest + 1


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def run_channels(shared, config, ctl, log, out_x, out_lam, out_e, out_s, out_v, out_u, out_du,
                 accumulators, final, perm, work):
    """One run; fills ``accumulators`` (m, len(ACCUMULATORS)) and ``final`` (N_x,).

    Returns 0 on success; :data:`STATUS_DIVERGED` if the state left ``shared.limit`` or
    became non-finite (``final`` holds it, every row's ``diverged_at`` the time);
    :data:`STATUS_SINGULAR` if B_hat(x_k) had rcond below
    :data:`~smcde.control.channels.RCOND_MIN` (``final`` holds x(t_k), ``diverged_at``
    t_k, and ``accumulators[0, samples]`` rcond). With ``log`` true, row k of ``out_x``,
    ``out_lam`` (N_x: lambda_i blocks in the order of x) and ``out_e`` .. ``out_du``
    ((N, m)) are written for every sample. ``perm`` (m,) int64 and ``work``
    (:func:`channels_work_length`) are work space.
    """
    yd, d_fine = shared.yd, shared.d_fine
    substeps, limit, mu, p_true = shared.substeps, shared.limit, shared.mu, shared.p_true
    order, offsets, z_offsets = config.order, config.offsets, config.z_offsets
    ts = config.ts
    nx = shared.x0.shape[0]
    m = order.shape[0]
    count = yd.shape[1]
    ne = nx + config.definitions  # the states, then the definitions
    x, xs = work[:ne], work[ne:2 * ne]
    at = 2 * ne
    k1, k2, k3, k4 = work[at:at + nx], work[at + nx:at + 2 * nx], \
        work[at + 2 * nx:at + 3 * nx], work[at + 3 * nx:at + 4 * nx]
    at += 4 * nx
    zsize = nx + 2 * m
    z = work[at:at + zsize]
    at += zsize
    e, s, sigma, w = work[at:at + m], work[at + m:at + 2 * m], work[at + 2 * m:at + 3 * m], \
        work[at + 3 * m:at + 4 * m]
    v, u, du, u_prev = work[at + 4 * m:at + 5 * m], work[at + 5 * m:at + 6 * m], \
        work[at + 6 * m:at + 7 * m], work[at + 7 * m:at + 8 * m]
    bu = work[at + 8 * m:at + 9 * m]
    at += 9 * m
    mm = m * m
    b_hat = work[at:at + mm].reshape((m, m))
    lu = work[at + mm:at + 2 * mm].reshape((m, m))
    b_true = work[at + 2 * mm:at + 3 * mm].reshape((m, m))
    at += 3 * mm
    column = work[at:at + 2 * m]
    at += 2 * m
    n_max = ctl.gamma.shape[1]
    scratch = work[at:at + n_max]
    stack = work[at + n_max:]
    for j in range(nx):
        x[j] = shared.x0[j]
    for j in range(zsize):
        z[j] = 0.0
    for i in range(m):
        for q in range(accumulators.shape[1]):
            accumulators[i, q] = 0.0
        accumulators[i, _LAST_OUT] = -1.0
        accumulators[i, _DIVERGED] = np.nan
        u_prev[i] = 0.0
    h = ts / substeps
    half = h / 2
    sixth = h / 6
    t_half = (count - 1) * ts / 2
    status = 0
    for k in range(count):
        tk = k * ts
        if log:  # the states at t_k, before the sample advances them
            for j in range(nx):
                out_x[k, j] = x[j]
            for i in range(m):
                for q in range(order[i]):
                    out_lam[k, offsets[i] + q] = z[z_offsets[i] + q]
        for i in range(m):
            a = abs(z[z_offsets[i]])
            if a > accumulators[i, _LAM1]:
                accumulators[i, _LAM1] = a
        rcond = channels_sample(config, ctl, tk, yd, k, x, z, e, s, sigma, w, v, u, du, b_hat,
                                lu, perm, column, scratch, stack)
        if not rcond >= RCOND_MIN:
            for j in range(nx):
                final[j] = x[j]
            for i in range(m):
                accumulators[i, _DIVERGED] = tk
            accumulators[0, _SAMPLES] = rcond
            return STATUS_SINGULAR
        if log:
            for i in range(m):
                out_e[k, i] = e[i]
                out_s[k, i] = s[i]
                out_v[k, i] = v[i]
                out_u[k, i] = u[i]
                out_du[k, i] = du[i]
        for i in range(m):
            err = x[offsets[i]] - yd[i, k, 0]
            a = abs(err)
            acc = accumulators[i]
            acc[_SUM_SQ] += err * err
            acc[_MAX_ABS] = a if a > acc[_MAX_ABS] else acc[_MAX_ABS]
            if tk >= t_half:
                acc[_SUM_SQ_H] += err * err
                acc[_MAX_ABS_H] = a if a > acc[_MAX_ABS_H] else acc[_MAX_ABS_H]
                acc[_COUNT_H] += 1.0
            if a > mu[i]:
                acc[_LAST_OUT] = k
            if v[i] > ctl.u_max[i] or v[i] < ctl.u_min[i]:
                acc[_SAT] += 1.0
            if k > 0:
                acc[_TV] += abs(u[i] - u_prev[i])
            u_prev[i] = u[i]
            acc[_SAMPLES] = k + 1.0
        if k == count - 1:
            break
        for j in range(substeps):
            i0 = 2 * k * substeps + 2 * j
            tj = tk + j * h
            plant_derivative(config, p_true, x, tj, u, d_fine, i0, b_true, bu, stack, k1)
            for q in range(nx):
                xs[q] = x[q] + half * k1[q]
            plant_derivative(config, p_true, xs, tj + half, u, d_fine, i0 + 1, b_true, bu, stack,
                        k2)
            for q in range(nx):
                xs[q] = x[q] + half * k2[q]
            plant_derivative(config, p_true, xs, tj + half, u, d_fine, i0 + 1, b_true, bu, stack,
                        k3)
            for q in range(nx):
                xs[q] = x[q] + h * k3[q]
            plant_derivative(config, p_true, xs, tj + h, u, d_fine, i0 + 2, b_true, bu, stack, k4)
            for q in range(nx):
                x[q] = x[q] + sixth * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        for r in range(nx):
            if not abs(x[r]) <= limit:
                status = STATUS_DIVERGED
        if status:
            for i in range(m):
                accumulators[i, _DIVERGED] = (k + 1) * ts
            break
    for r in range(nx):
        final[r] = x[r]
    return status


@njit(cache=True, error_model="numpy", inline="always")
def plant_derivative(config, p_true, x, t, u, d_fine, stage, b, bu, stack, out):
    """out <- x' at (x, t) with u held: the chains, and f_i + (B(x) u)_i + d_i (x has room
    for the definitions after the states; they are computed here, at the true values)."""
    code, consts, starts = config.fused, config.consts, config.fused_starts
    order, offsets, first = config.order, config.offsets, config.definitions
    m = order.shape[0]
    definitions_into(code, consts, starts, first, x, t, p_true, stack)
    input_matrix(code, consts, starts, first + m, x, t, p_true, stack, b)
    for i in range(m):
        total = b[i, 0] * u[0]
        for j in range(1, m):
            total += b[i, j] * u[j]
        bu[i] = total
    for i in range(m):
        o = offsets[i]
        n = order[i]
        for q in range(n - 1):
            out[o + q] = x[o + q + 1]
        q = first + i
        fx = evaluate_fused(code, starts[q], starts[q + 1], consts, x, t, p_true, stack)
        out[o + n - 1] = fx + bu[i] + d_fine[i, stage]
