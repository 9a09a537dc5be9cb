"""Levant's arbitrary-order robust exact differentiator of order n - 1 on y.

``controller.observer = "levant"`` (Levant 2003, Int. J. Control 76), recursive form,
explicit Euler with step Ts: x_hat = z (z_0 = y_0 at k = 0), then sigma_0 = z_0 - y_k,
v_0 = -lambda_(n-1) L^(1/n) |sigma_0|^((n-1)/n) sign(sigma_0) + z_1, v_i =
-lambda_(n-1-i) L^(1/(n-i)) |z_i - v_(i-1)|^((n-1-i)/(n-i)) sign(z_i - v_(i-1)) +
z_(i+1), v_(n-1) = -lambda_0 L sign(z_(n-1) - v_(n-2)), and z <- z + Ts v (lambda of
:data:`LEVANT_LAMBDAS`); the measured states of x_hat are then overwritten with their
measurements. State: z (n entries).

Gain ``controller.observer_lipschitz`` (L >= |y^(n)|, y^(n) = x_n' = f + b u + d),
default: max |f_hat| along the reference + |b_hat| max(u_max, -u_min) + D (Levant 2003,
Theorem 5: the differentiator is exact when L bounds the next derivative).
"""

from __future__ import annotations

from numba import njit

from ...scenario.codes import Observer
from .declaration import CContext, GainContext, ObserverDeclaration

__all__ = ["DECLARATION", "LEVANT_LAMBDAS", "step"]

#: Levant's (2003) differentiator gains lambda_0..lambda_5 (orders up to 5: n <= 6)
LEVANT_LAMBDAS = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)


@njit(cache=True, error_model="numpy")
def _sign(v):
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


@njit(cache=True, error_model="numpy")
def step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
    """x_hat and z advanced by one Euler step of the differentiator (the module docstring)."""
    if first:
        z[s0] = meas[0]
        for i in range(1, n):
            z[s0 + i] = 0.0
    for i in range(n):
        xhat[i] = z[s0 + i]
    if n > 1:
        _advance(config, controller, meas, z, s0, n, work)
    for c in range(meas.shape[0]):  # measured states are used as measured
        xhat[config.measured[c]] = meas[c]


@njit(cache=True, error_model="numpy")
def _advance(config, controller, meas, z, s0, n, work):
    """z <- z + Ts v, the recursion of the module docstring (n >= 2)."""
    lip = controller.obs_lipschitz
    v = work[:n]
    for i in range(n - 1):
        order = n - i  # the remaining order of this line of the recursion
        target = meas[0] if i == 0 else v[i - 1]
        sigma = z[s0 + i] - target
        lam = config.levant_lambdas[n - 1 - i]
        v[i] = -lam * lip ** (1.0 / order) * abs(sigma) ** ((order - 1.0) / order) \
            * _sign(sigma) + z[s0 + i + 1]
    v[n - 1] = -config.levant_lambdas[0] * lip * _sign(z[s0 + n - 1] - v[n - 2])
    for i in range(n):
        z[s0 + i] = z[s0 + i] + config.ts * v[i]




def _c_step(p: str, n: int) -> str:
    P = p.upper()
    body = "" if n == 1 else f"""\
    for (i = 0; i < {n} - 1; i++) {{
        int order = {n} - i;
        double target = i == 0 ? meas[0] : v[i - 1];
        double sigma = s->obs[i] - target;
        double lam = {p}_lambdas[{n} - 1 - i];
        v[i] = -lam * pow({p}_lipschitz, 1.0 / order) * pow(fabs(sigma), (order - 1.0) / order)
            * (sigma > 0 ? 1.0 : (sigma < 0 ? -1.0 : 0.0)) + s->obs[i + 1];
    }}
    {{
        double last = s->obs[{n} - 1] - v[{n} - 2];
        v[{n} - 1] = -{p}_lambdas[0] * {p}_lipschitz * (last > 0 ? 1.0 : (last < 0 ? -1.0 : 0.0));
    }}
    for (i = 0; i < {n}; i++)
        s->obs[i] = s->obs[i] + {P}_SAMPLE_TIME * v[i];
"""
    return f"""\
static void {p}_observe({p}_state *s, double t, const double meas[], double xhat[])
{{
    double v[{n}];
    int i;
    (void)t;
    (void)v;
    if (s->count == 0.0) {{
        s->obs[0] = meas[0];
        for (i = 1; i < {n}; i++)
            s->obs[i] = 0.0;
    }}
    for (i = 0; i < {n}; i++)
        xhat[i] = s->obs[i];
{body}    for (i = 0; i < {P}_MEASURED; i++)
        xhat[{p}_measured[i]] = meas[i];
}}
"""


def _c_text(context: CContext) -> list[str]:
    p = context.p
    return [f"static const double {p}_lambdas[6] = {{1.1, 1.5, 2.0, 3.0, 5.0, 8.0}};",
            f"static const double {p}_lipschitz = {context.scalar(context.row.obs_lipschitz)};",
            _c_step(p, context.n)]


def _put_defaults(context: GainContext, put) -> None:
    """L = max |f_hat| along y_d + |b_hat| max |u| + D (the search for max |f_hat| only
    when the differentiator runs and L is left out)."""
    scenario = context.scenario
    u_big = max(scenario.plant.u_max, -scenario.plant.u_min)
    search = context.runs(Observer.LEVANT) and scenario.controller.observer_lipschitz is None
    put("observer_lipschitz", (context.f_hat_max() if search else 0.0)
        + abs(context.b_hat) * u_big + context.disturbance_bound,
        "max |f_hat| along y_d + |b_hat| max |u| + D"
        + ("" if search else " (max |f_hat| not computed: Levant's differentiator does not run)"))


#: Levant's differentiator's declaration (:mod:`.registry`)
DECLARATION = ObserverDeclaration(
    code=Observer.LEVANT, gains=("observer_lipschitz",), put_defaults=_put_defaults,
    state_size=lambda n, m, order: n, c_text=_c_text)
