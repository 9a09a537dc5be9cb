"""The compiled closed loop (Numba): one run, or a batch of variants on several threads.

One function, :func:`run`, is the sampled-data loop of Theorem 3.1 for every
caller: a single run is variant 0 of a batch of one, with logging on; a batch
(:func:`run_batch`) calls it for each variant with logging off, through the compiled
:func:`run_rows`, which releases the GIL so that Python threads share the rows. Both
accumulate the tracking metrics on the fly (see :data:`ACCUMULATORS`), so a batch
needs memory for its metrics only, and :mod:`smcde.engine.metrics` turns the
accumulators into the same metrics for single runs and batches. Compiled functions
are cached on disk (``cache=True``): a new process loads them instead of compiling.

What is compiled is what a call needs: a single run compiles :func:`run` only (a
batch adds the small :func:`run_rows` loop around it: no parallel kernel, whose
compilation took about 10 s), and a constant f (``Shared.f_const``
a float) compiles a loop without the interpreter of :mod:`smcde.scenario.program`, the
typing of which is a fifth of the first compilation (``f_const`` None compiles the
loop that runs it; each is compiled once per installation, when first needed).

Per sample k (t_k = k Ts): the controller sample
(:func:`smcde.control.controller.controller_sample`, through its array-argument form
``sample``: e, s, v of Eq. 14 or
super-twisting from x(t_k) and the controller's states lambda, w, xi; u = sat(v);
delta_u = u - v; the states advanced by Eq. 11 and the rules of
:mod:`smcde.control.laws`), then ``substeps`` RK4 steps of Eq. 1 with u held (the
operations of :func:`smcde.engine.integrate.rk4_hold`, written out).

The inputs come in two named tuples, built in one place
(:func:`smcde.engine.inputs.loop_inputs`):

``Shared`` (the same for every variant)
    ``yd`` (N, n+1) y_d^(0..n) at t_k (the tracking metrics' reference);
    ``reference_input`` what the controller sample reads: ``yd`` itself, or with
    ``reference.source = "command"`` the command samples (N, 1), which the sample's
    reference filter turns into the same y_d^(0..n) (``ref_filter``); ``d_fine``
    (2 S (N-1) + 1,) d at the RK4
    stage times; ``substeps`` S; ``limit`` the state limit; ``mu`` the accuracy of
    Section 2; ``sensor_delay`` (samples) and ``sensor_model`` (None: the measurement is
    the state itself, and a run without a sensor model compiles none; else True)
    of ``[sensor]`` (:mod:`smcde.control.sensor`); ``actuator`` (alpha, r h, delta, active)
    of ``[actuator]`` (:mod:`smcde.engine.actuator`); ``z_size`` and
    ``scratch_size`` the lengths of the controller state and work space
    (:func:`smcde.control.controller.state_size`, ``scratch_size``); and the fields of
    :class:`~smcde.control.controller.ControllerConfig`: ``law``, ``comp``, ``switching`` the
    codes (fixed for a batch), ``ts`` Ts, ``code``, ``consts`` the stack program of f
    (:mod:`smcde.scenario.program`; the plant runs it with the true parameters),
    ``f_const`` the value of f when it is a constant (the paper's f = 0), else None,
    and the observer's settings. (Flat: the controller's fields are gathered into a
    ControllerConfig inside the loop.)
``Variants`` (one row per variant, leading axis B)
    ``x0`` (B, n); ``b``, ``d_scale`` (multiplies d) (B,); ``p_true`` (B, P) the true
    parameters of f; ``noise_std``, ``quantization``, ``bias`` (B, m) of the sensor and
    ``noise_key`` (B,) uint64, each variant's noise stream; and the fields of
    :class:`~smcde.control.controller.ControllerRow` with a leading axis B:
    ``b_hat``, ``u_min``, ``u_max``, ``eta``, ``k``, ``phi_bl`` (boundary layer),
    ``k1``, ``k2``, ``k_aw``, ``deadzone``, ``aux_gain``, ``aux_threshold`` (B,);
    ``c`` (B, n); ``rows`` (B, n+1, n) first rows of A^0..A^n; ``phi_m`` (B, n, n),
    ``gamma`` (B, n) the ZOH step of Eq. 11; ``p_hat`` (B, P) the controller's
    parameters of f; the observer's ``obs_gain`` (B, n), ``obs_lipschitz``, ``obs_q``
    (B,), ``obs_r`` (B, m), ``obs_p0`` (B, n+1).
"""

from __future__ import annotations

from collections import namedtuple
from functools import partial

import numpy as np
from numba import njit

from ..control.controller import (
    ControllerConfig,
    ControllerRow,
    controller_config_of,
    controller_row,
    controller_sample,
)
from ..control.sensor import measure
from ..runtime.threads import LONG_WORK, run_tasks
from ..scenario.program import f_value
from .actuator import actuate, applied
from .stages import SCALAR_ORDERS, step_1, step_2, step_3

__all__ = ["Shared", "Variants", "run", "run_rows", "run_batch", "rows_per_task",
           "work_length",
           "ACCUMULATORS", "SIGNALS"]

Shared = namedtuple("Shared", ["yd", "reference_input", "d_fine", "substeps", "limit", "mu",
                               "sensor_delay",
                               "sensor_model", "actuator", "z_size", "scratch_size",
                               *ControllerConfig._fields])
Variants = namedtuple("Variants", ["x0", "b", "d_scale", "p_true", "noise_std", "quantization",
                                   "bias", "noise_key", *ControllerRow._fields])

#: Layout of the accumulator vector the kernel fills per run: sums and maxima of
#: the tracking error y - y_d over the run and its second half (t_k >= t_final / 2),
#: the last sample outside mu (-1: none), samples with v outside the limits, the
#: total variation of u, max |lambda_1|, samples run, and the divergence time (NaN).
ACCUMULATORS = ("sum_sq", "max_abs", "sum_sq_half", "max_abs_half", "count_half",
                "last_outside", "saturated", "total_variation", "max_abs_lambda_1",
                "samples", "diverged_at")
_SUM_SQ, _MAX_ABS, _SUM_SQ_H, _MAX_ABS_H, _COUNT_H, _LAST_OUT, _SAT, _TV, _LAM1, _SAMPLES, \
    _DIVERGED = range(11)

#: Rows of the logged signal table ``out_sig`` (shape (7, N)): w is the super-twisting
#: integral, xi the ``chen-ge-ren`` state (0 when unused).
SIGNALS = ("e", "s", "v", "u", "delta_u", "w", "xi")


def work_length(shared) -> int:
    """Length of :func:`run`'s work array for the problem of ``shared``.

    Its layout, in order: x, k1..k4 and the RK4 stage state, x_hat (n each); the
    controller state z (``z_size``); the controller's scratch (``scratch_size``); the
    measurement (m); the sensor's delay ring ((delay + 1) m); the interpreter's stack
    (the longer program of f and df/dx, plus one).
    """
    n = shared.yd.shape[1] - 1
    m = shared.measured.shape[0]
    longest = max(shared.code.shape[0], shared.jac_code.shape[0])
    return 7 * n + shared.z_size + shared.scratch_size + (shared.sensor_delay + 2) * m + longest + 1


@njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def run(shared, variants, i, log, out_x, out_lam, out_sig, out_meas, out_xhat, accumulators,
        final, work):
    """Variant ``i`` of ``variants``; fills ``accumulators`` (see ACCUMULATORS) and ``final``.

    Returns 0 on success, 1 if the state left ``shared.limit`` or became non-finite
    (``final`` then holds that state, ``accumulators[diverged_at]`` the time). With ``log``
    true, row k of ``out_x``, ``out_lam``, ``out_meas`` (the measurement) and
    ``out_xhat`` (the state the law used), and column k of ``out_sig`` (rows SIGNALS),
    are written for every sample. ``work`` ((:func:`work_length`,)) is its work space,
    overwritten.

    Compiled without Numba's reference counting (``_nrt=False``; it allocates
    nothing). With it, every array bound at a sample (each argument of an inlined
    helper, the arrays of the tuples ``config`` and ``controller`` included) updated its reference
    count atomically at every sample whenever LLVM's pruning could not prove the pair
    redundant, which depended on the shape of the whole loop: 1.7 against 0.67 ms per
    paper-motor run once the controller became one inlined sample (measured; 6
    increments and 7 decrements were left inside the loop's LLVM IR).
    """
    x0 = variants.x0[i]
    n = x0.shape[0]
    yd, d_fine, code, consts = shared.yd, shared.d_fine, shared.code, shared.consts
    reference_input = shared.reference_input
    ts, substeps, limit, mu = shared.ts, shared.substeps, shared.limit, shared.mu
    b, d_scale, p_true = variants.b[i], variants.d_scale[i], variants.p_true[i]
    config = controller_config_of(shared)
    controller = controller_row(variants, i)
    f_const = shared.f_const
    count = yd.shape[0]
    m = config.measured.shape[0]
    size = shared.z_size
    x, k1, k2, k3, k4, xs, xhat = work[:n], work[n:2 * n], work[2 * n:3 * n], \
        work[3 * n:4 * n], work[4 * n:5 * n], work[5 * n:6 * n], work[6 * n:7 * n]
    at = 7 * n  # the layout of work_length
    z = work[at:at + size]
    at += size
    scratch = work[at:at + shared.scratch_size]
    at += shared.scratch_size
    meas = work[at:at + m]
    at += m
    ring = work[at:at + (shared.sensor_delay + 1) * m]
    stack = work[at + (shared.sensor_delay + 1) * m:]
    for j in range(n):
        x[j] = x0[j]
    for j in range(size):
        z[j] = 0.0  # lambda = 0, w = 0, xi = 0, the observer's states
    key, noise_std, quantization, bias = variants.noise_key[i], variants.noise_std[i], \
        variants.quantization[i], variants.bias[i]
    delay, model, measured = shared.sensor_delay, shared.sensor_model, config.measured
    act, a_act = shared.actuator, 0.0  # the actuator model's constants and its state a
    h = ts / substeps
    half = h / 2
    sixth = h / 6
    t_half = (count - 1) * ts / 2
    # metrics accumulate in locals and are stored once at the end: writing them into
    # the shared array every sample made parallel threads contend for cache lines
    sum_sq = max_abs = sum_sq_h = max_abs_h = count_h = saturated = tv = lam1_max = 0.0
    last_out = -1.0
    samples = 0.0
    diverged_at = np.nan
    u_prev = 0.0
    status = 0
    for k in range(count):
        tk = k * ts
        if log:  # the states at t_k, before the sample advances them
            for j in range(n):
                out_x[k, j] = x[j]
                out_lam[k, j] = z[j]
            out_sig[5, k] = z[n]
            out_sig[6, k] = z[n + 1]
        a = abs(z[0])
        lam1_max = a if a > lam1_max else lam1_max
        measure(model, x, measured, k, key, noise_std, quantization, bias, delay, ring, meas)
        e0, s, v, u, du = controller_sample(config, controller, tk, reference_input, k, meas, z,
                                            xhat, scratch, stack)
        if log:
            if out_meas.shape[0] != 0:  # a run with a sensor logs what it measured
                for j in range(m):
                    out_meas[k, j] = meas[j]
                for j in range(n):
                    out_xhat[k, j] = xhat[j]
            out_sig[0, k] = e0
            out_sig[1, k] = s
            out_sig[2, k] = v
            out_sig[3, k] = u
            out_sig[4, k] = du
        err = x[0] - yd[k, 0]
        a = abs(err)
        sum_sq += err * err
        max_abs = a if a > max_abs else max_abs  # = max(max_abs, a), NaN included
        if tk >= t_half:
            sum_sq_h += err * err
            max_abs_h = a if a > max_abs_h else max_abs_h
            count_h += 1.0
        if a > mu:
            last_out = k
        if v > controller.u_max or v < controller.u_min:
            saturated += 1.0
        if k > 0:
            tv += abs(u - u_prev)
        u_prev = u
        samples = k + 1.0
        if k == count - 1:
            break
        # Eq. 1 over the hold interval: the same operations, in the same order, as
        # integrate.rk4_hold (tested bit for bit). Written out here because calling a
        # helper with array arguments at every sample costs atomic reference counts:
        # 6.8-16 ms per paper-motor run against 2.4 ms inline (measured). Orders 1-3
        # step on scalars (engine/stages.py: the work array's slices alias, so the
        # generic step reloads every stage after every store).
        for j in range(substeps):
            bu = b * applied(act, a_act, u)  # u itself without an actuator model
            i0 = 2 * k * substeps + 2 * j
            d0 = d_scale * d_fine[i0]
            d1 = d_scale * d_fine[i0 + 1]
            d2 = d_scale * d_fine[i0 + 2]
            tj = tk + j * h
            if n == 1:
                x[0] = step_1(f_const, code, consts, p_true, stack, xs, tj, h, half, sixth,
                              bu, d0, d1, d2, x[0])
            elif n == 2:
                x[0], x[1] = step_2(f_const, code, consts, p_true, stack, xs, tj, h, half,
                                    sixth, bu, d0, d1, d2, x[0], x[1])
            elif n == SCALAR_ORDERS:
                x[0], x[1], x[2] = step_3(f_const, code, consts, p_true, stack, xs, tj, h,
                                          half, sixth, bu, d0, d1, d2, x[0], x[1], x[2])
            else:
                for q in range(n - 1):
                    k1[q] = x[q + 1]
                fx = f_value(f_const, code, consts, x, tj, p_true, stack)
                k1[n - 1] = fx + bu + d0
                for q in range(n):
                    xs[q] = x[q] + half * k1[q]
                for q in range(n - 1):
                    k2[q] = xs[q + 1]
                fx = f_value(f_const, code, consts, xs, tj + half, p_true, stack)
                k2[n - 1] = fx + bu + d1
                for q in range(n):
                    xs[q] = x[q] + half * k2[q]
                for q in range(n - 1):
                    k3[q] = xs[q + 1]
                fx = f_value(f_const, code, consts, xs, tj + half, p_true, stack)
                k3[n - 1] = fx + bu + d1
                for q in range(n):
                    xs[q] = x[q] + h * k3[q]
                for q in range(n - 1):
                    k4[q] = xs[q + 1]
                fx = f_value(f_const, code, consts, xs, tj + h, p_true, stack)
                k4[n - 1] = fx + bu + d2
                for q in range(n):
                    x[q] = x[q] + sixth * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            a_act = actuate(act, a_act, u)
        for r in range(n):
            if not abs(x[r]) <= limit:
                status = 1
        if status:
            diverged_at = (k + 1) * ts
            break
    accumulators[_SUM_SQ] = sum_sq
    accumulators[_MAX_ABS] = max_abs
    accumulators[_SUM_SQ_H] = sum_sq_h
    accumulators[_MAX_ABS_H] = max_abs_h
    accumulators[_COUNT_H] = count_h
    accumulators[_LAST_OUT] = last_out
    accumulators[_SAT] = saturated
    accumulators[_TV] = tv
    accumulators[_LAM1] = lam1_max
    accumulators[_SAMPLES] = samples
    accumulators[_DIVERGED] = diverged_at
    for r in range(n):
        final[r] = x[r]
    return status


@njit(cache=True, nogil=True, error_model="numpy")
def run_rows(shared, variants, start, stop, accumulators, final, status, work):
    """:func:`run` for rows ``start:stop`` of ``variants``, logging off, without the GIL.

    ``work`` is :func:`run`'s work space, shared by the rows in turn.
    """
    n = variants.x0.shape[1]
    empty2 = np.empty((0, n))
    empty7 = np.empty((7, 0))
    empty_m = np.empty((0, shared.measured.shape[0]))
    # a run-time False, typed bool: a literal False would compile a second run() for
    # Literal[bool] beside the bool one that single runs use
    log = stop < start
    for i in range(start, stop):
        status[i] = run(shared, variants, i, log, empty2, empty2, empty7, empty_m, empty2,
                        accumulators[i], final[i], work)


#: Most rows per task of a batch on several threads (small enough to balance the
#: threads' loads, large enough that the task overhead, about 20 us, is negligible).
ROWS_PER_TASK = 64


def rows_per_task(count: int, threads: int) -> int:
    """Rows per task: about four tasks per thread, at most :data:`ROWS_PER_TASK`.

    A small batch (an optimiser's population of 50) is shared by the threads too: with
    a fixed 64 rows per task it ran on one thread.
    """
    return max(1, min(ROWS_PER_TASK, -(-count // (4 * threads))))


def run_batch(shared, variants, accumulators, final, status, threads: int = 1) -> None:
    """:func:`run` for every row of ``variants`` on ``threads`` threads, logging off.

    The compiled :func:`run_rows` releases the GIL, so Python threads run the rows in
    parallel; a batch compiles no parallel (parfor) kernel of its own: the same
    compiled :func:`run` serves single runs and batches. A long batch (over
    :data:`~smcde.runtime.threads.LONG_WORK` kernel steps) runs on worker threads
    even with ``threads = 1`` (:func:`~smcde.runtime.threads.run_tasks`), so a
    Ctrl-C or SIGTERM stops it within a tenth of a second.
    """
    count = variants.b.shape[0]
    length = work_length(shared)
    work = count * shared.yd.shape[0] * max(1, shared.substeps)
    if (threads <= 1 or count < 2) and work <= LONG_WORK:
        run_rows(shared, variants, 0, count, accumulators, final, status, np.empty(length))
        return
    step = rows_per_task(count, max(1, threads))
    run_tasks([partial(run_rows, shared, variants, s, min(s + step, count), accumulators, final,
                       status, np.empty(length)) for s in range(0, count, step)], threads)
