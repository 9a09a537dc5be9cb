"""The observers of :mod:`smcde.control.observers.steps` in C99, the same operations in order.

:func:`observer_source` prints the static functions the step calls to turn the
measurement into x_hat (``{p}_observe``), with the observer's numbers as exact
literals and, for the extended Kalman filter, f-hat's gradient printed in the order of
its stack program (:class:`smcde.export.c_printer.StackOrderPrinter`). The observer's
states live in the caller's struct (``u_prev``, ``count``, ``obs[]``), laid out as in
the controller state of the compiled sample, so no memory is allocated.
"""

from __future__ import annotations

import sympy as sp

from ..model.problem import Problem
from ..scenario.codes import Observer
from ..scenario.expressions import T, state_gradient, state_symbols
from .c_printer import StackOrderPrinter, check_printable, parameter_names
from .c_template import c_array

__all__ = ["observer_source", "observer_struct_fields", "observer_length"]


def observer_length(kind: Observer, n: int, m: int, order: int = 1) -> int:
    """Entries of the struct's ``obs`` array (0 without an observer; ``order`` the Kalman
    filter's disturbance order r)."""
    if kind == Observer.NONE:
        return 0
    big = n + order
    return {Observer.FINITE_DIFFERENCE: n * m, Observer.EXTENDED_KALMAN: big * big + big
            }.get(kind, n)


def observer_struct_fields(kind: Observer, n: int, m: int, P: str, order: int = 1) -> str:
    """The struct members of an observer (empty without one)."""
    if kind == Observer.NONE:
        return ""
    size = observer_length(kind, n, m, order)
    return (f"    double u_prev;  /* u of the last step, held by the observer's prediction */\n"
            f"    double count;   /* samples the observer has seen */\n"
            f"    double obs[{size}];  /* the observer's states ({kind.key}) */\n"
            f"    double x_hat[{P}_ORDER];  /* the state the law used at the last step */\n")


def _gradients(problem: Problem, p: str, helpers: set[str]) -> str:
    n, plant = problem.order, problem.plant
    states = state_symbols(n)
    params = {name: sp.Symbol(name, real=True) for name in plant.parameters}
    names = {s: f"x[{i}]" for i, s in enumerate(states)} | {T: "t"}
    names |= {params[name]: c for name, c in zip(plant.parameters,
                                                    parameter_names(plant.parameters, p))}
    lines = []
    for j, symbol in enumerate(states):
        expr = state_gradient(plant.f, symbol)
        check_printable(expr, "plant.f", set(names), f"its derivative by x{j + 1}")
        printer = StackOrderPrinter(names, p)
        lines.append(f"    jac_row[{j}] = {printer.doprint(expr)};")
        helpers |= printer.used_helpers
    return (f"static void {p}_gradient(const double x[], double t, double jac_row[])\n{{\n"
            "    (void)x;\n    (void)t;\n" + "\n".join(lines) + "\n}\n")


def observer_source(problem: Problem, p: str) -> tuple[str, set[str]]:
    """The C of the scenario's observer (constants, helpers and ``{p}_observe``), and the
    printer helpers (``sign``, ``min``, ``max``) its gradient needs."""
    kind = Observer.of(problem.observer.kind)
    helpers: set[str] = set()
    if kind == Observer.NONE:
        return "", helpers
    from ..model.controller_inputs import nominal_row

    P = p.upper()
    n, row = problem.order, nominal_row(problem)
    measured = [i - 1 for i in problem.scenario.sensor.measured]
    m = len(measured)
    out = [f"static const int {p}_measured[{P}_MEASURED] = "
           "{" + ", ".join(str(i) for i in measured) + "}; /* 0-based measured states */"]
    if kind == Observer.FINITE_DIFFERENCE:
        out.append(_finite_difference(p, n, m))
    elif kind == Observer.LEVANT:
        out.append(f"static const double {p}_lambdas[6] = {{1.1, 1.5, 2.0, 3.0, 5.0, 8.0}};")
        out.append(f"static const double {p}_lipschitz = {c_array([row.obs_lipschitz])[1:-1]};")
        out.append(_levant(p, n))
    else:
        out.append(_model(p, n, problem.substeps))
        if kind == Observer.HIGH_GAIN:
            out.append(f"static const double {p}_obs_gain[{P}_ORDER] = "
                       f"{c_array(row.obs_gain)}; /* the high-gain K */")
            out.append(_high_gain(p, n))
        else:
            out.append(f"static const double {p}_obs_q = {c_array([row.obs_q])[1:-1]};")
            out.append(f"static const double {p}_obs_r[{P}_MEASURED] = {c_array(row.obs_r)};")
            order = problem.observer.disturbance_order
            out.append(f"static const double {p}_obs_p0[{P}_ORDER + {order}] = "
                       f"{c_array(row.obs_p0)};")
            out.append(_gradients(problem, p, helpers))
            out.append(_kalman(p, n, m, order))
    return "\n".join(out) + "\n", helpers


def _finite_difference(p: str, n: int, m: int) -> str:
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


def _levant(p: str, n: int) -> str:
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


def _model(p: str, n: int, substeps: int) -> str:
    """The model's rate and its RK4 prediction over one sample (u and d held)."""
    P = p.upper()
    return f"""\
static void {p}_model_rate(const double x[], double t, double u, double d, double out[])
{{
    int i;
    for (i = 0; i < {n} - 1; i++)
        out[i] = x[i + 1];
    out[{n} - 1] = {p}_f_hat(x, t) + {p}_b_hat * u + d;
}}

static void {p}_predict(double x[], double t0, double u, double d, double d_rate)
{{
    double k1[{n}], k2[{n}], k3[{n}], k4[{n}], xs[{n}];
    const double h = {P}_SAMPLE_TIME / {substeps};
    int i, j;
    for (j = 0; j < {substeps}; j++) {{
        double tj = t0 + j * h;
        double d0 = d + d_rate * (j * h);
        double d1 = d + d_rate * (j * h + 0.5 * h);
        double d2 = d + d_rate * (j * h + h);
        {p}_model_rate(x, tj, u, d0, k1);
        for (i = 0; i < {n}; i++)
            xs[i] = x[i] + 0.5 * h * k1[i];
        {p}_model_rate(xs, tj + 0.5 * h, u, d1, k2);
        for (i = 0; i < {n}; i++)
            xs[i] = x[i] + 0.5 * h * k2[i];
        {p}_model_rate(xs, tj + 0.5 * h, u, d1, k3);
        for (i = 0; i < {n}; i++)
            xs[i] = x[i] + h * k3[i];
        {p}_model_rate(xs, tj + h, u, d2, k4);
        for (i = 0; i < {n}; i++)
            x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }}
}}
"""


def _high_gain(p: str, n: int) -> str:
    P = p.upper()
    return f"""\
static void {p}_observe({p}_state *s, double t, const double meas[], double xhat[])
{{
    int i;
    if (s->count == 0.0) {{
        for (i = 0; i < {n}; i++)
            s->obs[i] = 0.0;
        for (i = 0; i < {P}_MEASURED; i++)
            s->obs[{p}_measured[i]] = meas[i];
    }} else {{
        double innovation;
        {p}_predict(s->obs, t - {P}_SAMPLE_TIME, s->u_prev, 0.0, 0.0);
        innovation = meas[0] - s->obs[0];
        for (i = 0; i < {n}; i++)
            s->obs[i] = s->obs[i] + {p}_obs_gain[i] * innovation;
    }}
    for (i = 0; i < {n}; i++)
        xhat[i] = s->obs[i];
    for (i = 0; i < {P}_MEASURED; i++)
        xhat[{p}_measured[i]] = meas[i];
}}
"""


def _kalman(p: str, n: int, m: int, order: int) -> str:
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
