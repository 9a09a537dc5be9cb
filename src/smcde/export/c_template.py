"""The C template of the controller sample: its step function and constants, in C99.

:func:`step_body` prints the operations of
:func:`smcde.control.controller.controller_sample` (the law, then the state update) for
one law x compensation x switching function, branching on the same named codes
(:mod:`smcde.scenario.codes`); :func:`constants` prints the numbers it uses as exact
double literals. :mod:`smcde.export.c_code` assembles the files; the tests compile
them and replay simulations through them bit for bit (tests/export/test_c_code.py).
"""

from __future__ import annotations

import numpy as np

from ..control.controller import LAMBDA_COMPENSATIONS
from ..model.problem import Problem
from ..scenario.codes import (
    CommandLimiter,
    Compensation,
    Discretization,
    DisturbanceEstimate,
    Law,
    Switching,
)
from .c_printer import literal

__all__ = ["step_body", "finite_check", "constants", "comment", "c_array", "filter_source"]


def comment(text: object) -> str:
    """Text safe inside a C comment: printable ASCII, no comment end, one line, no
    trigraph (``??/`` is a backslash to a C99 compiler, an error under -Wall -Werror)
    and no backslash at the end (a line continuation)."""
    clean = "".join(ch if " " <= ch <= "~" else "?" for ch in " ".join(str(text).split()))
    clean = clean.replace("*/", "* /").replace("/*", "/ *")
    while "??" in clean:
        clean = clean.replace("??", "? ?")
    return clean + " " if clean.endswith("\\") else clean


def c_array(values) -> str:
    """A C initializer of a 1-D or 2-D array of exact double literals."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return "{" + ", ".join(literal(v) for v in values) + "}"
    return "{" + ", ".join(c_array(row) for row in values) + "}"


def _switching(switching: Switching, p: str) -> str:
    """sw(sigma) as :func:`smcde.control.controller.switching` computes it."""
    if switching == Switching.SIGN:  # 0 at 0 (and for NaN)
        return "sigma > 0 ? 1.0 : (sigma < 0 ? -1.0 : 0.0)"
    if switching == Switching.SAT:  # q = sigma / phi, set by the caller
        return "q > 1.0 ? 1.0 : (q < -1.0 ? -1.0 : q)"
    return f"tanh(sigma / {p}_phi)"


def _codes(cfg) -> tuple[Law, Compensation, Switching]:
    return Law(cfg.law), Compensation(cfg.comp), Switching(cfg.switching)


def _twisting(p: str, P: str, k2: str, indent: str) -> str:
    """sigma~ and zeta of (6) as :func:`smcde.control.implicit.twisting_target` computes
    them, from ``a_st`` (``k2`` the gain, or 0.0 for the re-solve of ``clamping``)."""
    return (f"{indent}thr = {p}_g * {P}_SAMPLE_TIME * {k2};\n"
            f"{indent}if (fabs(a_st) <= thr) {{\n"
            f"{indent}    tgt = 0.0;\n"
            f"{indent}    zeta = thr > 0 ? a_st / thr : 0.0;\n"
            f"{indent}}} else {{\n"
            f"{indent}    zeta = a_st > 0 ? 1.0 : -1.0;\n"
            f"{indent}    b_st = fabs(a_st) - thr;\n"
            f"{indent}    gk1 = {p}_g * {p}_k1;\n"
            f"{indent}    root = 2.0 * b_st / (gk1 + sqrt(gk1 * gk1 + 4.0 * "
            f"(1.0 + {p}_g * {p}_k) * b_st));\n"
            f"{indent}    tgt = zeta * root * root;\n"
            f"{indent}}}\n")


def _implicit_law(cfg, p: str) -> str:
    """The implicit sample's law (:func:`smcde.control.implicit.implicit_command`), from
    the errors' loop to v; the super-twisting integral's step into ``w_next``."""
    P = p.upper()
    law, comp, kind = _codes(cfg)
    kappa = f"{p}_kappa" if comp == Compensation.CHEN_GE_REN else "0.0"
    estimate = ""
    if _estimates(cfg):  # d_k from the miss of s^_k, then R_k - d_k (implicit.py)
        estimate = ("    big_r0 = big_r;\n"
                    "    d_est = s->est_d;\n"
                    "    if (s->est_primed > 0)\n"
                    f"        d_est = (1.0 - {p}_est_alpha) * d_est + {p}_est_alpha * "
                    f"((sv - s->est_s) / {p}_g);\n"
                    "    big_r = big_r - d_est;\n")
    if law == Law.SMC and kind == Switching.SIGN:
        target = (f"    if ({p}_eta > 0) {{\n"
                  f"        q = sigma / ({p}_g * {p}_eta);\n"
                  "        zeta = q > 1.0 ? 1.0 : (q < -1.0 ? -1.0 : q);\n"
                  "    } else {\n"
                  "        zeta = 0.0;\n"
                  "    }\n"
                  f"    tgt = fabs(sigma) <= {p}_g * {p}_eta ? 0.0 : "
                  f"(sigma - {p}_g * {p}_eta * zeta) / (1.0 + {p}_g * {p}_k);\n")
    elif law == Law.SMC:  # the boundary layer's closed form
        target = (f"    if (fabs(sigma) <= {p}_phi * (1.0 + {p}_g * {p}_k) + {p}_g * {p}_eta) {{\n"
                  f"        tgt = sigma / (1.0 + {p}_g * {p}_k + {p}_g * {p}_eta / {p}_phi);\n"
                  "    } else {\n"
                  "        zeta = sigma > 0 ? 1.0 : -1.0;\n"
                  f"        tgt = (sigma - {p}_g * {p}_eta * zeta) / (1.0 + {p}_g * {p}_k);\n"
                  "    }\n")
    else:
        target = (f"    a_st = sigma + {p}_g * s->w;\n" + _twisting(p, P, f"{p}_k2", "    ")
                  + f"    w_next = s->w - {P}_SAMPLE_TIME * {p}_k2 * zeta;\n")
    out = f"""\
    /* the implicit law (docs/implicit-law.md): E_i, s = c . E, p = P . E, R */
    for (i = 0; i < {P}_ORDER; i++) {{
        double lam1 = 0.0, ei;
        for (j = 0; j < {P}_ORDER; j++)
            lam1 += {p}_rows[i][j] * s->lambda[j];
        ei = x[i] - yd[i] - lam1;
        if (i == 0)
            e0 = ei;
        sv += {p}_c[i] * ei;
        pk += {p}_pred_p[i] * ei;
    }}
    for (i = 0; i < {P}_ORDER; i++)
        lam1_n += {p}_rows[{P}_ORDER][i] * s->lambda[i];
    big_r = yd[{P}_ORDER] + lam1_n - f_hat;
{estimate}    sigma = sv - s->xi;
    xi_next = s->xi / (1.0 + {P}_SAMPLE_TIME * {kappa});
{target}    v = (big_r + (tgt + xi_next - pk) / {p}_g) / {p}_b_hat;
"""
    if law == Law.SUPER_TWISTING and comp == Compensation.CLAMPING:
        out += (f"    step = w_next - s->w;\n"
                f"    if ((v > {p}_u_max && {p}_b_hat * step > 0) || "
                f"(v < {p}_u_min && {p}_b_hat * step < 0)) {{\n"
                f"        a_st = sigma + {p}_g * s->w;\n" + _twisting(p, P, "0.0", "        ")
                + "        w_next = s->w;\n"
                f"        v = (big_r + (tgt + xi_next - pk) / {p}_g) / {p}_b_hat;\n"
                "    }\n")
    return out


def _estimates(cfg) -> bool:
    """Whether the implicit law keeps its one-sample disturbance estimate."""
    return DisturbanceEstimate(cfg.estimate) == DisturbanceEstimate.ONE_SAMPLE


def _estimate_update(cfg, p: str) -> str:
    """d_k, s^_(k+1) and the primed flag into the state
    (:func:`smcde.control.implicit.predicted_s`)."""
    comp = Compensation(cfg.comp)
    if comp == Compensation.PAPER:
        drive = f"    est_drive = {p}_b_hat * du;\n"
    elif comp == Compensation.DEADZONE:
        drive = (f"    est_excess = fabs(du) - {p}_deadzone;\n"
                 f"    est_drive = est_excess > 0 ? {p}_b_hat * (du > 0 ? est_excess : "
                 "-est_excess) : 0.0;\n")
    else:
        drive = "    est_drive = 0.0;\n"
    return (f"{drive}    s->est_d = d_est;\n"
            f"    s->est_s = pk + {p}_g * ({p}_b_hat * u - est_drive - big_r0);\n"
            "    s->est_primed = 1.0;\n")


def filter_source(cfg, p: str) -> str:
    """``{p}_filter``: the reference filter of :mod:`smcde.control.reference_filter` (the
    operations of its ``filter_input`` and ``filter_advance``, in their order); empty
    without one (``reference.source = "expression"``)."""
    filt = cfg.ref_filter
    if filt is None:
        return ""
    P = p.upper()
    low, high = float(filt.low), float(filt.high)
    first = high if 0.0 > high else (low if 0.0 < low else 0.0)
    limiter = CommandLimiter(filt.limiter)
    if limiter == CommandLimiter.NONE:
        shaped, locals_ = "    pin = r;\n", ""
    elif limiter == CommandLimiter.RATE:
        locals_ = ", most, d"
        shaped = (f"    most = {p}_ref_rate * {P}_SAMPLE_TIME;\n"
                  "    d = r - s->ref_p;\n"
                  "    d = d > most ? most : (d < -most ? -most : d);\n"
                  "    s->ref_p = s->ref_p + d;\n"
                  "    pin = s->ref_p;\n")
    else:
        locals_ = ", most, e, x, whole, m, target, dq, q"
        # min(R, A Ts m) as Python's min takes it: the first smallest
        first_term = (f"    target = {p}_ref_rate;\n"
                      "    if (most * m < target)\n        target = most * m;\n"
                      if np.isfinite(filt.rate) else "    target = most * m;\n")
        shaped = ("    q = s->ref_q;\n"
                  "    e = r - s->ref_p;\n"
                  f"    most = {p}_ref_accel * {P}_SAMPLE_TIME;\n"
                  "    /* the discrete braking curve (smcde.control.reference_filter) */\n"
                  f"    x = fabs(e) / (most * {P}_SAMPLE_TIME);\n"
                  "    whole = floor((sqrt(1.0 + 8.0 * x) - 1.0) / 2.0);\n"
                  "    m = x / (whole + 1.0) + whole / 2.0;\n"
                  + first_term
                  + "    target = e > 0 ? target : (e < 0 ? -target : 0.0);\n"
                  "    dq = target - q;\n"
                  "    dq = dq > most ? most : (dq < -most ? -most : dq);\n"
                  "    q = q + dq;\n"
                  f"    s->ref_p = s->ref_p + {P}_SAMPLE_TIME * q;\n"
                  "    s->ref_q = q;\n"
                  "    pin = s->ref_p;\n")
    return f"""\
/* The reference filter (reference.source = "command"): the command checked (a fault
 * holds the last good one), the filter started at rest at the first, the limiter, then
 * y_d^(0..n) = the filter's state before the sample and the state advanced (exact ZOH).
 * Returns 1 if the command was a fault. */
static int {p}_filter({p}_state *s, double r, double yd[{P}_ORDER + 1])
{{
    int i{", j" if filt.gamma.shape[0] > 4 else ""}, fault = 0;
    double pin{locals_};

    if (r >= {P}_COMMAND_MIN && r <= {P}_COMMAND_MAX) {{ /* NaN and inf fail it */
        s->ref_good = r;
    }} else {{
        fault = 1;
        s->ref_faults += 1.0;
        if (s->ref_started == 0.0)
            s->ref_good = {literal(first)}; /* no good command yet: 0 within the range */
        r = s->ref_good;
    }}
    if (s->ref_started == 0.0) {{
        s->ref[0] = r;
        for (i = 1; i <= {P}_ORDER; i++)
            s->ref[i] = 0.0;
        s->ref_p = r;
        s->ref_q = 0.0;
        s->ref_started = 1.0;
    }}
{shaped}    for (i = 0; i <= {P}_ORDER; i++)
        yd[i] = s->ref[i];
{_filter_advance(filt.gamma.shape[0], p)}    return fault;
}}
"""


def _filter_advance(size: int, p: str) -> str:
    """y_(k+1) = Phi y_k + Gamma p_k as
    :func:`smcde.control.reference_filter.filter_advance` sums it (in pairs up to order 4,
    else each row in column order from 0.0)."""
    if size > 4:
        P = p.upper()
        return (f"    for (i = 0; i <= {P}_ORDER; i++) {{\n"
                "        double total = 0.0;\n"
                f"        for (j = 0; j <= {P}_ORDER; j++)\n"
                f"            total += {p}_ref_phi[i][j] * yd[j];\n"
                f"        s->ref[i] = total + {p}_ref_gamma[i] * pin;\n"
                "    }\n")
    out = ""
    for i in range(size):
        t = [f"{p}_ref_phi[{i}][{j}] * yd[{j}]" for j in range(size)]
        g = f"{p}_ref_gamma[{i}] * pin"
        if size == 2:
            expr = f"({t[0]} + {t[1]}) + {g}"
        elif size == 3:
            expr = f"({t[0]} + {t[1]})\n        + ({t[2]} + {g})"
        else:
            expr = f"(({t[0]} + {t[1]})\n         + ({t[2]} + {t[3]}))\n        + {g}"
        out += f"    s->ref[{i}] = {expr};\n"
    return out


def step_body(cfg, p: str, *, given: bool = False) -> str:
    """The step: controller_sample's operations (the law, then advance).

    ``{p}_step`` takes y_d^(0..n) from ``{p}_reference`` or, with a command, from the
    reference filter; with ``given``, ``{p}_step_reference`` takes them from the caller
    (``reference[{P}_REFERENCE_SIZE]``), as ``DiscreteController.step(t, x,
    reference=...)`` does: the filter neither runs nor moves, and a reference with an
    entry NaN or inf is a fault, the last good one used (every entry; zeros before any).
    """
    P = p.upper()
    law, comp, switching = _codes(cfg)
    lam_chain = comp in LAMBDA_COMPENSATIONS
    implicit = Discretization(cfg.disc) == Discretization.IMPLICIT
    if law == Law.SMC:
        reach = f"    q = sigma / {p}_phi;\n" if switching == Switching.SAT else ""
        reach += f"    reach = {p}_eta * ({_switching(switching, p)});\n"
    else:
        reach = ("    root = sqrt(fabs(sigma));\n"
                 f"    reach = {p}_k1 * (sigma > 0 ? root : (sigma < 0 ? -root : 0.0)) - s->w;\n")
    decay = f" - {p}_kappa * s->xi" if comp == Compensation.CHEN_GE_REN else ""
    update = ""
    if lam_chain:
        if comp == Compensation.DEADZONE:  # only the deficit beyond the threshold drives Eq. 11
            update += (f"    excess = fabs(du) - {p}_deadzone;\n"
                       f"    drive = excess > 0 ? {p}_b_hat * (du > 0 ? excess : -excess) "
                       ": 0.0;\n")
        else:
            update += f"    drive = {p}_b_hat * du;\n"
        update += (f"    for (i = 0; i < {P}_ORDER; i++) {{ /* lambda <- Phi lambda + Gamma "
                   "drive (Eq. 11, exact ZOH) */\n"
                   "        double total = 0.0;\n"
                   f"        for (j = 0; j < {P}_ORDER; j++)\n"
                   f"            total += {p}_phi_m[i][j] * s->lambda[j];\n"
                   f"        lam_new[i] = total + {p}_gamma[i] * drive;\n"
                   "    }\n"
                   f"    for (i = 0; i < {P}_ORDER; i++)\n"
                   "        s->lambda[i] = lam_new[i];\n")
    if comp == Compensation.CHEN_GE_REN:  # semi-implicit: the decay terms at the new xi
        update += (f"    dv = {p}_b_hat * du;\n"
                   f"    rho = fabs(s->xi) >= {p}_xi_min ? (fabs(sigma * dv) + 0.5 * dv * dv) "
                   "/ (s->xi * s->xi) : 0.0;\n"
                   f"    s->xi = (s->xi + {P}_SAMPLE_TIME * dv) / (1.0 + {P}_SAMPLE_TIME * "
                   f"({p}_kappa + rho));\n")
    if law == Law.SUPER_TWISTING and implicit:  # w_next from the solve of (6)
        update += "    s->w = w_next;\n"
        if comp == Compensation.BACK_CALCULATION:
            update += f"    s->w += {P}_SAMPLE_TIME * {p}_k_aw * {p}_b_hat * du;\n"
    elif law == Law.SUPER_TWISTING:
        update += (f"    step = -{P}_SAMPLE_TIME * {p}_k2 * (sigma > 0 ? 1.0 : (sigma < 0 ? "
                   "-1.0 : 0.0));\n")
        if comp == Compensation.CLAMPING:  # do not integrate further into the limit
            update += (f"    if ((v > {p}_u_max && {p}_b_hat * step > 0) || "
                       f"(v < {p}_u_min && {p}_b_hat * step < 0))\n"
                       "        step = 0.0;\n")
        update += f"    s->w += step + {P}_SAMPLE_TIME * {p}_k_aw * {p}_b_hat * du;\n"
    locals_ = ["yd[" + P + "_ORDER + 1]", "f_hat", "e0 = 0.0", "sv = 0.0", "lower = 0.0",
               "lam1_n = 0.0", "m_eq", "sigma", "reach", "v", "u", "du"]
    locals_ += ["root"] if law == Law.SUPER_TWISTING else \
        (["q"] if switching == Switching.SAT else [])
    locals_ += ["drive", f"lam_new[{P}_ORDER]"] if lam_chain else []
    locals_ += ["excess"] if comp == Compensation.DEADZONE else []
    locals_ += ["dv", "rho"] if comp == Compensation.CHEN_GE_REN else []
    locals_ += ["step"] if law == Law.SUPER_TWISTING else []
    if implicit:
        locals_ = ["yd[" + P + "_ORDER + 1]", "f_hat", "e0 = 0.0", "sv = 0.0", "pk = 0.0",
                   "lam1_n = 0.0", "big_r", "sigma", "xi_next", "tgt", "zeta", "v", "u", "du"]
        locals_ += ["q"] if law == Law.SMC and switching == Switching.SIGN else []
        locals_ += ["a_st", "thr", "b_st", "gk1", "root", "w_next"] \
            if law == Law.SUPER_TWISTING \
            else []
        locals_ += ["step"] if law == Law.SUPER_TWISTING and comp == Compensation.CLAMPING \
            else []
        locals_ += ["drive", f"lam_new[{P}_ORDER]"] if lam_chain else []
        locals_ += ["excess"] if comp == Compensation.DEADZONE else []
        locals_ += ["dv", "rho"] if comp == Compensation.CHEN_GE_REN else []
        locals_ += ["big_r0", "d_est", "est_drive"] if _estimates(cfg) else []
        locals_ += ["est_excess"] if _estimates(cfg) and comp == Compensation.DEADZONE else []
        update = (_estimate_update(cfg, p) if _estimates(cfg) else "") + update
    observed = cfg.observer is not None
    # the reading, checked (a fault holds the last good value of the channel), goes to
    # meas (with an observer: x is its estimate) or to x itself
    locals_ = [f"meas[{P}_MEASURED]", f"x[{P}_ORDER]", *locals_] if observed else \
        [f"x[{P}_ORDER]", *locals_]
    checked = "meas" if observed else "x"
    # the Kalman filter's d_hat added to f_hat (controller.disturbance_feedforward)
    feedforward = f" + s->obs[{P}_ORDER]" if cfg.feedforward else ""
    prelude = (f"    {p}_observe(s, t, meas, x);\n    s->count += 1.0;\n" if observed else "")
    tail = (f"    s->u_prev = u;\n    for (i = 0; i < {P}_ORDER; i++)\n"
            "        s->x_hat[i] = x[i];\n" if observed else "")
    law_text = _implicit_law(cfg, p) if implicit else f"""\
    /* e^(i) = x_(i+1) - y_d^(i) - lambda_1^(i), s = sum c_i e^(i-1) (Eq. 2) */
    for (i = 0; i < {P}_ORDER; i++) {{
        double lam1 = 0.0, ei;
        for (j = 0; j < {P}_ORDER; j++)
            lam1 += {p}_rows[i][j] * s->lambda[j];
        ei = x[i] - yd[i] - lam1;
        if (i == 0)
            e0 = ei;
        else
            lower += {p}_c[i - 1] * ei;
        sv += {p}_c[i] * ei;
    }}
    for (i = 0; i < {P}_ORDER; i++)
        lam1_n += {p}_rows[{P}_ORDER][i] * s->lambda[i];
    m_eq = -lower + yd[{P}_ORDER] + lam1_n - f_hat;
    sigma = sv - s->xi;
{reach}    v = (m_eq - reach - {p}_k * sigma{decay}) / {p}_b_hat;
"""
    name, counted = f"{p}_step", ""
    if given:  # y_d^(0..n) from the caller (held on a fault, as DiscreteController does)
        name = f"{p}_step_reference"
        signature = (f"const double reading[{P}_MEASURED],\n"
                     f"{' ' * (len(p) + 23)}const double reference[{P}_REFERENCE_SIZE])")
        reference = f"""
    for (i = 0; i <= {P}_ORDER; i++) /* an entry NaN or inf: the last good reference */
        if (!isfinite(reference[i]))
            given_fault = 1;
    for (i = 0; i <= {P}_ORDER; i++) {{
        if (!given_fault)
            s->given[i] = reference[i];
        yd[i] = given_fault ? (isnan(s->given[0]) ? 0.0 : s->given[i]) : reference[i];
    }}
    fault = given_fault;"""
        counted = "    s->given_faults += given_fault;\n"
    elif cfg.ref_filter is None:
        signature = f"const double reading[{P}_MEASURED])"
        reference = f"\n    {p}_reference(t, yd);"
    else:  # the command through the reference filter (its fault is the sample's)
        signature = (f"const double reading[{P}_MEASURED],\n"
                     f"{' ' * (len(p) + 13)}const double command[{P}_COMMANDS])")
        reference = f"\n    fault = {p}_filter(s, command[0], yd);"
    ints = "int i, j, fault = 0" + (", given_fault = 0" if given else "")
    return f"""\
double {name}({p}_state *s, double t, {signature}
{{
    double {", ".join(locals_)};
    {p}_state saved = *s;  /* restored if the sample would put NaN or inf in the state */
    {ints};
{reference}
    for (i = 0; i < {P}_MEASURED; i++) {{ /* a reading outside +-READING_LIMIT (NaN, inf) */
        double r = reading[i];
        if (fabs(r) <= {P}_READING_LIMIT) {{
            s->good[i] = r;
        }} else {{ /* is a fault: the channel's last good value (y_d's at the start) */
            fault = 1;
            r = isnan(s->good[i]) ? yd[{p}_measured_state[i]] : s->good[i];
        }}
        {checked}[i] = r;
    }}
{prelude}    f_hat = {p}_f_hat(x, t){feedforward};
{law_text}    u = v > {p}_u_max ? {p}_u_max : (v < {p}_u_min ? {p}_u_min : v);
    du = u - v;
{update}{tail}    if (!isfinite(v) || !{p}_finite(s)) {{ /* a fault: the state before the sample */
        *s = saved;              /* and the last u (0, within the limits, at first) */
        fault = 1;
        u = isfinite(s->good_u) ? s->good_u :
            (0.0 > {p}_u_max ? {p}_u_max : (0.0 < {p}_u_min ? {p}_u_min : 0.0));
        v = sv = e0 = du = NAN;
    }}
    s->good_u = u;
    s->last_u = u;
    s->last_v = v;
    s->last_s = sv;
    s->last_e = e0;
    s->last_delta_u = du;
    s->faults += fault;
{counted}    s->k += 1.0;
    return u;
}}
"""


def finite_check(observed_length: int | None, p: str, estimate: bool = False,
                 filtered: bool = False) -> str:
    """``{p}_finite``: every state the step advances is finite (lambda, w, xi, the
    observer's, ``observed_length`` its ``obs`` length or None without one, the
    disturbance ``estimate``'s, and the reference filter's with ``filtered``)."""
    P = p.upper()
    estimated = ("    if (!isfinite(s->est_d) || !isfinite(s->est_s))\n        return 0;\n"
                 if estimate else "")
    reference = "" if not filtered else (
        f"    for (i = 0; i <= {P}_ORDER; i++)\n"
        "        if (!isfinite(s->ref[i]))\n            return 0;\n"
        "    if (!isfinite(s->ref_good) || !isfinite(s->ref_faults) || !isfinite(s->ref_p) ||\n"
        "        !isfinite(s->ref_q))\n        return 0;\n")
    observer = "" if observed_length is None else (
        "    if (!isfinite(s->u_prev) || !isfinite(s->count))\n        return 0;\n"
        f"    for (i = 0; i < {observed_length}; i++)\n"
        "        if (!isfinite(s->obs[i]))\n            return 0;\n"
        f"    for (i = 0; i < {P}_ORDER; i++)\n"
        "        if (!isfinite(s->x_hat[i]))\n            return 0;\n")
    return f"""\
static int {p}_finite(const {p}_state *s)
{{
    int i;
    for (i = 0; i < {P}_ORDER; i++)
        if (!isfinite(s->lambda[i]))
            return 0;
    if (!isfinite(s->w) || !isfinite(s->xi))
        return 0;
{observer}{estimated}{reference}    return 1;
}}
"""


def constants(problem: Problem, cfg, va, p: str) -> list[str]:
    """The ``static const`` definitions of the numbers :func:`step_body` uses."""
    law, comp, switching = _codes(cfg)
    P = p.upper()
    g = problem.controller.gain_sources

    def scalar(name: str, value: float, what: str) -> str:
        return f"static const double {p}_{name} = {literal(value)}; /* {what} */"

    out = [f"static const double {p}_c[{P}_ORDER] = {c_array(va.c[0])}; /* controller.c */",
           f"static const double {p}_rows[{P}_ORDER + 1][{P}_ORDER] = {c_array(va.rows[0])};"
           " /* first rows of A^0..A^n (Eq. 13) */",
           scalar("k", va.k[0], "controller.k, exponential reaching gain"),
           scalar("b_hat", va.b_hat[0], "controller.b_hat, "
                  + comment(problem.controller.sources.get("b_hat", ""))),
           scalar("u_min", va.u_min[0], "plant.u_min"),
           scalar("u_max", va.u_max[0], "plant.u_max")]
    if law == Law.SMC:
        out.append(scalar("eta", va.eta[0], "controller.eta, switching gain"))
        if switching in (Switching.SAT, Switching.TANH):
            out.append(scalar("phi", va.phi_bl[0], "controller.boundary_layer"))
    else:
        out += [scalar("k1", va.k1[0], f"k1, {comment(g.get('k1', ''))}"),
                scalar("k2", va.k2[0], f"k2, {comment(g.get('k2', ''))}"),
                scalar("k_aw", va.k_aw[0],
                       f"antiwindup_gain, {comment(g.get('antiwindup_gain', ''))}")]
    if comp in LAMBDA_COMPENSATIONS:
        out += [f"static const double {p}_phi_m[{P}_ORDER][{P}_ORDER] = "
                f"{c_array(va.phi_m[0])}; /* Phi = exp(A Ts) (Eq. 11) */",
                f"static const double {p}_gamma[{P}_ORDER] = {c_array(va.gamma[0])}; "
                "/* Gamma, the ZOH input column */"]
    if comp == Compensation.DEADZONE:
        out.append(scalar("deadzone", va.deadzone[0], "controller.deadzone"))
    if Discretization(cfg.disc) == Discretization.IMPLICIT:
        out += [f"static const double {p}_pred_p[{P}_ORDER] = {c_array(va.pred_p[0])}; "
                "/* P, the one-step prediction of s (docs/implicit-law.md, (2)) */",
                scalar("g", va.pred_g[0], "g, the prediction's input weight (2)")]
        if _estimates(cfg):
            out.append(scalar("est_alpha", cfg.estimate_gain,
                              "controller.disturbance_estimate_gain, the estimate's alpha"))

    if comp == Compensation.CHEN_GE_REN:
        out += [scalar("kappa", va.aux_gain[0], "controller.aux_gain"),
                scalar("xi_min", va.aux_threshold[0], "controller.aux_threshold")]
    filt = cfg.ref_filter
    if filt is not None:
        out += [f"static const double {p}_ref_phi[{P}_ORDER + 1][{P}_ORDER + 1] = "
                f"{c_array(filt.phi)}; /* the reference filter's Phi = exp(F Ts) */",
                f"static const double {p}_ref_gamma[{P}_ORDER + 1] = {c_array(filt.gamma)}; "
                "/* its ZOH input column */"]
        if np.isfinite(filt.rate):
            out.append(scalar("ref_rate", filt.rate, "reference.rate_limit"))
        if np.isfinite(filt.accel):
            out.append(scalar("ref_accel", filt.accel, "reference.accel_limit"))
    return out
