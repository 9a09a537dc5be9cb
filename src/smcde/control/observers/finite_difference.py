"""Finite differences: x_hat from backward differences of the measured channels.

``controller.observer = "finite-difference"``: x_hat_i = m_k for a measured state; for
another, with j the highest measured state below i and r = i - j, the r-th backward
difference of channel j over Ts^r (the history starts filled with m_0, so derivatives
are 0 at k = 0). State: the last n values of each channel. No gains. x_hat is a linear
function of the last measurements, so the feasibility report bounds its error from the
sensor (:mod:`smcde.analysis.feasibility_sensing`).
"""

from __future__ import annotations

from numba import njit

from ...scenario.codes import Observer
from .declaration import CContext, ObserverDeclaration

__all__ = ["DECLARATION", "step"]


@njit(cache=True, error_model="numpy")
def step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
    """x_hat and the history advanced (the module docstring)."""
    m = meas.shape[0]
    if first:
        for c in range(m):
            for q in range(n):
                z[s0 + c * n + q] = meas[c]
    for c in range(m):  # shift the history: slot 0 is y_k
        for q in range(n - 1, 0, -1):
            z[s0 + c * n + q] = z[s0 + c * n + q - 1]
        z[s0 + c * n] = meas[c]
    c = -1
    for i in range(n):
        if c + 1 < m and config.measured[c + 1] == i:
            c += 1
            xhat[i] = meas[c]
            continue
        r = i - config.measured[c]
        total = 0.0
        binom = 1.0
        scale = 1.0
        for q in range(r + 1):
            total += (-1.0 if q % 2 else 1.0) * binom * z[s0 + c * n + q]
            binom = binom * (r - q) / (q + 1)
        for _ in range(r):  # Ts^r by products (the C export repeats them exactly)
            scale = scale * config.ts
        xhat[i] = total / scale
    for c in range(meas.shape[0]):  # measured states are used as measured
        xhat[config.measured[c]] = meas[c]


def _c_step(p: str, n: int, m: int) -> str:
    return f"""\
static void {p}_observe({p}_state *s, double t, const double meas[], double xhat[])
{{
    int c, q, i, r, first = s->count == 0.0;
    (void)t;
    if (first)
        for (c = 0; c < {m}; c++)
            for (q = 0; q < {n}; q++)
                s->obs[c * {n} + q] = meas[c];
    for (c = 0; c < {m}; c++) {{
        for (q = {n} - 1; q > 0; q--)
            s->obs[c * {n} + q] = s->obs[c * {n} + q - 1];
        s->obs[c * {n}] = meas[c];
    }}
    c = -1;
    for (i = 0; i < {n}; i++) {{
        double total = 0.0, binom = 1.0, scale = 1.0;
        if (c + 1 < {m} && {p}_measured[c + 1] == i) {{
            c += 1;
            xhat[i] = meas[c];
            continue;
        }}
        r = i - {p}_measured[c];
        for (q = 0; q < r + 1; q++) {{
            total += (q % 2 ? -1.0 : 1.0) * binom * s->obs[c * {n} + q];
            binom = binom * (double)(r - q) / (double)(q + 1);
        }}
        for (q = 0; q < r; q++)
            scale = scale * {p.upper()}_SAMPLE_TIME;
        xhat[i] = total / scale;
    }}
}}
"""


def _c_text(context: CContext) -> list[str]:
    return [_c_step(context.p, context.n, context.m)]


def _no_gains(context, put) -> None:
    """Finite differences have no gains."""


#: the finite differences' declaration (:mod:`.registry`)
DECLARATION = ObserverDeclaration(
    code=Observer.FINITE_DIFFERENCE, gains=(), put_defaults=_no_gains,
    state_size=lambda n, m, order: n * m, c_text=_c_text, linear=True)
