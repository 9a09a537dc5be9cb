"""The model the model-based observers predict with: x' of the chain and f-hat, RK4.

:func:`predict` advances x over one sample with the model x_i' = x_(i+1), x_n' =
f_hat(x, t) + b_hat u + d (u held, the disturbance d + d_rate tau at t0 + tau), in
``config.obs_substeps`` RK4 steps; :func:`model_c_text` prints the same in C99. The
high-gain observer (:mod:`.high_gain`) and the extended Kalman filter
(:mod:`.extended_kalman`) share it.
"""

from __future__ import annotations

from numba import njit

from ...scenario.program import f_value

__all__ = ["model_rate", "predict", "model_c_text"]


@njit(cache=True, error_model="numpy", inline="always")
def model_rate(config, controller, x, t, u, d, n, out, stack):
    """out = the model's x' at (x, t): the chain, then f_hat + b_hat u + d."""
    for i in range(n - 1):
        out[i] = x[i + 1]
    out[n - 1] = f_value(config.f_const, config.code, config.consts, x, t, controller.p_hat,
                         stack) + controller.b_hat * u + d


@njit(cache=True, error_model="numpy")
def predict(config, controller, x, n, t0, u, d, d_rate, work, w0, stack):
    """x <- the model over one sample (RK4, config.obs_substeps steps, u held, the
    disturbance d + d_rate tau at t0 + tau)."""
    steps = config.obs_substeps
    h = config.ts / steps
    k1, k2, k3 = work[w0:w0 + n], work[w0 + n:w0 + 2 * n], work[w0 + 2 * n:w0 + 3 * n]
    k4, xs = work[w0 + 3 * n:w0 + 4 * n], work[w0 + 4 * n:w0 + 5 * n]
    for j in range(steps):
        tj = t0 + j * h
        d0 = d + d_rate * (j * h)
        d1 = d + d_rate * (j * h + 0.5 * h)
        d2 = d + d_rate * (j * h + h)
        model_rate(config, controller, x, tj, u, d0, n, k1, stack)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k1[i]
        model_rate(config, controller, xs, tj + 0.5 * h, u, d1, n, k2, stack)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k2[i]
        model_rate(config, controller, xs, tj + 0.5 * h, u, d1, n, k3, stack)
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        model_rate(config, controller, xs, tj + h, u, d2, n, k4, stack)
        for i in range(n):
            x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def model_c_text(p: str, n: int, substeps: int) -> str:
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
