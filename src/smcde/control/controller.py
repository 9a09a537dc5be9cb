"""The controller, one sample at a time: the one implementation of its arithmetic.

:func:`controller_sample` computes one sample of the sampled controller for every
law x compensation x switching function: from the measured state x(t_k) and its
own states z (lambda of Eq. 11, the super-twisting integral w, the ``chen-ge-ren``
state xi) it computes::

    e^(i) = x_{i+1} - y_d^(i) - lambda_1^(i)
    s     = sum_{i=1}^{n} c_i e^(i-1)                                        (Eq. 2)
    M_eq  = -sum_{i=1}^{n-1} c_i e^(i) + y_d^(n) + (A^n)[0,:] lambda - f_hat(x, t)
            (- d_hat, the Kalman filter's, with controller.disturbance_feedforward)
    sigma = s - xi
    v     = (M_eq - eta sw(sigma) - k sigma - kappa xi) / b_hat             (Eq. 14)
    v     = (M_eq - k1 |sigma|^(1/2) sign(sigma) + w - k sigma - kappa xi) / b_hat
                                                                (super-twisting)
    u     = sat(v),   delta_u = u - v

and advances z (the rules of :mod:`smcde.control.laws`): lambda <- Phi lambda +
Gamma drive (Eq. 11, exact zero-order hold; the drive is b_hat delta_u, or its
part beyond the dead zone), xi semi-implicitly, w by -k2 sign(sigma) Ts plus the
back-calculation term (clamped for ``clamping``). The closed-loop kernel inlines it
(:mod:`smcde.engine.kernel`), the stepping controller
(:class:`smcde.export.stepping.DiscreteController`) and the feasibility report's
v(0) call it, and the C template (:mod:`smcde.export.c_code`) prints the same
sequence from the same named codes (tested against it bit for bit).

With ``controller.discretization = "implicit"`` (``config.disc``) the switching term
is the solution of the one-step-ahead inclusion instead
(:func:`smcde.control.implicit.implicit_command`, docs/implicit-law.md); lambda and xi
advance as above, w by the solve's own step. With ``controller.disturbance_estimate = "one-sample"``
(``config.estimate``) the implicit law also keeps its one-sample disturbance estimate,
in three states at the end of z (``config.estimate_at``).

The codes :class:`~smcde.scenario.codes.Law`, ``Compensation``, ``Switching`` and
``Discretization`` name every branch; Numba compiles a comparison with a member as one
with its integer.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from ..scenario.codes import (
    Compensation,
    Discretization,
    DisturbanceEstimate,
    Law,
    Observer,
    Switching,
)
from ..scenario.program import f_value
from .implicit import ESTIMATE_SIZE, implicit_command, predicted_s
from .observers.registry import declaration, observe, work_size
from .reference_filter import advance_reference, filter_state_size, filtered_reference

__all__ = ["ControllerConfig", "ControllerRow", "controller_sample", "controller_row",
           "controller_config_of",
           "command", "advance", "switching", "switching_array", "saturate", "state_size",
           "scratch_size", "LAMBDA_COMPENSATIONS"]


#: compensators that run the lambda chain of Eq. 11
LAMBDA_COMPENSATIONS = (Compensation.PAPER, Compensation.DEADZONE)

#: What every variant of a problem shares: the codes, Ts, and the stack program of f
#: (:mod:`smcde.scenario.program`; ``f_const`` its value when f is a constant, else None);
#: the observer (:mod:`smcde.control.observers.registry`): its code (None for ``none``: a
#: loop without an observer compiles none), ``measured`` (m,) 0-based state indices,
#: ``obs_substeps`` RK4 steps per sample of its model, ``levant_lambdas``, and
#: the stack programs of df/dx_1..df/dx_n (``jac_code`` rows jac_starts[j]:jac_starts[j+1],
#: ``jac_consts``; empty unless the extended Kalman filter runs); ``feedforward`` True when
#: the law adds the Kalman filter's disturbance estimate d_hat to f_hat
#: (``controller.disturbance_feedforward``); ``disc`` the :class:`Discretization` code;
#: ``estimate`` the :class:`DisturbanceEstimate` code of the implicit law, ``estimate_at``
#: the offset of its states in z (:data:`~smcde.control.implicit.ESTIMATE_SIZE` of them,
#: after the observer's) and ``estimate_gain`` its alpha; ``ref_filter`` the reference
#: filter (:class:`~smcde.control.reference_filter.ReferenceFilter`) with
#: ``reference.source = "command"``, else None (a loop without one compiles none).
ControllerConfig = namedtuple("ControllerConfig", [
    "law", "comp", "switching", "ts", "code", "consts", "f_const", "observer", "measured",
    "obs_substeps", "levant_lambdas", "jac_code", "jac_consts", "jac_starts",
    "feedforward", "disc", "estimate", "estimate_at", "estimate_gain", "ref_filter"])

#: One controller's numbers: ``b_hat``, ``u_min``, ``u_max``, ``eta``, ``k``, ``phi_bl``
#: (boundary layer), ``k1``, ``k2``, ``k_aw``, ``deadzone``, ``aux_gain`` (kappa),
#: ``aux_threshold`` (floats); ``c`` (n,), ``rows`` (n+1, n) first rows of A^0..A^n,
#: ``phi_m`` (n, n) and ``gamma`` (n,) the ZOH step of Eq. 11, ``p_hat`` (P,) f-hat's
#: parameters; the observer's: ``obs_gain`` (n,) the high-gain K, ``obs_lipschitz``
#: Levant's L, ``obs_q`` the disturbance state's variance per sample, ``obs_r`` (m,) the
#: measurement variances, ``obs_p0`` (n+1,) the initial covariance (Kalman filter);
#: ``pred_p`` (n,) and ``pred_g`` the one-step prediction of s of the implicit law
#: (:func:`smcde.control.implicit.prediction_tables`).
ControllerRow = namedtuple("ControllerRow", ["b_hat", "u_min", "u_max", "eta", "k", "c",
                                             "rows", "phi_m", "gamma", "phi_bl", "p_hat",
                                             "k1", "k2", "k_aw", "deadzone", "aux_gain",
                                             "aux_threshold", "obs_gain", "obs_lipschitz",
                                             "obs_q", "obs_r", "obs_p0", "pred_p",
                                             "pred_g"])


@njit(cache=True, inline="always")
def controller_config_of(shared):
    """The :class:`ControllerConfig` fields of a flat tuple that holds them (the kernel's
    ``Shared``: Numba's parallel loops take flat tuples only)."""
    return ControllerConfig(shared.law, shared.comp, shared.switching, shared.ts, shared.code,
                            shared.consts, shared.f_const, shared.observer, shared.measured,
                            shared.obs_substeps, shared.levant_lambdas, shared.jac_code,
                            shared.jac_consts, shared.jac_starts, shared.feedforward,
                            shared.disc, shared.estimate, shared.estimate_at,
                            shared.estimate_gain, shared.ref_filter)


@njit(cache=True, inline="always")
def controller_row(variants, i):
    """Variant ``i`` of a tuple with the :class:`ControllerRow` fields (leading axis B)."""
    return ControllerRow(variants.b_hat[i], variants.u_min[i], variants.u_max[i],
                         variants.eta[i], variants.k[i], variants.c[i], variants.rows[i],
                         variants.phi_m[i], variants.gamma[i], variants.phi_bl[i],
                         variants.p_hat[i], variants.k1[i], variants.k2[i], variants.k_aw[i],
                         variants.deadzone[i], variants.aux_gain[i], variants.aux_threshold[i],
                         variants.obs_gain[i], variants.obs_lipschitz[i], variants.obs_q[i],
                         variants.obs_r[i], variants.obs_p0[i], variants.pred_p[i],
                         variants.pred_g[i])


def estimate(observer, config, controller, t, meas, z, x, scratch, stack):
    """x <- the state the law uses: the measurement itself (``observer`` None, i.e.
    ``none``), else the observer's estimate (:func:`smcde.control.observers.registry.observe`).
    Chosen by the type of ``observer`` when a loop is compiled, so a loop without an
    observer compiles none of them."""
    raise NotImplementedError("compiled only (smcde.control.controller.controller_sample)")


@overload(estimate, inline="always")
def _estimate(observer, config, controller, t, meas, z, x, scratch, stack):
    if isinstance(observer, (types.NoneType, types.Omitted)):
        def measured(observer, config, controller, t, meas, z, x, scratch, stack):
            for i in range(x.shape[0]):
                x[i] = meas[i]
        return measured

    def observed(observer, config, controller, t, meas, z, x, scratch, stack):
        n = x.shape[0]
        observe(config, controller, t, meas, z, n + 2, x, scratch[n:], stack)
    return observed


def state_size(n: int, observer: int | None = None, m: int = 0, order: int = 1,
               estimate: int = DisturbanceEstimate.NONE, *, filtered: bool = False) -> int:
    """Length of the controller state z = [lambda_1..lambda_n, w, xi] and, with an
    observer, [u_{k-1}, samples seen, the observer's states] (``order``: the Kalman
    filter's disturbance order r), then with the implicit law's disturbance ``estimate``
    its :data:`~smcde.control.implicit.ESTIMATE_SIZE` states (at the length without them),
    and with ``filtered`` (``reference.source = "command"``) the reference filter's block
    last (:mod:`smcde.control.reference_filter`), at the length without it."""
    tail = 0 if estimate == DisturbanceEstimate.NONE else ESTIMATE_SIZE
    tail += filter_state_size(n) if filtered else 0
    if observer is None or observer == Observer.NONE:
        return n + 2 + tail
    return n + 4 + declaration(observer).state_size(n, m, order) + tail


def scratch_size(n: int, m: int, *, filtered: bool = False) -> int:
    """Work space of :func:`controller_sample`: Eq. 11's step, then the observer's (and,
    ``filtered``, the reference filter's work space last)."""
    return n + work_size(n, m) + (n + 1 if filtered else 0)


@njit(cache=True, error_model="numpy")
def switching(code, s, phi):
    """sw(s): sign(s) (0 at 0), sat(s / phi) or tanh(s / phi), by :class:`Switching`."""
    if code == Switching.SIGN:
        return 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    if code == Switching.SAT:
        q = s / phi
        return 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
    return math.tanh(s / phi)


@njit(cache=True, error_model="numpy")
def switching_array(code, s, phi):
    """:func:`switching` at every entry of a 1-D array (for the feasibility bounds)."""
    out = np.empty(s.shape[0])
    for j in range(s.shape[0]):
        out[j] = switching(code, s[j], phi)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def saturate(v, u_min, u_max):
    """u = sat(v)."""
    return u_max if v > u_max else (u_min if v < u_min else v)


@njit(cache=True, error_model="numpy", inline="always")
def command(law, switching_code, x, yd, sample, lam, c, rows, eta, k, phi, b_hat, f_hat, k1, w,
            xi, decay):
    """e, s (Eq. 2), sigma = s - xi and v, for either law (see the module docstring).

    Row ``sample`` of ``yd`` holds y_d^(0..n) (the whole table is passed, not a row view:
    creating a view of an array shared by parallel threads updates its reference count
    atomically at every sample). ``decay`` is kappa for ``chen-ge-ren``, else 0. ``lam``
    may be longer than n (the controller state z): its first n entries are read.
    """
    n = x.shape[0]
    s = 0.0
    e0 = 0.0
    lower = 0.0
    for i in range(n):
        lam1 = 0.0
        for j in range(n):
            lam1 += rows[i, j] * lam[j]
        ei = x[i] - yd[sample, i] - lam1
        if i == 0:
            e0 = ei
        else:
            lower += c[i - 1] * ei
        s += c[i] * ei
    lam1_n = 0.0
    for j in range(n):
        lam1_n += rows[n, j] * lam[j]
    m_eq = -lower + yd[sample, n] + lam1_n - f_hat
    sigma = s - xi
    if law == Law.SMC:
        reach = eta * switching(switching_code, sigma, phi)
    else:
        root = math.sqrt(abs(sigma))
        reach = k1 * (root if sigma > 0 else (-root if sigma < 0 else 0.0)) - w
    big_m = m_eq - reach - k * sigma - decay * xi
    return e0, s, sigma, big_m / b_hat


@njit(cache=True, error_model="numpy", inline="always")
def advance(law, comp, ts, lam, lam_new, phi_m, gamma, b_hat, du, dead, kappa, xi_min, sigma,
            xi, w, gain2, k_aw, v, u_min, u_max):
    """lambda <- Phi lambda + Gamma drive (Eq. 11, in place); returns the new (xi, w).

    ``lam`` may be longer than n (the controller state z): its first n entries are
    lambda, n is the length of ``gamma``.
    """
    n = gamma.shape[0]
    drive = b_hat * du
    if comp == Compensation.DEADZONE:  # only the deficit beyond the threshold drives Eq. 11
        excess = abs(du) - dead
        drive = b_hat * (excess if du > 0 else -excess) if excess > 0 else 0.0
    for r in range(n):
        total = 0.0
        for j in range(n):
            total += phi_m[r, j] * lam[j]
        lam_new[r] = total + gamma[r] * drive
    for r in range(n):
        lam[r] = lam_new[r]
    if comp == Compensation.CHEN_GE_REN:  # semi-implicit: the decay terms at the new xi
        dv = b_hat * du
        rho = (abs(sigma * dv) + 0.5 * dv * dv) / (xi * xi) if abs(xi) >= xi_min else 0.0
        xi = (xi + ts * dv) / (1.0 + ts * (kappa + rho))
    if law == Law.SUPER_TWISTING:
        step = -ts * gain2 * (1.0 if sigma > 0 else (-1.0 if sigma < 0 else 0.0))
        if comp == Compensation.CLAMPING and ((v > u_max and b_hat * step > 0) or
                                              (v < u_min and b_hat * step < 0)):
            step = 0.0  # do not integrate further into the limit
        w += step + ts * k_aw * b_hat * du
    return xi, w


@njit(cache=True, error_model="numpy", inline="always")
def controller_sample(config, controller, t, yd, sample, meas, z, x, scratch, stack):
    """One sample of the controller: u from the measurement, and its states advanced.

    Parameters
    ----------
    config : ControllerConfig
        Codes, Ts, the stack program of f and the observer's settings.
    controller : ControllerRow
        The controller's numbers.
    t : float
        t_k = k Ts (f-hat is evaluated at it).
    yd : ndarray, shape (N, n + 1), or (N, 1) with a reference filter
        y_d^(0..n); row ``sample`` is the sample's. With ``config.ref_filter`` (``reference.source
        = "command"``) column 0 holds the commands r_k instead, and the filter turns them
        into y_d^(0..n) (:mod:`smcde.control.reference_filter`).
    meas : ndarray, shape (m,)
        The measured channels (``config.measured``); with observer ``none`` the whole state.
    z : ndarray, shape (state_size,)
        [lambda_1..lambda_n, w, xi (, u_{k-1}, samples, the observer's states)
        (, d_k, s^_(k+1), primed: the disturbance estimate's, at ``config.estimate_at``)]
        before the sample; overwritten with the states after it.
    x : ndarray, shape (n,)
        Filled with x_hat, the state the law uses (the measurement itself without an
        observer).
    scratch : ndarray, shape (scratch_size(n, m),)
        Work space (Eq. 11's step, the observer's).
    stack : ndarray
        The interpreter's stack, at least ``len(config.code) + 1`` and
        ``len(config.jac_code) + 1``.

    Returns
    -------
    e, s, v, u, delta_u : float
        The compensated error, the sliding variable (Eq. 2), the designed control,
        u = sat(v) and u - v.

    References
    ----------
    Eqs. 2, 11 and 14; :mod:`smcde.control.laws`; :mod:`smcde.control.observers.registry`;
    :mod:`smcde.control.reference_filter`.
    """
    n = controller.c.shape[0]
    estimate(config.observer, config, controller, t, meas, z, x, scratch, stack)
    # with a reference filter: yd holds the command, and the law reads the filter's output
    table, row, command_in = filtered_reference(config.ref_filter, yd, sample, z)
    w = z[n]
    xi = z[n + 1]
    f_hat = f_value(config.f_const, config.code, config.consts, x, t, controller.p_hat, stack)
    if config.feedforward:  # the Kalman filter's d_hat, X[n] of its state after lambda, w, xi, u, k
        f_hat = f_hat + z[2 * n + 4]
    decay = controller.aux_gain if config.comp == Compensation.CHEN_GE_REN else 0.0
    if config.disc == Discretization.IMPLICIT:
        e0, s, sigma, v, w_next, p_k, r_k, d_k = implicit_command(
            config.law, config.comp, config.switching, config.ts, x, table, row, z, controller.c,
            controller.rows, controller.pred_p, controller.pred_g, controller.eta,
            controller.k, controller.phi_bl, controller.b_hat, f_hat, controller.k1,
            controller.k2, w, xi, decay, controller.u_min, controller.u_max, config.estimate,
            config.estimate_at, config.estimate_gain)
        u = saturate(v, controller.u_min, controller.u_max)
        du = u - v
        if config.estimate == DisturbanceEstimate.ONE_SAMPLE:  # d_k, s^_(k+1), primed
            at = config.estimate_at
            z[at] = d_k
            z[at + 1] = predicted_s(config.comp, p_k, controller.pred_g, r_k,
                                    controller.b_hat, u, du, controller.deadzone)
            z[at + 2] = 1.0
        # lambda and xi as the explicit law advances them; w was stepped by the solve
        xi, _ = advance(Law.SMC, config.comp, config.ts, z, scratch, controller.phi_m,
                        controller.gamma, controller.b_hat, du, controller.deadzone,
                        controller.aux_gain, controller.aux_threshold, sigma, xi, w,
                        controller.k2, controller.k_aw, v, controller.u_min, controller.u_max)
        w = w_next
        if config.law == Law.SUPER_TWISTING and config.comp == Compensation.BACK_CALCULATION:
            w += config.ts * controller.k_aw * controller.b_hat * du
    else:
        e0, s, sigma, v = command(config.law, config.switching, x, table, row, z, controller.c,
                                  controller.rows, controller.eta, controller.k,
                                  controller.phi_bl, controller.b_hat, f_hat, controller.k1, w,
                                  xi, decay)
        u = saturate(v, controller.u_min, controller.u_max)
        du = u - v
        xi, w = advance(config.law, config.comp, config.ts, z, scratch, controller.phi_m,
                        controller.gamma, controller.b_hat, du, controller.deadzone,
                        controller.aux_gain, controller.aux_threshold, sigma, xi, w,
                        controller.k2, controller.k_aw, v, controller.u_min, controller.u_max)
    z[n] = w
    z[n + 1] = xi
    advance_reference(config.ref_filter, command_in, z, scratch)  # (nothing without one)
    if config.observer is not None:  # (pruned when compiled without an observer)
        z[n + 2] = u  # u_{k-1} of the observer's next prediction
    return e0, s, v, u, du
