"""The controller sample of a square multi-input plant: the paper's law per channel.

Channel i (output y_i of relative degree n_i, input u_i) is the loop of
:mod:`smcde.control.controller` with b u replaced by (B u)_i (docs/many-inputs.md):

1. e_i, s_i (Eq. 2 with c_i, on e_i = y_i - y_d_i - lambda_i1) and w_i, what Eq. 14
   gives for (b_hat v) of that channel alone:
   w_i = M_i = -sum c_ij e_i^(j) terms + y_d_i^(n_i) + lambda_i1^(n_i) - f_hat_i
   - eta_i sw(s_i) - k_i s_i; computed by :func:`~smcde.control.controller.command` with
   b_hat = 1 (so it returns M_i itself: M_i / 1.0 is M_i exactly);
2. v solves B_hat(x_k) v = w (LU with partial pivoting, :func:`lu_solve`); u_j =
   sat_j(v_j) (:func:`~smcde.control.controller.saturate`), delta_u = u - v;
3. lambda_i advances by the exact zero-order-hold step of Eq. 11 driven by
   (B_hat(x_k) delta_u)_i (:func:`~smcde.control.controller.advance` with b_hat = 1 and
   that drive as its delta_u).

With ``law = "super-twisting"`` w_i is that law's M_i (with channel i's integral omega_i,
z's ``w`` entry, and k1_i), omega_i advances by :func:`twisting_step`, driven by channel
i's share of the deficit (B_hat(x_k) delta_u)_i; ``deadzone`` drives lambda_i by
(B_hat(x_k) dz(delta_u))_i with a dead zone per input (:func:`deadzone_term`);
``chen-ge-ren`` steps xi_i by the single-input rule with (B_hat(x_k) delta_u)_i as its
b_hat delta_u (docs/many-inputs.md, "Super-twisting and the other compensations per
channel").

With m = 1 each step is the single-input sample's own arithmetic: v_1 = M_1 / b_hat (the
LU solve of a 1 x 1 system is that division) and the drive b_hat delta_u, so the loop is
today's bit for bit (tested).

B_hat singular or ill-conditioned: the sample returns the reciprocal condition number
rcond_1 = 1 / (||B_hat||_1 ||B_hat^-1||_1) of B_hat(x_k), and the caller stops the run
with an error when it is below :data:`RCOND_MIN` (or not finite). There is no fallback:
a pseudo-inverse or a regularised solve would apply a law other than the one written,
silently; the error names the time, the state and rcond.
"""

from __future__ import annotations

from collections import namedtuple

from numba import njit

from ..scenario.codes import Compensation, Law
from .controller import advance, command, saturate
from .fused import definitions_fused, evaluate_fused, matrix_fused

__all__ = ["ChannelsConfig", "ChannelsRow", "channels_sample", "lu_solve", "input_matrix",
           "definitions_into", "RCOND_MIN", "state_offsets", "deadzone_term", "twisting_step"]

#: Smallest reciprocal condition number (1-norm) of B_hat(x_k) accepted: the relative
#: error of the solve is then at most about eps / rcond = 2.2e-6.
RCOND_MIN = 1e-10

#: What the channels share: ``switching``, ``comp`` the codes, ``ts`` Ts; the stack
#: programs (``code`` rows starts[q]:starts[q+1], ``consts``; over t, the parameters and
#: the extended state x_1..x_N, g_1..g_D, where g_d are ``[plant.definitions]``) of g_d
#: (q = d), of f_1..f_m (q = D + i), of B (q = D + m + i m + j) and of B_hat
#: (q = D + m + m^2 + i m + j); ``definitions`` D; ``order`` (m,) n_i, ``offsets`` (m,)
#: the index of y_i in x, ``z_offsets`` (m,) the start of channel i's states
#: [lambda_i (n_i), w, xi] in z; ``fused``, ``fused_starts`` the same programs with their
#: loads fused (:func:`smcde.control.fused.fuse_table`), the ones the loop runs; ``law``
#: the :class:`~smcde.scenario.codes.Law` code.
ChannelsConfig = namedtuple("ChannelsConfig", ["switching", "comp", "ts", "code", "consts",
                                               "starts", "definitions", "order", "offsets",
                                               "z_offsets", "fused", "fused_starts", "law"])
#: The controller's numbers, one row per channel: ``c`` (m, n_max), ``rows``
#: (m, n_max + 1, n_max) the first rows of A_i^0..A_i^(n_i), ``phi_m`` (m, n_max, n_max)
#: and ``gamma`` (m, n_max) the ZOH step of channel i's Eq. 11 (zero-padded past n_i),
#: ``eta``, ``k``, ``phi`` (boundary layers), ``u_min``, ``u_max`` (m,), ``p_hat`` (P,);
#: per channel ``k1``, ``k2``, ``k_aw`` (super-twisting and its back-calculation),
#: ``aux_gain`` (kappa_i), ``aux_threshold`` (``chen-ge-ren``), and per input ``deadzone``
#: (m,) each (zeros where the law or compensation does not use them).
ChannelsRow = namedtuple("ChannelsRow", ["c", "rows", "phi_m", "gamma", "eta", "k", "phi",
                                         "u_min", "u_max", "p_hat", "k1", "k2", "k_aw",
                                         "deadzone", "aux_gain", "aux_threshold"])


def state_offsets(order) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(offsets of y_i in x, offsets of channel i's [lambda_i, w, xi] in z) for orders n_i.

    Examples
    --------
    >>> state_offsets((2, 1, 3))
    ((0, 2, 3), (0, 4, 7))
    """
    x, z, at, zt = [], [], 0, 0
    for n in order:
        x.append(at)
        z.append(zt)
        at += n
        zt += n + 2
    return tuple(x), tuple(z)


@njit(cache=True, error_model="numpy", inline="always")
def input_matrix(code, consts, starts, first, x, t, params, stack, out):
    """out[i, j] <- program ``first + i m + j`` at (x, t; params): B or B_hat (m, m).
    ``code``, ``starts``: a fused table (:func:`smcde.control.fused.fuse_table`)."""
    matrix_fused(code, starts, first, consts, x, t, params, stack, out)


@njit(cache=True, error_model="numpy", inline="always")
def definitions_into(code, consts, starts, count, x, t, params, stack):
    """x[N + d] <- definition d at (x, t; params), d = 0 .. count - 1, in order (x has
    N + count entries; each definition reads the states and the definitions above it).
    ``code``, ``starts``: a fused table (:func:`smcde.control.fused.fuse_table`)."""
    definitions_fused(code, starts, count, consts, x, t, params, stack)


@njit(cache=True, error_model="numpy", inline="always")
def lu_solve(a, lu, rhs, out, perm, column):
    """out <- the solution of a out = rhs; returns rcond_1 of a (0 when singular).

    Gaussian elimination with partial pivoting on ``lu`` (a copy of ``a``), then forward
    and back substitution; for m = 1 that is out = rhs / a. rcond_1 = 1 / (||a||_1
    ||a^-1||_1) from the columns of a^-1 solved with the same factors (m^3 operations,
    m <= 12). NaN entries give NaN.
    """
    m = a.shape[0]
    norm = 0.0
    for j in range(m):
        total = 0.0
        for i in range(m):
            lu[i, j] = a[i, j]
            total += abs(a[i, j])
        norm = total if total > norm or total != total else norm
    for i in range(m):
        perm[i] = i
    for k in range(m):
        pivot = k
        for i in range(k + 1, m):
            if abs(lu[i, k]) > abs(lu[pivot, k]):
                pivot = i
        if lu[pivot, k] == 0.0:
            return 0.0
        if pivot != k:
            for j in range(m):
                lu[k, j], lu[pivot, j] = lu[pivot, j], lu[k, j]
            perm[k], perm[pivot] = perm[pivot], perm[k]
        for i in range(k + 1, m):
            lu[i, k] = lu[i, k] / lu[k, k]
            for j in range(k + 1, m):
                lu[i, j] -= lu[i, k] * lu[k, j]
    _substitute(lu, perm, rhs, out)
    inverse = 0.0
    for c in range(m):
        for i in range(m):
            column[m + i] = 1.0 if i == c else 0.0
        _substitute(lu, perm, column[m:], column[:m])
        total = 0.0
        for i in range(m):
            total += abs(column[i])
        inverse = total if total > inverse or total != total else inverse
    return 1.0 / (norm * inverse)


@njit(cache=True, error_model="numpy", inline="always")
def _substitute(lu, perm, rhs, out):
    """out <- (LU)^-1 P rhs: forward (unit lower), then back substitution."""
    m = lu.shape[0]
    for i in range(m):
        total = rhs[perm[i]]
        for j in range(i):
            total -= lu[i, j] * out[j]
        out[i] = total
    for i in range(m - 1, -1, -1):
        total = out[i]
        for j in range(i + 1, m):
            total -= lu[i, j] * out[j]
        out[i] = total / lu[i, i]


@njit(cache=True, error_model="numpy", inline="always")
def channels_sample(config, ctl, t, yd, sample, x, z, e, s, sigma, w, v, u, du, b_hat, lu,
                    perm, column, scratch, stack):
    """One sample of the multi-input controller (see the module docstring).

    Parameters
    ----------
    config : ChannelsConfig
    ctl : ChannelsRow
    t : float
        t_k = k Ts (f_hat and B_hat are evaluated at it).
    yd : ndarray, shape (m, N, n_max + 1)
        y_d_i^(0..n_i) per channel; row ``sample`` is the sample's.
    x : ndarray, shape (N_x + D,)
        The measured state x(t_k), channel by channel, then room for the D definitions
        (written here, at the controller's parameters).
    z : ndarray, shape (sum (n_i + 2),)
        [lambda_i (n_i), w_i, xi_i] per channel before the sample; overwritten.
    e, s, sigma, w, v, u, du : ndarray, shape (m,)
        Filled: the compensated errors, the sliding variables (Eq. 2), s - xi, M_i of
        Eq. 14, the designed control, u = sat(v) and u - v.
    b_hat : ndarray, shape (m, m)
        Filled with B_hat(x_k).
    lu : ndarray, shape (m, m); perm : int64 (m,); column : (2 m,); scratch : (n_max,)
        Work space.
    stack : ndarray
        The interpreter's stack (the longest program + 1).

    Returns
    -------
    float
        rcond_1 of B_hat(x_k); below :data:`RCOND_MIN` (or NaN) u, du and z are not
        written and the caller must stop.

    References
    ----------
    Eqs. 2, 11 and 14, per channel; docs/many-inputs.md.
    """
    m = e.shape[0]
    code, consts, starts = config.fused, config.consts, config.fused_starts
    first = config.definitions
    cgr = config.comp == Compensation.CHEN_GE_REN
    definitions_into(code, consts, starts, first, x, t, ctl.p_hat, stack)
    for i in range(m):
        n = config.order[i]
        o = config.offsets[i]
        zo = config.z_offsets[i]
        q = first + i
        f_hat = evaluate_fused(code, starts[q], starts[q + 1], consts, x, t, ctl.p_hat, stack)
        e[i], s[i], sigma[i], w[i] = command(
            config.law, config.switching, x[o:o + n], yd[i], sample, z[zo:zo + n + 2],
            ctl.c[i], ctl.rows[i], ctl.eta[i], ctl.k[i], ctl.phi[i], 1.0, f_hat, ctl.k1[i],
            z[zo + n], z[zo + n + 1], ctl.aux_gain[i] if cgr else 0.0)
    input_matrix(code, consts, starts, first + m + m * m, x, t, ctl.p_hat, stack, b_hat)
    rcond = lu_solve(b_hat, lu, w, v, perm, column)
    if not rcond >= RCOND_MIN:
        return rcond
    for j in range(m):
        u[j] = saturate(v[j], ctl.u_min[j], ctl.u_max[j])
        du[j] = u[j] - v[j]
    dead = config.comp == Compensation.DEADZONE
    comp = Compensation.PAPER if dead else config.comp  # the dead zone is applied per input
    for i in range(m):
        n = config.order[i]
        zo = config.z_offsets[i]
        if dead:  # (B_hat(x_k) dz(delta_u))_i, dz per input j with its own threshold
            drive = deadzone_term(b_hat[i, 0], du[0], ctl.deadzone[0])
            for j in range(1, m):
                drive += deadzone_term(b_hat[i, j], du[j], ctl.deadzone[j])
        else:
            drive = b_hat[i, 0] * du[0]  # (B_hat(x_k) delta_u)_i, from its first term
            for j in range(1, m):
                drive += b_hat[i, j] * du[j]
        xi, _ = advance(Law.SMC, comp, config.ts, z[zo:zo + n + 2], scratch, ctl.phi_m[i],
                        ctl.gamma[i, :n], 1.0, drive, 0.0, ctl.aux_gain[i],
                        ctl.aux_threshold[i], sigma[i], z[zo + n + 1], z[zo + n], 0.0, 0.0,
                        v[i], ctl.u_min[i], ctl.u_max[i])
        if config.law == Law.SUPER_TWISTING:
            z[zo + n] = twisting_step(config.comp, config.ts, z[zo + n], sigma[i], ctl.k2[i],
                                      ctl.k_aw[i], b_hat, du, i)
        z[zo + n + 1] = xi
    return rcond


@njit(cache=True, error_model="numpy", inline="always")
def deadzone_term(b_ij, du_j, dead_j):
    """b_hat_ij dz(delta_u_j), dz(x) = sign(x) max(|x| - dead_j, 0): the single-input
    ``deadzone`` drive (:func:`~smcde.control.controller.advance`) of input j, exactly
    0.0 inside its dead zone."""
    excess = abs(du_j) - dead_j
    return b_ij * (excess if du_j > 0 else -excess) if excess > 0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def twisting_step(comp, ts, w_i, sigma_i, k2_i, k_aw_i, b_hat, du, i):
    """w_i of the next sample: the super-twisting integral of channel i (M-units, the
    units of Eq. 14's b_hat v) with its anti-windup, driven by channel i's share of the
    deficit, (B_hat(x_k) delta_u)_i (docs/many-inputs.md, "Super-twisting per channel").

    w_i + (-k2_i sign(sigma_i) Ts + Ts k_aw_i (B_hat delta_u)_i); with ``clamping`` the
    -k2_i sign(sigma_i) Ts increment is skipped when it has the opposite sign of
    (B_hat delta_u)_i, i.e. when it would ask channel i for more of what the saturated
    inputs already fail to give it. With m = 1 that is the single-input rule (v beyond a
    limit and b_hat step pushing v further out) and these are its operations.
    """
    m = du.shape[0]
    step = -ts * k2_i * (1.0 if sigma_i > 0 else (-1.0 if sigma_i < 0 else 0.0))
    if comp == Compensation.CLAMPING:
        share = b_hat[i, 0] * du[0]
        for j in range(1, m):
            share += b_hat[i, j] * du[j]
        if step * share < 0.0:
            step = 0.0  # do not integrate further into the limit
    gain = ts * k_aw_i
    back = gain * b_hat[i, 0] * du[0]  # ts k_aw b_hat du of the single-input law, per term
    for j in range(1, m):
        back += gain * b_hat[i, j] * du[j]
    return w_i + (step + back)
