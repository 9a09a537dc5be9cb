"""The compiled closed loop (Numba): one run, or a batch of variants in parallel.

One function, :func:`run`, is the sampled-data loop of Theorem 3.1 for every
caller: :func:`smcde.simulate` calls it with logging on, the batch kernel
:func:`run_batch` calls it for each variant (in parallel threads) with logging
off. Both accumulate the tracking metrics on the fly, so a batch needs memory for
its metrics only. Compiled functions are cached on disk (``cache=True``): a new
process loads them instead of compiling.

Per sample k (t_k = k Ts): e, s and v = M / b_hat (Eq. 14) from x(t_k) and
lambda(t_k); u = sat(v); delta_u = u - v; then ``substeps`` RK4 steps of Eq. 1 with
u held and d(t) taken at the stage times from ``d_fine`` (spacing h/2); and the
exact zero-order-hold step lambda <- Phi lambda + Gamma b_hat delta_u (Eq. 11).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .program import CONST, evaluate

__all__ = ["run", "run_batch", "control_law", "SWITCHING_CODES", "METRIC_FIELDS"]

#: Switching function codes of the kernel.
SWITCHING_CODES = {"sign": 0, "sat": 1, "tanh": 2}

#: Layout of the metrics vector the kernel fills.
METRIC_FIELDS = ("sum_sq", "max_abs", "sum_sq_half", "max_abs_half", "count_half",
                 "last_outside", "saturated", "total_variation", "max_abs_lambda_1",
                 "samples", "diverged_at")
_SUM_SQ, _MAX_ABS, _SUM_SQ_H, _MAX_ABS_H, _COUNT_H, _LAST_OUT, _SAT, _TV, _LAM1, _SAMPLES, \
    _DIVERGED = range(11)


@njit(cache=True, error_model="numpy")
def switching(kind, s, phi):
    """sw(s): 0 sign, 1 sat(s / phi), 2 tanh(s / phi)."""
    if kind == 0:
        return 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    if kind == 1:
        q = s / phi
        return 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
    return math.tanh(s / phi)


@njit(cache=True, error_model="numpy")
def control_law(x, yd, kk, lam, c, rows, eta, k, kind, phi, b_hat, f_hat):
    """e, s (Eq. 2) and v = M / b_hat (Eq. 14) at sample ``kk``.

    Row ``kk`` of ``yd`` holds y_d^(0..n) (the whole table is passed, not a row
    view: creating a view of an array shared by parallel threads updates its
    reference count atomically at every sample); ``rows`` the first rows of
    A^0..A^n; ``f_hat`` the controller's f(x, t) at this sample.
    """
    n = x.shape[0]
    s = 0.0
    e0 = 0.0
    lower = 0.0
    for i in range(n):
        lam1 = 0.0
        for j in range(n):
            lam1 += rows[i, j] * lam[j]
        ei = x[i] - yd[kk, i] - lam1
        if i == 0:
            e0 = ei
        else:
            lower += c[i - 1] * ei
        s += c[i] * ei
    lam1_n = 0.0
    for j in range(n):
        lam1_n += rows[n, j] * lam[j]
    big_m = -lower + yd[kk, n] + lam1_n - f_hat - eta * switching(kind, s, phi) - k * s
    return e0, s, big_m / b_hat


@njit(cache=True, error_model="numpy")
def run(x0, b, b_hat, u_min, u_max, eta, k, c, rows, phi_m, gamma, kind, phi_bl, yd,
        d_fine, d_scale, ts, substeps, limit, code, consts, p_true, p_hat, mu,
        log, out_x, out_lam, out_sig, metrics, final):
    """One closed-loop run; fills ``metrics`` (see METRIC_FIELDS) and ``final``.

    Returns 0 on success, 1 if the state left ``limit`` or became non-finite
    (``final`` then holds that state, ``metrics[diverged_at]`` the time).
    With ``log`` true, row k of ``out_x`` and ``out_lam``, and column k of
    ``out_sig`` (rows e, s, v, u, delta_u), are written for every sample.
    """
    n = x0.shape[0]
    count = yd.shape[0]
    x = x0.copy()
    lam = np.zeros(n)
    lam_new = np.zeros(n)
    stack = np.empty(code.shape[0] + 1)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = np.empty(n)
    h = ts / substeps
    half = h / 2
    sixth = h / 6
    t_half = (count - 1) * ts / 2
    # a constant f (the paper's f = 0) skips the interpreter
    is_const = code.shape[0] == 1 and code[0, 0] == CONST
    f_const = consts[code[0, 1]] if is_const else 0.0
    # metrics accumulate in locals and are stored once at the end: writing them into
    # the shared metrics array every sample made parallel threads contend for cache lines
    sum_sq = max_abs = sum_sq_h = max_abs_h = count_h = saturated = tv = lam1_max = 0.0
    last_out = -1.0
    samples = 0.0
    diverged_at = np.nan
    u_prev = 0.0
    status = 0
    for kk in range(count):
        tk = kk * ts
        f_hat = f_const if is_const else evaluate(code, consts, x, tk, p_hat, stack)
        e0, s, v = control_law(x, yd, kk, lam, c, rows, eta, k, kind, phi_bl, b_hat, f_hat)
        u = u_max if v > u_max else (u_min if v < u_min else v)
        du = u - v
        if log:
            for i in range(n):
                out_x[kk, i] = x[i]
                out_lam[kk, i] = lam[i]
            out_sig[0, kk] = e0
            out_sig[1, kk] = s
            out_sig[2, kk] = v
            out_sig[3, kk] = u
            out_sig[4, kk] = du
        err = x[0] - yd[kk, 0]
        a = abs(err)
        sum_sq += err * err
        max_abs = max(max_abs, a)
        if tk >= t_half:
            sum_sq_h += err * err
            max_abs_h = max(max_abs_h, a)
            count_h += 1.0
        if a > mu:
            last_out = kk
        if v > u_max or v < u_min:
            saturated += 1.0
        if kk > 0:
            tv += abs(u - u_prev)
        u_prev = u
        lam1_max = max(lam1_max, abs(lam[0]))
        samples = kk + 1.0
        if kk == count - 1:
            break
        bu = b * u
        for j in range(substeps):
            i0 = 2 * (kk * substeps + j)
            d0 = d_scale * d_fine[i0]
            d1 = d_scale * d_fine[i0 + 1]
            d2 = d_scale * d_fine[i0 + 2]
            tj = (kk * substeps + j) * h
            # RK4 stages; x_i' = x_{i+1}, x_n' = f + b u + d (f evaluated in-line: a
            # helper taking arrays costs reference counting on every call)
            for i in range(n - 1):
                k1[i] = x[i + 1]
            fx = f_const if is_const else evaluate(code, consts, x, tj, p_true, stack)
            k1[n - 1] = fx + bu + d0
            for i in range(n):
                xs[i] = x[i] + half * k1[i]
            for i in range(n - 1):
                k2[i] = xs[i + 1]
            fx = f_const if is_const else evaluate(code, consts, xs, tj + half, p_true, stack)
            k2[n - 1] = fx + bu + d1
            for i in range(n):
                xs[i] = x[i] + half * k2[i]
            for i in range(n - 1):
                k3[i] = xs[i + 1]
            fx = f_const if is_const else evaluate(code, consts, xs, tj + half, p_true, stack)
            k3[n - 1] = fx + bu + d1
            for i in range(n):
                xs[i] = x[i] + h * k3[i]
            for i in range(n - 1):
                k4[i] = xs[i + 1]
            fx = f_const if is_const else evaluate(code, consts, xs, tj + h, p_true, stack)
            k4[n - 1] = fx + bu + d2
            for i in range(n):
                x[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        drive = b_hat * du
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += phi_m[i, j] * lam[j]
            lam_new[i] = acc + gamma[i] * drive
        for i in range(n):
            lam[i] = lam_new[i]
        for i in range(n):
            if not abs(x[i]) <= limit:
                status = 1
        if status:
            diverged_at = (kk + 1) * ts
            break
    metrics[_SUM_SQ] = sum_sq
    metrics[_MAX_ABS] = max_abs
    metrics[_SUM_SQ_H] = sum_sq_h
    metrics[_MAX_ABS_H] = max_abs_h
    metrics[_COUNT_H] = count_h
    metrics[_LAST_OUT] = last_out
    metrics[_SAT] = saturated
    metrics[_TV] = tv
    metrics[_LAM1] = lam1_max
    metrics[_SAMPLES] = samples
    metrics[_DIVERGED] = diverged_at
    for i in range(n):
        final[i] = x[i]
    return status


@njit(cache=True, parallel=True, error_model="numpy")
def run_batch(x0, b, b_hat, u_min, u_max, eta, k, c, rows, phi_m, gamma, kind, phi_bl, yd,
              d_fine, d_scale, ts, substeps, limit, code, consts, p_true, p_hat, mu,
              metrics, final, status):
    """:func:`run` for every row of the per-variant arrays, in parallel threads."""
    count = b.shape[0]
    n = x0.shape[1]
    for i in prange(count):
        empty2 = np.empty((0, n))
        empty5 = np.empty((5, 0))
        status[i] = run(x0[i], b[i], b_hat[i], u_min[i], u_max[i], eta[i], k[i], c[i],
                        rows[i], phi_m[i], gamma[i], kind, phi_bl[i], yd, d_fine, d_scale[i],
                        ts, substeps, limit, code, consts, p_true, p_hat, mu, False, empty2,
                        empty2, empty5, metrics[i], final[i])
