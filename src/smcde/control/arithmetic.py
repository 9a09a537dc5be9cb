"""The controller's arithmetic along a given trajectory, for the analysis.

The feasibility report predicts what the law asks for along transients it computes
itself (:mod:`smcde.analysis.feasibility_law`, :mod:`smcde.analysis.feasibility_st`).
These loops evaluate that demand with the controller's own compiled pieces
(:func:`~smcde.control.controller.command`, :func:`~smcde.control.controller.advance`
and the stack program of f-hat, :func:`~smcde.scenario.program.f_value`), row by row,
so the law is written once (:mod:`smcde.control.controller`) and the analysis cannot
drift from it.

:func:`law_along`
    e, s and v of Eq. 14 (or super-twisting) at given states x(t_k) with lambda = 0
    and given w, xi: the sample of :func:`~smcde.control.controller.controller_sample`
    without the observer, the saturation and the advance of the states. With
    ``reaching=False`` the reaching gains (eta, k1 and w) are set to 0, which leaves
    v_eq = (M_eq - k sigma - kappa xi) / b_hat, the centre of the band the analysis
    bounds around it.
:func:`sliding_recursion`
    s and w of the sampled loop under the exact model with the input unsaturated
    (f_hat = f, b_hat = b, so s' = b_hat v - M_eq + Delta, the law's reaching part plus
    the perturbation): s_{k+1} = s_k + Ts (reaching part of v at s_k, w_k + Delta_k),
    w advanced by the controller's own step of the super-twisting integral.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..scenario.codes import Compensation
from ..scenario.program import f_value
from .controller import advance, command

__all__ = ["law_along", "sliding_recursion", "RUNAWAY"]

#: |s| at which :func:`sliding_recursion` stops a prediction that runs away (kept finite)
RUNAWAY = 1e12


@njit(cache=True, error_model="numpy")
def law_along(config, controller, t, yd, x, w, xi, reaching):
    """e, s and v of the law at the rows of ``x``, lambda = 0 (module docstring).

    Parameters
    ----------
    config : ControllerConfig
        The codes and the stack program of f-hat (the observer is not run: x is the
        state the law uses).
    controller : ControllerRow
        The controller's numbers (its f-hat parameters ``p_hat``, gains, b_hat).
    t : ndarray, shape (N,)
        Times (f-hat is evaluated at them).
    yd : ndarray, shape (N, n + 1)
        y_d^(0..n) at those times.
    x : ndarray, shape (N, n)
        The states.
    w, xi : ndarray, shape (N,)
        The super-twisting integral and the ``chen-ge-ren`` state at each row.
    reaching : bool
        False: eta, k1 and w set to 0 (v_eq, the law without its reaching terms).

    Returns
    -------
    e, s, v : ndarray, shape (N,)
        The error e = x_1 - y_d, the sliding variable (Eq. 2) and the designed control
        (Eq. 14 or super-twisting) before the saturation.
    """
    count, n = x.shape
    e, s, v = np.empty(count), np.empty(count), np.empty(count)
    lam = np.zeros(n)
    state = np.empty(n)
    stack = np.empty(config.code.shape[0] + 1)
    eta = controller.eta if reaching else 0.0
    k1 = controller.k1 if reaching else 0.0
    decay = controller.aux_gain if config.comp == Compensation.CHEN_GE_REN else 0.0
    for i in range(count):
        for j in range(n):
            state[j] = x[i, j]
        f_hat = f_value(config.f_const, config.code, config.consts, state, t[i],
                        controller.p_hat, stack)
        e[i], s[i], _, v[i] = command(config.law, config.switching, state, yd, i, lam,
                                      controller.c, controller.rows, eta, controller.k,
                                      controller.phi_bl, controller.b_hat, f_hat, k1,
                                      w[i] if reaching else 0.0, xi[i], decay)
    return e, s, v


@njit(cache=True, error_model="numpy")
def sliding_recursion(config, controller, s0, pert):
    """s_k and w_k of the sampled loop, exact model, input unsaturated, w_0 = 0.

    The reaching part of v is :func:`~smcde.control.controller.command` on a one-channel
    surface with M_eq = 0 and b_hat = 1 (e = s, c = (1,), lambda = 0, f_hat = 0), i.e.
    -eta sw(s) - k s for Eq. 14 and -k1 |s|^(1/2) sign(s) + w - k s for super-twisting;
    w is stepped by :func:`~smcde.control.controller.advance` with delta_u = 0 and no
    compensation (unsaturated, every compensation equals ``none``), so
    w_{k+1} = w_k - Ts k2 sign(s_k). |s| is held at :data:`RUNAWAY` if the prediction
    runs away.

    Parameters
    ----------
    config : ControllerConfig
    controller : ControllerRow
    s0 : float
        s of the first sample.
    pert : ndarray, shape (N,)
        Delta_k, the perturbation of s' at each sample.

    Returns
    -------
    s, w : ndarray, shape (N,)
    """
    steps = pert.shape[0]
    s, w = np.empty(steps), np.empty(steps)
    surface = np.empty(1)
    yd = np.zeros((1, 2))
    lam = np.zeros(1)
    lam_new = np.empty(1)
    unit = np.ones(1)
    rows = np.zeros((2, 1))
    rows[0, 0] = 1.0
    phi_m = np.zeros((1, 1))
    gamma = np.zeros(1)
    none = Compensation.NONE
    sk, wk = s0, 0.0
    for i in range(steps):
        s[i], w[i] = sk, wk
        surface[0] = sk
        _, _, sigma, rate = command(config.law, config.switching, surface, yd, 0, lam, unit, rows,
                                    controller.eta, controller.k, controller.phi_bl, 1.0,
                                    0.0, controller.k1, wk, 0.0, 0.0)
        _, wk = advance(config.law, none, config.ts, lam, lam_new, phi_m, gamma, 1.0, 0.0,
                        0.0, 0.0, 0.0, sigma, 0.0, wk, controller.k2, 0.0, rate,
                        -math.inf, math.inf)
        sk += config.ts * (rate + pert[i])
        if not abs(sk) < RUNAWAY:  # the prediction itself runs away: keep it finite
            sk = RUNAWAY if sk > 0 else -RUNAWAY
    return s, w
