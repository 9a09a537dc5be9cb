"""The discrete high-gain observer on the model (f-hat, b_hat).

``controller.observer = "high-gain"``: predict with the model over the sample
(:func:`.model.predict`: RK4, ``obs_substeps`` steps, u_{k-1} held: x_i' = x_(i+1),
x_n' = f_hat(x, t) + b_hat u), correct x_hat = x_bar + K (y_k - x_bar_1), K of
:func:`high_gain_vector`; the measured states of x_hat are then overwritten with their
measurements. State: the estimate (n entries).

Gain ``controller.observer_epsilon`` (seconds; the error poles sit at exp(-Ts /
epsilon)), default: max(2 Ts, (sigma / Delta)^(1/n)), sigma the noise std of y and
Delta = max(D, 1) the bound of what the model leaves out; the balance of noise
amplification (~ sigma / epsilon^i in the i-th derivative) against the model error
(~ epsilon^(n-i) Delta) of Khalil & Praly (2014), Int. J. Robust Nonlinear Control 24,
Section 5.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...scenario.codes import Observer
from .declaration import CContext, GainContext, ObserverDeclaration
from .model import model_c_text, predict

__all__ = ["DECLARATION", "high_gain_vector", "step"]


@njit(cache=True, error_model="numpy")
def step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
    """x_hat and the estimate advanced: predict, then correct (the module docstring)."""
    x = z[s0:s0 + n]
    if first:  # the measured states as measured, 0 elsewhere: where prediction starts
        for i in range(n):
            x[i] = 0.0
        for c in range(meas.shape[0]):
            x[config.measured[c]] = meas[c]
    else:
        predict(config, controller, x, n, t - config.ts, u_prev, 0.0, 0.0, work, n - n,
                stack)  # n - n: not Literal[0]
        innovation = meas[0] - x[0]
        for i in range(n):
            x[i] = x[i] + controller.obs_gain[i] * innovation
    for i in range(n):
        xhat[i] = x[i]
    for c in range(meas.shape[0]):  # measured states are used as measured
        xhat[config.measured[c]] = meas[c]


def high_gain_vector(n: int, sample_time: float, epsilon: float) -> np.ndarray:
    """K of the discrete high-gain observer: eig((I - K e_1^T) Ad) all at exp(-Ts/epsilon).

    Ad = exp(A Ts) of the chain of n integrators; K by Ackermann's formula for the pair
    (Ad, e_1^T Ad): K = phi(Ad) O^-1 e_n, phi(z) = (z - p)^n, O's rows e_1^T Ad^(i+1).

    Examples
    --------
    >>> k = high_gain_vector(2, 1e-3, 0.01)
    >>> ad = np.array([[1.0, 1e-3], [0.0, 1.0]])
    >>> np.allclose(np.linalg.eigvals((np.eye(2) - np.outer(k, [1, 0])) @ ad),
    ...             np.exp(-0.1), rtol=1e-5)
    True
    """
    ad = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            ad[i, j] = sample_time ** (j - i) / math.factorial(j - i)
    p = math.exp(-sample_time / epsilon)
    obs = np.array([np.linalg.matrix_power(ad, i + 1)[0] for i in range(n)])
    phi = np.linalg.matrix_power(ad - p * np.eye(n), n)
    unit = np.zeros(n)
    unit[-1] = 1.0
    return phi @ np.linalg.solve(obs, unit)


def _c_step(p: str, n: int) -> str:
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


def _c_text(context: CContext) -> list[str]:
    p, P = context.p, context.P
    return [model_c_text(p, context.n, context.substeps),
            f"static const double {p}_obs_gain[{P}_ORDER] = "
            f"{context.array(context.row.obs_gain)}; /* the high-gain K */",
            _c_step(p, context.n)]


def _put_defaults(context: GainContext, put) -> None:
    """epsilon = max(2 Ts, (sigma_y / max(D, 1))^(1/n))."""
    scenario = context.scenario
    n, ts = scenario.plant.order, float(scenario.simulation.sample_time)
    sigma_y = float(context.sigma[0])
    delta = max(context.disturbance_bound, 1.0)
    put("observer_epsilon", max(2.0 * ts, (sigma_y / delta) ** (1.0 / n)),
        f"max(2 Ts, (sigma_y / max(D, 1))^(1/n)), sigma_y = {sigma_y:.3g}")


#: the high-gain observer's declaration (:mod:`.registry`)
DECLARATION = ObserverDeclaration(
    code=Observer.HIGH_GAIN, gains=("observer_epsilon",), put_defaults=_put_defaults,
    state_size=lambda n, m, order: n, c_text=_c_text,
    gain_vector=high_gain_vector)
