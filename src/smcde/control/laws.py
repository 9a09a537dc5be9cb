"""The control laws and compensators by name, and the defaults of their gains.

Laws (``controller.law``)
    ``"smc"``: Eq. 14, v = (M_eq - eta sw(s) - k s) / b_hat, M_eq the part of M
    without the reaching terms. ``"super-twisting"`` (Levant 1993): at sample k
    v_k = (M_eq,k - k1 |s_k|^(1/2) sign(s_k) + w_k - k s_k) / b_hat and
    w_{k+1} = w_k + Ts (-k2 sign(s_k) + k_aw b_hat (u_k - v_k)), w_0 = 0.

Compensators (``controller.compensation``)
    ``"none"``: lambda = 0, plain SMC with saturation. ``"paper"``: Eq. 11 driven by
    b_hat delta_u; it guarantees e = y - y_d - lambda_1 -> 0, not y -> y_d.
    ``"deadzone"``: Eq. 11 driven by b_hat dz(delta_u), dz(x) = sign(x) max(|x| - delta_0,
    0): the deficit of chattering at the limit no longer pumps lambda. With the
    equivalent control inside the limits, v = v_eq -/+ A / b_hat exceeds a limit by at
    most A / |b_hat| (A = eta for Eq. 14; for super-twisting the discrete sliding
    accuracy k1 sqrt(k2) Ts + k2 Ts), so delta_0 = A / |b_hat| by default; a saturation
    longer than a switching jitter is still compensated as in Eq. 11.
    ``"chen-ge-ren"``: the auxiliary design system of Chen, Ge & Ren (Automatica 47,
    2011, 452-465) applied to s: sigma = s - xi replaces s in the reaching terms, and
    xi' = -(kappa + rho) xi + b_hat delta_u with rho = (|sigma Dv| + Dv^2 / 2) / xi^2
    for |xi| >= aux_threshold (rho = 0 inside; the paper's xi' = 0 there would never
    leave xi = 0). The law adds -kappa xi / b_hat, so that (exact model, b_hat = b)
    sigma' = -eta sw(sigma) - k sigma + d while u is not saturated (then Dv = 0 and
    rho = 0). The paper's proof cancels -(kappa + rho) xi / b_hat, which differs only
    while u saturates; it is left out of v (measured on the paper's motor it gains
    nothing reliable: benchmarks/chen_ge_ren_rho.py). xi is stepped semi-implicitly,
    xi_{k+1} = (xi_k + Ts Dv_k) / (1 + Ts (kappa + rho_k)), rho_k from sigma_k, Dv_k
    and xi_k. It guarantees boundedness of xi, not tracking during saturation.
    ``"back-calculation"`` (super-twisting only): k_aw > 0 unwinds w by the deficit
    (default k_aw = k2 / (|b_hat| (u_max - u_min)), :func:`resolve_gains`).
    ``"clamping"`` (super-twisting only): the -k2 sign(s) increment of w is skipped
    while v is beyond a limit and the increment would push v further out (conditional
    integration, as MATLAB's PID block calls it). It is the default compensation of
    the super-twisting law (``"paper"`` for Eq. 14): after large initial errors it
    measured no worse than ``"none"``, where ``"paper"`` and back-calculation did not.

Every compensator leaves the loop equal to ``"none"`` when the limits are never
reached: its drive is b_hat delta_u = 0 (tested).
"""

from __future__ import annotations

import math

import numpy as np

from ..scenario.codes import GAIN_KEYS, SUPER_TWISTING_GAINS, Compensation, Law

__all__ = ["perturbation_rate", "resolve_gains", "used_gains", "gain_table"]


def perturbation_rate(d_fine: np.ndarray, step: float) -> float:
    """max |d'| over the run, by differences of d on the RK4 stage grid (spacing ``step``).

    Examples
    --------
    >>> t = np.arange(0, 7, 1e-3)
    >>> round(perturbation_rate(10 * np.sin(t), 1e-3), 3)
    10.0
    """
    if d_fine.size < 2:
        return 0.0
    return float(np.max(np.abs(np.diff(d_fine)))) / step


def gain_table(controller, names: tuple[str, ...]):
    """(values, sources, put): ``put(name, default, rule)`` records ``controller.<name>``
    when the scenario gives it, else the default and its rule (``"default: <rule>"``)."""
    given = {name: getattr(controller, name) for name in names}
    values: dict[str, float] = {}
    sources: dict[str, str] = {}

    def put(name: str, default: float, rule: str) -> None:
        if given[name] is not None:
            values[name], sources[name] = float(given[name]), f"controller.{name}"
        else:
            values[name], sources[name] = float(default), f"default: {rule}"
    return values, sources, put


def used_gains(law: str, compensation: str) -> tuple[str, ...]:
    """The gain keys the law and compensation use (the others are ignored)."""
    law, compensation = Law.of(law), Compensation.of(compensation)
    used = SUPER_TWISTING_GAINS if law == Law.SUPER_TWISTING else ()
    if compensation == Compensation.DEADZONE:
        used += ("deadzone",)
    if compensation == Compensation.CHEN_GE_REN:
        used += ("aux_gain", "aux_threshold")
    return used


def resolve_gains(controller, *, disturbance_bound: float, rate: float, b_hat: float,
                  sample_time: float, mu: float, input_span: float = math.inf
                  ) -> tuple[dict[str, float], dict[str, str]]:
    """Every gain of :data:`~smcde.scenario.codes.GAIN_KEYS`: the scenario's value or default.

    Parameters
    ----------
    controller : ControllerSpec
    disturbance_bound : float
        D (Theorem 3.1).
    rate : float
        max |d'| over the run (:func:`perturbation_rate`).
    b_hat, sample_time, mu : float
        The controller's b_hat, Ts and the accuracy of Section 2.
    input_span : float
        u_max - u_min.

    Returns
    -------
    values, sources : dict
        ``sources[name]`` is ``"controller.<name>"`` or the rule of the default.

    Notes
    -----
    k1 = 1.5 sqrt(L), k2 = 1.1 L for |perturbation'| <= L (the choice of Levant 1998,
    Automatica 34, and 2003, Int. J. Control 76), with L = max(max |d'|, D): the
    super-twisting integral w absorbs d, so k2 must dominate d'; D enters so that a
    slow disturbance still leaves gains that cover a model error of its size; when both
    are 0, L = 1. k_aw = k2 / (|b_hat| (u_max - u_min)) for back-calculation, else 0:
    a deficit as large as the whole input range moves w at the law's own integration
    rate k2, so back-calculation unwinds what w integrated while saturated but cannot
    load w with the deficit of a large initial error. The conditioning gain 1 / Ts
    (Hanus, Kinnaert & Henrotte 1987: one sample puts v back on the limit) does exactly
    that: after a large initial error w takes up the proportional part of the deficit
    and then unwinds at only k2 per second (README, "Compensation", has the numbers).
    deadzone = A / |b_hat| (see the module text), aux_gain = m_1 (the decay of the
    paper's first auxiliary pole), aux_threshold = c_1 mu (s of an error at the
    accuracy band).
    """
    lip = max(rate, disturbance_bound)
    lip = lip if lip > 0 else 1.0
    values, sources, put = gain_table(controller, GAIN_KEYS)

    put("k1", 1.5 * math.sqrt(lip), f"1.5 sqrt(L), L = {lip:.4g} (Levant 2003)")
    put("k2", 1.1 * lip, f"1.1 L, L = {lip:.4g} (Levant 2003)")
    backcalc = controller.compensation_code == Compensation.BACK_CALCULATION
    k_aw = values["k2"] / (abs(b_hat) * input_span) if backcalc else 0.0
    put("antiwindup_gain", k_aw, "k2 / (|b_hat| (u_max - u_min))" if backcalc
        else "0 (no back-calculation)")
    if controller.law_code == Law.SUPER_TWISTING:
        amplitude = values["k1"] * math.sqrt(values["k2"]) * sample_time \
            + values["k2"] * sample_time
    else:
        amplitude = float(controller.eta)
    put("deadzone", amplitude / abs(b_hat), "A / |b_hat|, the switching excursion of v")
    put("aux_gain", controller.m[0], "controller.m[0]")
    put("aux_threshold", controller.c[0] * mu, "c_1 * reference.mu")
    return values, sources
