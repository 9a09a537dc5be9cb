"""The extended Kalman filter on the model, the disturbance as an extra state.

``controller.observer = "extended-kalman"``: X = [x, d] (disturbance order r = 1: d' =
0) or X = [x, d, d'] (r = 2: d'' = 0), the last state a random walk of variance
``obs_q`` per sample; r is the length of ``obs_p0`` minus n. Predict X with the model
(:func:`.model.predict`: RK4; d held for r = 1, d + d' tau at the stage time t0 + tau
for r = 2, after which d <- d + Ts d'), F = I + Ts J + Ts^2 J^2 / 2 (J the Jacobian of
the augmented model at the previous estimate: f-hat's gradient from SymPy), P = F P F^T
+ Q; update with every measured channel (R = diag ``obs_r``), Joseph form; x_hat =
X[:n] (the posterior, measured states included). State: X and P ((n + r) + (n + r)^2).

Gains and their defaults (each a ``controller.<name>`` key):

``observer_measurement_noise`` (the std of the measurement noise, every channel):
    sqrt(noise_std^2 + quantization^2 / 12) per channel, at least 1e-9 x (1 + the
    channel's largest reference value) so that the innovation covariance stays
    invertible with an exact sensor (computed by :mod:`smcde.control.sensing`, which
    also sets the initial covariance from it).
``observer_process_noise`` (L_d: the last disturbance state's random walk has the
    variance (L_d Ts)^2 per sample): for r = 1, 10 max(max |d'|, D); for r = 2, 10
    max(max |d''|, max |d'|, D) (10 when all are 0); the factor 10 is measured (the
    module docstring of :mod:`smcde.control.sensing`).

It is the one observer that estimates d: ``controller.disturbance_feedforward``,
``controller.observer_disturbance_order`` and the widened boundary layer of
:mod:`smcde.control.noise_layer` are its.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...scenario.codes import Observer
from ...scenario.program import evaluate
from .declaration import CContext, GainContext, ObserverDeclaration
from .model import model_c_text, predict

__all__ = ["DECLARATION", "step", "process_variance"]


def process_variance(l_d, ts: float):
    """The variance per sample of the last disturbance state's random walk, (L_d Ts)^2,
    from ``controller.observer_process_noise`` L_d (a float, or an array of variants).

    The one place of the conversion: the filter's Q (``obs_q``), batches that vary L_d
    and the noise-aware layer's stationary std of s all take it from here.

    >>> float(process_variance(10.0, 1e-3))
    0.0001
    """
    return np.square(np.asarray(l_d, dtype=float) * ts)[()]


@njit(cache=True, error_model="numpy")
def _jacobian(config, controller, x, t, n, big, jac, stack):
    """The big x big Jacobian of the augmented model (big = n + r), row-major in ``jac``."""
    for i in range(big * big):
        jac[i] = 0.0
    for i in range(n - 1):
        jac[i * big + i + 1] = 1.0
    for j in range(n):
        start, stop = config.jac_starts[j], config.jac_starts[j + 1]
        jac[(n - 1) * big + j] = evaluate(config.jac_code[start:stop], config.jac_consts, x, t,
                                          controller.p_hat, stack)
    jac[(n - 1) * big + n] = 1.0
    if big > n + 1:  # d' = d_1
        jac[n * big + n + 1] = 1.0


@njit(cache=True, error_model="numpy")
def step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
    """X and P advanced: predict, then update with every channel (the module docstring)."""
    big = controller.obs_p0.shape[0]  # n + r
    m = meas.shape[0]
    state = z[s0:s0 + big]
    cov = z[s0 + big:s0 + big + big * big]
    w = 0
    jac = work[w:w + big * big]
    w += big * big
    fmat = work[w:w + big * big]
    w += big * big
    tmp = work[w:w + big * big]
    w += big * big
    pbar = work[w:w + big * big]
    w += big * big
    smat = work[w:w + m * m]
    w += m * m
    cp = work[w:w + m * big]
    w += m * big
    gain = work[w:w + big * m]
    w += big * m
    innov = work[w:w + m]
    w += m
    if first:
        for i in range(big):
            state[i] = 0.0
        for c in range(m):
            state[config.measured[c]] = meas[c]
        for i in range(big * big):
            cov[i] = 0.0
        for i in range(big):
            cov[i * big + i] = controller.obs_p0[i]
        for i in range(big * big):
            pbar[i] = cov[i]
    else:
        _jacobian(config, controller, state, t - config.ts, n, big, jac, stack)
        ts = config.ts
        for i in range(big):  # F = I + Ts J + Ts^2 J^2 / 2
            for j in range(big):
                total = 0.0
                for q in range(big):
                    total += jac[i * big + q] * jac[q * big + j]
                fmat[i * big + j] = (1.0 if i == j else 0.0) + ts * jac[i * big + j] \
                    + 0.5 * ts * ts * total
        rate = state[n + 1] if big > n + 1 else 0.0
        predict(config, controller, state, n, t - ts, u_prev, state[n], rate, work, w, stack)
        if big > n + 1:
            state[n] = state[n] + ts * rate
        _product(fmat, cov, tmp, big, False)  # P_bar = F P F^T + Q
        _product(tmp, fmat, pbar, big, True)
        pbar[(big - 1) * big + big - 1] += controller.obs_q
    for c in range(m):  # C P_bar (rows of the measured states) and S = C P_bar C^T + R
        row = config.measured[c]
        innov[c] = meas[c] - state[row]
        for j in range(big):
            cp[c * big + j] = pbar[row * big + j]
    for a in range(m):
        for b in range(m):
            smat[a * m + b] = cp[a * big + config.measured[b]] + \
                (controller.obs_r[a] if a == b else 0.0)
    _cholesky_solve(smat, cp, m, big)  # cp <- S^-1 C P_bar (S symmetric positive definite)
    for i in range(big):  # K = P_bar C^T S^-1 = (S^-1 C P_bar)^T
        for c in range(m):
            gain[i * m + c] = cp[c * big + i]
    for i in range(big):
        total = 0.0
        for c in range(m):
            total += gain[i * m + c] * innov[c]
        state[i] = state[i] + total
    # Joseph form: P = (I - K C) P_bar (I - K C)^T + K R K^T
    for i in range(big):  # tmp = I - K C
        for j in range(big):
            tmp[i * big + j] = 1.0 if i == j else 0.0
        for c in range(m):
            tmp[i * big + config.measured[c]] -= gain[i * m + c]
    _product(tmp, pbar, fmat, big, False)  # (I - K C) P_bar
    _product(fmat, tmp, cov, big, True)
    for i in range(big):  # + K R K^T, added term by term as the C export does
        for j in range(big):
            total = cov[i * big + j]
            for c in range(m):
                total += gain[i * m + c] * controller.obs_r[c] * gain[j * m + c]
            cov[i * big + j] = total
    for i in range(n):
        xhat[i] = state[i]


@njit(cache=True, error_model="numpy")
def _product(a, b, out, size, transposed):
    """out = a b (or a b^T), square row-major matrices, each sum over q in order."""
    for i in range(size):
        for j in range(size):
            total = 0.0
            for q in range(size):
                total += a[i * size + q] * (b[j * size + q] if transposed else
                                            b[q * size + j])
            out[i * size + j] = total


@njit(cache=True, error_model="numpy")
def _cholesky_solve(a, rhs, m, cols):
    """rhs <- a^-1 rhs in place (a: m x m symmetric positive definite, overwritten by its
    Cholesky factor; rhs: m x cols, row-major)."""
    for j in range(m):
        total = a[j * m + j]
        for q in range(j):
            total -= a[j * m + q] * a[j * m + q]
        diag = math.sqrt(total) if total > 0 else 1e-300
        a[j * m + j] = diag
        for i in range(j + 1, m):
            total = a[i * m + j]
            for q in range(j):
                total -= a[i * m + q] * a[j * m + q]
            a[i * m + j] = total / diag
    for col in range(cols):
        for i in range(m):  # forward: L y = b
            total = rhs[i * cols + col]
            for q in range(i):
                total -= a[i * m + q] * rhs[q * cols + col]
            rhs[i * cols + col] = total / a[i * m + i]
        for i in range(m - 1, -1, -1):  # back: L^T x = y
            total = rhs[i * cols + col]
            for q in range(i + 1, m):
                total -= a[q * m + i] * rhs[q * cols + col]
            rhs[i * cols + col] = total / a[i * m + i]


def _c_step(p: str, n: int, m: int, order: int) -> str:
    P = p.upper()
    big = n + order
    rate = f"state[{n + 1}]" if order == 2 else "0.0"
    ramp = (f"        state[{n}] = state[{n}] + ts * {rate};\n" if order == 2 else "")
    chain = (f"        jac[{n} * {big} + {n + 1}] = 1.0;\n" if order == 2 else "")
    return f"""\
static void {p}_cholesky_solve(double a[], double rhs[], int m, int cols)
{{
    int i, j, q, col;
    for (j = 0; j < m; j++) {{
        double total = a[j * m + j], diag;
        for (q = 0; q < j; q++)
            total -= a[j * m + q] * a[j * m + q];
        diag = total > 0 ? sqrt(total) : 1e-300;
        a[j * m + j] = diag;
        for (i = j + 1; i < m; i++) {{
            total = a[i * m + j];
            for (q = 0; q < j; q++)
                total -= a[i * m + q] * a[j * m + q];
            a[i * m + j] = total / diag;
        }}
    }}
    for (col = 0; col < cols; col++) {{
        for (i = 0; i < m; i++) {{
            double total = rhs[i * cols + col];
            for (q = 0; q < i; q++)
                total -= a[i * m + q] * rhs[q * cols + col];
            rhs[i * cols + col] = total / a[i * m + i];
        }}
        for (i = m - 1; i >= 0; i--) {{
            double total = rhs[i * cols + col];
            for (q = i + 1; q < m; q++)
                total -= a[q * m + i] * rhs[q * cols + col];
            rhs[i * cols + col] = total / a[i * m + i];
        }}
    }}
}}

static void {p}_observe({p}_state *s, double t, const double meas[], double xhat[])
{{
    double *state = s->obs, *cov = s->obs + {big};
    double jac[{big * big}], fmat[{big * big}], tmp[{big * big}], pbar[{big * big}];
    double smat[{m * m}], cp[{m * big}], gain[{big * m}], innov[{m}];
    int i, j, q, c, a, b;
    if (s->count == 0.0) {{
        for (i = 0; i < {big}; i++)
            state[i] = 0.0;
        for (c = 0; c < {m}; c++)
            state[{p}_measured[c]] = meas[c];
        for (i = 0; i < {big * big}; i++)
            cov[i] = 0.0;
        for (i = 0; i < {big}; i++)
            cov[i * {big} + i] = {p}_obs_p0[i];
        for (i = 0; i < {big * big}; i++)
            pbar[i] = cov[i];
    }} else {{
        const double ts = {P}_SAMPLE_TIME;
        for (i = 0; i < {big * big}; i++)
            jac[i] = 0.0;
        for (i = 0; i < {n} - 1; i++)
            jac[i * {big} + i + 1] = 1.0;
        {p}_gradient(state, t - ts, jac + ({n} - 1) * {big});
        jac[({n} - 1) * {big} + {n}] = 1.0;
{chain}        for (i = 0; i < {big}; i++)  /* F = I + Ts J + Ts^2 J^2 / 2 */
            for (j = 0; j < {big}; j++) {{
                double total = 0.0;
                for (q = 0; q < {big}; q++)
                    total += jac[i * {big} + q] * jac[q * {big} + j];
                fmat[i * {big} + j] = (i == j ? 1.0 : 0.0) + ts * jac[i * {big} + j]
                    + 0.5 * ts * ts * total;
            }}
        {p}_predict(state, t - ts, s->u_prev, state[{n}], {rate});
{ramp}        for (i = 0; i < {big}; i++)  /* P_bar = F P F^T + Q */
            for (j = 0; j < {big}; j++) {{
                double total = 0.0;
                for (q = 0; q < {big}; q++)
                    total += fmat[i * {big} + q] * cov[q * {big} + j];
                tmp[i * {big} + j] = total;
            }}
        for (i = 0; i < {big}; i++)
            for (j = 0; j < {big}; j++) {{
                double total = 0.0;
                for (q = 0; q < {big}; q++)
                    total += tmp[i * {big} + q] * fmat[j * {big} + q];
                pbar[i * {big} + j] = total;
            }}
        pbar[{big - 1} * {big} + {big - 1}] += {p}_obs_q;
    }}
    for (c = 0; c < {m}; c++) {{
        int row = {p}_measured[c];
        innov[c] = meas[c] - state[row];
        for (j = 0; j < {big}; j++)
            cp[c * {big} + j] = pbar[row * {big} + j];
    }}
    for (a = 0; a < {m}; a++)
        for (b = 0; b < {m}; b++)
            smat[a * {m} + b] = cp[a * {big} + {p}_measured[b]] + (a == b ? {p}_obs_r[a] : 0.0);
    {p}_cholesky_solve(smat, cp, {m}, {big});
    for (i = 0; i < {big}; i++)
        for (c = 0; c < {m}; c++)
            gain[i * {m} + c] = cp[c * {big} + i];
    for (i = 0; i < {big}; i++) {{
        double total = 0.0;
        for (c = 0; c < {m}; c++)
            total += gain[i * {m} + c] * innov[c];
        state[i] = state[i] + total;
    }}
    for (i = 0; i < {big}; i++) {{  /* Joseph form */
        for (j = 0; j < {big}; j++)
            tmp[i * {big} + j] = i == j ? 1.0 : 0.0;
        for (c = 0; c < {m}; c++)
            tmp[i * {big} + {p}_measured[c]] -= gain[i * {m} + c];
    }}
    for (i = 0; i < {big}; i++)
        for (j = 0; j < {big}; j++) {{
            double total = 0.0;
            for (q = 0; q < {big}; q++)
                total += tmp[i * {big} + q] * pbar[q * {big} + j];
            fmat[i * {big} + j] = total;
        }}
    for (i = 0; i < {big}; i++)
        for (j = 0; j < {big}; j++) {{
            double total = 0.0;
            for (q = 0; q < {big}; q++)
                total += fmat[i * {big} + q] * tmp[j * {big} + q];
            for (c = 0; c < {m}; c++)
                total += gain[i * {m} + c] * {p}_obs_r[c] * gain[j * {m} + c];
            cov[i * {big} + j] = total;
        }}
    for (i = 0; i < {n}; i++)
        xhat[i] = state[i];
}}
"""


def _c_text(context: CContext) -> list[str]:
    p, P, row, order = context.p, context.P, context.row, context.order
    return [model_c_text(p, context.n, context.substeps),
            f"static const double {p}_obs_q = {context.scalar(row.obs_q)};",
            f"static const double {p}_obs_r[{P}_MEASURED] = {context.array(row.obs_r)};",
            f"static const double {p}_obs_p0[{P}_ORDER + {order}] = "
            f"{context.array(row.obs_p0)};",
            context.gradient(),
            _c_step(p, context.n, context.m, order)]


def _put_defaults(context: GainContext, put) -> None:
    """The measurement noise's largest channel and L_d = 10 max(...) (module docstring)."""
    put("observer_measurement_noise", float(np.max(context.channel_noise)),
        "sqrt(noise_std^2 + quantization^2 / 12) per channel, at least 1e-9 (1 + max |y_d|)")
    order = context.disturbance_order
    bound, rate, rate2 = context.disturbance_bound, context.rate, context.rate2
    lip = max(rate, bound) if order == 1 else max(rate2, rate, bound)
    terms = "max |d'|, D" if order == 1 else "max |d''|, max |d'|, D"
    put("observer_process_noise", 10.0 * (lip if lip > 0 else 1.0),
        f"10 max({terms}), max({terms}) = {lip:.4g} (1 if all are 0; disturbance order "
        f"{order})")


#: the extended Kalman filter's declaration (:mod:`.registry`)
DECLARATION = ObserverDeclaration(
    code=Observer.EXTENDED_KALMAN,
    gains=("observer_process_noise", "observer_measurement_noise"),
    put_defaults=_put_defaults,
    state_size=lambda n, m, order: (n + order) + (n + order) ** 2, c_text=_c_text,
    estimates_disturbance=True, uses_gradient=True)
