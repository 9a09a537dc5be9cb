"""The observers of the controller sample: x_hat from the measured channels (compiled).

At sample k the controller receives the measurement m_k of the states of
``sensor.measured`` and, for the model-based observers, remembers its previous command
u_{k-1} (0 before the first). :func:`observe` writes x_hat_k and advances the
observer's state, kept in the controller state z from ``base`` on:
``z[base]`` = u_{k-1}, ``z[base + 1]`` = samples seen, then the observer's own states.
The rules (:class:`~smcde.scenario.codes.Observer`):

``finite-difference``
    x_hat_i = m_k for a measured state; for another, with j the highest measured state
    below i and r = i - j, the r-th backward difference of channel j over Ts^r (the
    history starts filled with m_0, so derivatives are 0 at k = 0). State: the last n
    values of each channel.
``levant``
    Levant's (2003) arbitrary-order robust exact differentiator of order n - 1 on y,
    recursive form, explicit Euler with step Ts: x_hat = z (z_0 = y_0 at k = 0), then
    sigma_0 = z_0 - y_k, v_0 = -lambda_(n-1) L^(1/n) |sigma_0|^((n-1)/n) sign(sigma_0) +
    z_1, v_i = -lambda_(n-1-i) L^(1/(n-i)) |z_i - v_(i-1)|^((n-1-i)/(n-i))
    sign(z_i - v_(i-1)) + z_(i+1), v_(n-1) = -lambda_0 L sign(z_(n-1) - v_(n-2)), and
    z <- z + Ts v (lambda of :data:`smcde.control.sensing.LEVANT_LAMBDAS`).
``high-gain``
    Predict with the model over the sample (RK4, ``obs_substeps`` steps, u_{k-1} held:
    x_i' = x_(i+1), x_n' = f_hat(x, t) + b_hat u), correct x_hat = x_bar + K (y_k -
    x_bar_1), K of :func:`smcde.control.sensing.high_gain_vector`.
``extended-kalman``
    X = [x, d] (disturbance order r = 1: d' = 0) or X = [x, d, d'] (r = 2: d'' = 0),
    the last state a random walk of variance ``obs_q`` per sample; r is the length of
    ``obs_p0`` minus n. Predict X with the model (RK4; d held for r = 1, d + d' tau at
    the stage time t0 + tau for r = 2, after which d <- d + Ts d'), F = I + Ts J + Ts^2
    J^2 / 2 (J the Jacobian of the augmented model at the previous estimate: f-hat's
    gradient from SymPy), P = F P F^T + Q; update with every measured channel (R = diag
    ``obs_r``), Joseph form; x_hat = X[:n].

The first three overwrite the measured states of x_hat with their measurements; the
Kalman filter returns its posterior. At k = 0 every observer starts from the measured
states (0 elsewhere) without a prediction; the Kalman filter's covariance from
``obs_p0``.
"""

from __future__ import annotations

import math

from numba import njit

from ...scenario.codes import Observer
from ...scenario.program import evaluate, f_value

__all__ = ["observe", "work_size"]


def work_size(n: int, m: int) -> int:
    """Scratch entries :func:`observe` needs for a plant of order n and m channels."""
    big = n + 2  # the largest augmented state: x, d, d'
    return 4 * big * big + m * m + 2 * m * big + m + 6 * big


@njit(cache=True, error_model="numpy", inline="always")
def _model_rate(config, controller, x, t, u, d, n, out, stack):
    """out = the model's x' at (x, t): the chain, then f_hat + b_hat u + d."""
    for i in range(n - 1):
        out[i] = x[i + 1]
    out[n - 1] = f_value(config.f_const, config.code, config.consts, x, t, controller.p_hat,
                         stack) + controller.b_hat * u + d


@njit(cache=True, error_model="numpy")
def _predict(config, controller, x, n, t0, u, d, d_rate, work, w0, stack):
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
        _model_rate(config, controller, x, tj, u, d0, n, k1, stack)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k1[i]
        _model_rate(config, controller, xs, tj + 0.5 * h, u, d1, n, k2, stack)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k2[i]
        _model_rate(config, controller, xs, tj + 0.5 * h, u, d1, n, k3, stack)
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        _model_rate(config, controller, xs, tj + h, u, d2, n, k4, stack)
        for i in range(n):
            x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy")
def _finite_difference(config, meas, z, s0, xhat, n, first):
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


@njit(cache=True, error_model="numpy")
def _sign(v):
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


@njit(cache=True, error_model="numpy")
def _levant(config, controller, meas, z, s0, xhat, n, first, work):
    if first:
        z[s0] = meas[0]
        for i in range(1, n):
            z[s0 + i] = 0.0
    for i in range(n):
        xhat[i] = z[s0 + i]
    if n == 1:
        return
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


@njit(cache=True, error_model="numpy")
def _high_gain(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
    x = z[s0:s0 + n]
    if first:  # the measured states as measured, 0 elsewhere: where prediction starts
        for i in range(n):
            x[i] = 0.0
        for c in range(meas.shape[0]):
            x[config.measured[c]] = meas[c]
    else:
        _predict(config, controller, x, n, t - config.ts, u_prev, 0.0, 0.0, work, n - n,
                 stack)  # n - n: not Literal[0]
        innovation = meas[0] - x[0]
        for i in range(n):
            x[i] = x[i] + controller.obs_gain[i] * innovation
    for i in range(n):
        xhat[i] = x[i]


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
def _kalman(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack):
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
        _predict(config, controller, state, n, t - ts, u_prev, state[n], rate, work, w, stack)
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


@njit(cache=True, error_model="numpy")
def observe(config, controller, t, meas, z, base, xhat, work, stack):
    """x_hat at sample time t from the measurement; advances the observer state z[base:].

    ``z[base]`` holds u_{k-1} and ``z[base + 1]`` the samples seen (see the module
    docstring); the caller writes u_k into ``z[base]`` once it is known.
    """
    n = xhat.shape[0]
    first = z[base + 1] == 0.0
    s0 = base + 2
    u_prev = z[base]
    kind = config.observer
    if kind == Observer.FINITE_DIFFERENCE:
        _finite_difference(config, meas, z, s0, xhat, n, first)
    elif kind == Observer.LEVANT:
        _levant(config, controller, meas, z, s0, xhat, n, first, work)
    elif kind == Observer.HIGH_GAIN:
        _high_gain(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack)
    else:
        _kalman(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack)
    if kind != Observer.EXTENDED_KALMAN:
        for c in range(meas.shape[0]):  # measured states are used as measured
            xhat[config.measured[c]] = meas[c]
    z[base + 1] = z[base + 1] + 1.0
