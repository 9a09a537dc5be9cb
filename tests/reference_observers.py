"""Independent state observers of a sampled controller, for tests.

Plain Python and NumPy, written from the specification of the "sensors and observers"
issue, not from smcde's compiled observers: finite differences, Levant's robust exact
differentiator, a discrete high-gain observer and an extended Kalman filter with the
disturbance as an extra state. Nothing here imports smcde.

Conventions shared by every class:

* ``n`` is the plant order, states ``x_1..x_n`` (``x_1 = y``, ``x_{i+1} = x_i'``);
* ``measured`` is the sorted list of 1-based measured state indices (it contains 1);
* ``m_k`` holds the measurements of those states, in the order of ``measured``;
* :meth:`step` is called once per sample, ``k = 0, 1, 2, ...`` in order, with the
  command ``u_{k-1}`` held over the last interval (0 at ``k = 0``), and returns
  ``x_hat_k`` (shape ``(n,)``).

Arithmetic is ordered differently from compiled code (NumPy products and sums), so
agreement with it is to rounding, not bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Levant's differentiator coefficients; ``LEVANT_LAMBDA[0]`` is the last equation's.
LEVANT_LAMBDA = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)


def sign(v: float) -> float:
    """The sign of ``v``, with ``sign(0) = 0``."""
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


@dataclass(frozen=True)
class Model:
    """The controller's model ``x_n' = f_hat(x, t) + b_hat u``.

    Parameters
    ----------
    f_hat : callable
        ``f_hat(x, t) -> float``, ``x`` an array of the ``n`` states.
    b_hat : float
        The input gain.
    grad_f_hat : callable, optional
        ``grad_f_hat(x, t) -> array`` of the ``n`` partial derivatives of ``f_hat``
        (needed by :class:`ExtendedKalman` only).
    """

    f_hat: Callable[[np.ndarray, float], float]
    b_hat: float
    grad_f_hat: Callable[[np.ndarray, float], np.ndarray] | None = None


def rk4(rhs, x, t0: float, h: float, steps: int) -> np.ndarray:
    """``steps`` classical Runge-Kutta steps of size ``h`` of ``x' = rhs(x, t)`` from ``t0``."""
    x = np.array(x, dtype=float)
    for s in range(steps):
        t = t0 + s * h
        k1 = rhs(x, t)
        k2 = rhs(x + h / 2 * k1, t + h / 2)
        k3 = rhs(x + h / 2 * k2, t + h / 2)
        k4 = rhs(x + h * k3, t + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


class _Observer:
    """Shared bookkeeping: the order, the sample time and the measured indices."""

    def __init__(self, n: int, Ts: float, measured) -> None:
        self.n, self.Ts = int(n), float(Ts)
        self.measured = [int(i) for i in measured]
        if self.measured != sorted(set(self.measured)) or self.measured[0] != 1:
            raise ValueError("measured must be sorted, distinct and contain 1")
        if self.measured[-1] > self.n:
            raise ValueError("a measured index exceeds the order")
        self.idx = np.array(self.measured) - 1  # 0-based positions of the measured states

    def _overwrite(self, x: np.ndarray, m: np.ndarray) -> np.ndarray:
        x = np.array(x, dtype=float)
        x[self.idx] = m
        return x


class FiniteDifference(_Observer):
    """Backward differences of the nearest measured state below each unmeasured one.

    Parameters
    ----------
    n, Ts, measured
        See the module docstring.

    Notes
    -----
    For an unmeasured state ``i``, with ``j`` the largest measured index below ``i`` and
    ``r = i - j``, ``x_hat_i = sum_q (-1)^q C(r, q) y^(j)_{k-q} / Ts^r``; samples before
    ``k = 0`` are taken equal to ``m_0``.
    """

    def __init__(self, n: int, Ts: float, measured) -> None:
        super().__init__(n, Ts, measured)
        self.hist: list[list[float]] = []  # per channel, newest first, n values

    def step(self, k: int, m_k, u_prev: float = 0.0) -> np.ndarray:
        """``x_hat_k`` from the measurements ``m_k`` (``u_prev`` is not used)."""
        m = np.asarray(m_k, dtype=float).reshape(-1)
        if k == 0:
            self.hist = [[float(v)] * self.n for v in m]
        else:
            self.hist = [[float(v)] + h[:-1] for v, h in zip(m, self.hist)]
        x = np.zeros(self.n)
        for i in range(1, self.n + 1):
            if i in self.measured:
                continue
            j = max(q for q in self.measured if q < i)
            r, h = i - j, self.hist[self.measured.index(j)]
            x[i - 1] = sum((-1) ** q * math.comb(r, q) * h[q] for q in range(r + 1)) / self.Ts**r
        return self._overwrite(x, m)


class Levant(_Observer):
    """Levant's (2003) arbitrary-order robust exact differentiator, explicit Euler.

    Parameters
    ----------
    n, Ts, measured
        See the module docstring; only the channel of state 1 drives the differentiator.
    L : float
        The Lipschitz constant (a bound on ``|y^(n)|``).

    Notes
    -----
    The estimate at sample ``k`` is the differentiator state before the update with
    ``y_k``, measured states then overwritten. Orders ``n = 1..6``.
    """

    def __init__(self, n: int, Ts: float, measured, L: float) -> None:
        super().__init__(n, Ts, measured)
        if self.n > len(LEVANT_LAMBDA):
            raise ValueError(f"Levant coefficients are given up to order {len(LEVANT_LAMBDA)}")
        self.L = float(L)
        self.z = np.zeros(self.n)

    def _rates(self, y: float) -> np.ndarray:
        """``v_0..v_{n-1}`` from the current ``z`` and the sample ``y``."""
        n, z, L, lam = self.n, self.z, self.L, LEVANT_LAMBDA
        v = np.zeros(n)
        prev = y  # v_{-1} = y: the first error is z_0 - y
        for i in range(n - 1):
            e = z[i] - prev
            v[i] = -lam[n - 1 - i] * L ** (1 / (n - i)) * abs(e) ** ((n - 1 - i) / (n - i)) \
                * sign(e) + z[i + 1]
            prev = v[i]
        v[n - 1] = -lam[0] * L * sign(z[n - 1] - prev)
        return v

    def step(self, k: int, m_k, u_prev: float = 0.0) -> np.ndarray:
        """``x_hat_k`` from ``m_k``, then the differentiator advances with ``y_k``."""
        m = np.asarray(m_k, dtype=float).reshape(-1)
        y = float(m[0])
        if self.n == 1:
            return np.array([y])
        if k == 0:
            self.z = np.zeros(self.n)
            self.z[0] = y
        x = self._overwrite(self.z, m)
        self.z = self.z + self.Ts * self._rates(y)
        return x


def chain_ad(n: int, Ts: float) -> np.ndarray:
    """``exp(A Ts)`` of the chain of integrators: ``Ad[i, j] = Ts^(j-i) / (j-i)!``, j >= i."""
    ad = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            ad[i, j] = Ts ** (j - i) / math.factorial(j - i)
    return ad


def high_gain_K(n: int, Ts: float, eps: float) -> np.ndarray:
    """Ackermann's gain placing all eigenvalues of ``(I - K C) Ad`` at ``exp(-Ts / eps)``.

    Parameters
    ----------
    n : int
        The order.
    Ts, eps : float
        The sample time and the high-gain parameter.

    Returns
    -------
    ndarray
        ``K = phi(Ad) O^{-1} e_n``, ``O`` the observability matrix of ``(Ad, C Ad)``,
        ``phi(z) = (z - p)^n``.
    """
    ad, p = chain_ad(n, Ts), math.exp(-Ts / eps)
    cad = ad[0]  # C Ad, C = e_1^T
    obs = np.array([cad @ np.linalg.matrix_power(ad, i) for i in range(n)])
    phi = np.linalg.matrix_power(ad - p * np.eye(n), n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return phi @ np.linalg.solve(obs, e_n)


class HighGain(_Observer):
    """Discrete high-gain observer: model prediction over ``Ts``, output-error correction.

    Parameters
    ----------
    n, Ts, measured
        See the module docstring.
    model : Model
        ``f_hat`` and ``b_hat``.
    eps : float
        The high-gain parameter; the error poles are at ``exp(-Ts / eps)``.
    substeps : int, optional
        RK4 steps per sample in the prediction (default 1).
    overwrite_feedback : bool, optional
        False (default): the prediction starts from the corrected estimate before the
        measured states are overwritten, so the error obeys ``e_k = (I - K C) Ad e_{k-1}``
        with the placed poles. True: it starts from the output ``x_hat_{k-1}``, measured
        states overwritten (a slower loop: for ``n = 2`` the ``x_2`` error shrinks by
        ``p (2 - p)`` per sample).
    """

    def __init__(self, n: int, Ts: float, measured, model: Model, eps: float,
                 substeps: int = 1, overwrite_feedback: bool = False) -> None:
        super().__init__(n, Ts, measured)
        self.model, self.eps, self.substeps = model, float(eps), int(substeps)
        self.overwrite_feedback = bool(overwrite_feedback)
        self.K = high_gain_K(self.n, self.Ts, self.eps)
        self.state = np.zeros(self.n)  # where the next prediction starts

    def _rhs(self, u: float):
        f, b, n = self.model.f_hat, float(self.model.b_hat), self.n

        def rhs(x, t):
            dx = np.empty(n)
            dx[:-1] = x[1:]
            dx[-1] = f(x, t) + b * u
            return dx

        return rhs

    def step(self, k: int, m_k, u_prev: float = 0.0) -> np.ndarray:
        """``x_hat_k`` from ``m_k`` and the held command ``u_prev = u_{k-1}``."""
        m = np.asarray(m_k, dtype=float).reshape(-1)
        if k == 0:
            x = self._overwrite(np.zeros(self.n), m)
            self.state = x
            return x.copy()
        h = self.Ts / self.substeps
        x_bar = rk4(self._rhs(float(u_prev)), self.state, (k - 1) * self.Ts, h, self.substeps)
        corrected = x_bar + self.K * (m[0] - x_bar[0])
        x = self._overwrite(corrected, m)
        self.state = x if self.overwrite_feedback else corrected
        return x.copy()


class ExtendedKalman(_Observer):
    """Extended Kalman filter on ``X = [x_1..x_n, d]``, ``x_n' = f_hat + b_hat u + d``, ``d' = 0``.

    Parameters
    ----------
    n, Ts, measured
        See the module docstring.
    model : Model
        ``f_hat``, ``b_hat`` and ``grad_f_hat``.
    q_x, q_d : float
        Process-noise variances on ``x_n`` and on ``d``.
    r : sequence of float
        Measurement-noise variances, one per measured channel.
    p0 : sequence of float
        The ``n + order`` diagonal entries of the initial covariance.
    substeps : int, optional
        RK4 steps per sample in the prediction (default 1).
    order : int, optional
        The disturbance model: 1, d held (d' = 0), or 2, d and d' (d'' = 0); ``q_d`` is the
        variance on the last of them.

    Notes
    -----
    ``F = I + Ts J + Ts^2 J^2 / 2``, ``J`` the Jacobian at the posterior ``X_{k-1}``;
    the covariance update is Joseph's form. The output is the posterior ``X[:n]``
    (measured states not overwritten); :attr:`d_hat` is ``X[n]``.
    """

    def __init__(self, n: int, Ts: float, measured, model: Model, q_x: float, q_d: float,
                 r, p0, substeps: int = 1, order: int = 1) -> None:
        super().__init__(n, Ts, measured)
        if model.grad_f_hat is None:
            raise ValueError("the extended Kalman filter needs model.grad_f_hat")
        self.model, self.substeps, self.order = model, int(substeps), int(order)
        self.size = size = self.n + self.order
        self.R = np.diag(np.asarray(r, dtype=float).reshape(-1))
        self.P0 = np.diag(np.asarray(p0, dtype=float).reshape(-1))
        if self.R.shape[0] != len(self.measured) or self.P0.shape[0] != size:
            raise ValueError("r needs one value per measured channel, p0 needs n + order")
        self.Q = np.zeros((size, size))
        self.Q[self.n - 1, self.n - 1], self.Q[-1, -1] = float(q_x), float(q_d)
        self.C = np.zeros((len(self.measured), size))
        self.C[np.arange(len(self.measured)), self.idx] = 1.0
        self.X, self.P = np.zeros(size), self.P0.copy()

    @property
    def d_hat(self) -> float:
        """The posterior disturbance estimate."""
        return float(self.X[self.n])

    def _rhs(self, u: float):
        f, b, n = self.model.f_hat, float(self.model.b_hat), self.n

        def rhs(X, t):
            dX = np.zeros(len(X))
            dX[: n - 1] = X[1:n]
            dX[n - 1] = f(X[:n], t) + b * u + X[n]
            if len(X) > n + 1:
                dX[n] = X[n + 1]  # d' = d_1, d_1' = 0
            return dX  # the last entry 0: held

        return rhs

    def jacobian(self, X: np.ndarray, t: float) -> np.ndarray:
        """The ``(n+r) x (n+r)`` Jacobian of the continuous model at ``X``, ``t``."""
        n = self.n
        J = np.zeros((self.size, self.size))
        for i in range(n - 1):
            J[i, i + 1] = 1.0
        J[n - 1, :n] = np.asarray(self.model.grad_f_hat(X[:n], t), dtype=float).reshape(-1)
        J[n - 1, n] = 1.0
        if self.order == 2:
            J[n, n + 1] = 1.0
        return J

    def _update(self, X_bar: np.ndarray, P_bar: np.ndarray, m: np.ndarray) -> None:
        C, R = self.C, self.R
        S = C @ P_bar @ C.T + R
        K = np.linalg.solve(S.T, (P_bar @ C.T).T).T  # P_bar C^T S^{-1}
        self.X = X_bar + K @ (m - C @ X_bar)
        IKC = np.eye(self.size) - K @ C
        self.P = IKC @ P_bar @ IKC.T + K @ R @ K.T

    def step(self, k: int, m_k, u_prev: float = 0.0) -> np.ndarray:
        """``x_hat_k`` (the posterior) from ``m_k`` and the held command ``u_prev``."""
        m = np.asarray(m_k, dtype=float).reshape(-1)
        if k == 0:
            X_bar = np.zeros(self.size)
            X_bar[self.idx] = m
            self._update(X_bar, self.P0.copy(), m)
            return self.X[: self.n].copy()
        t0, h = (k - 1) * self.Ts, self.Ts / self.substeps
        J = self.jacobian(self.X, t0)
        F = np.eye(self.size) + self.Ts * J + self.Ts**2 * (J @ J) / 2
        X_bar = rk4(self._rhs(float(u_prev)), self.X, t0, h, self.substeps)
        P_bar = F @ self.P @ F.T + self.Q
        self._update(X_bar, P_bar, m)
        return self.X[: self.n].copy()


def run_observer(obs, measurements, u=None) -> np.ndarray:
    """Feed an observer the rows ``m_k`` and the held commands ``u_{k-1}``.

    Parameters
    ----------
    obs
        A fresh observer of this module.
    measurements : array_like, shape (N, m) or (N,)
        ``m_k`` per row (a 1-D array is one measured channel).
    u : array_like, shape (N,), optional
        The commands ``u_k``; ``u_{k-1}`` (0 at ``k = 0``) goes to sample ``k``.
        Zeros if omitted.

    Returns
    -------
    ndarray, shape (N, n)
        ``x_hat_k`` per row.
    """
    meas = np.asarray(measurements, dtype=float)
    if meas.ndim == 1:
        meas = meas[:, None]
    u = np.zeros(len(meas)) if u is None else np.asarray(u, dtype=float).reshape(-1)
    return np.array([obs.step(k, meas[k], u[k - 1] if k > 0 else 0.0)
                     for k in range(len(meas))])


# -- the settings of a scenario, by the documented rules ---------------------------------
# Written from the rules stated in smcde's documentation (the docstrings of
# smcde.control.sensing, smcde.control.observers.steps and smcde.control.noise_layer, and
# the observers page of the docs), not from smcde's resolved rows: the scenario's own values
# (its TOML keys, read from the parsed scenario) go in, the reference filter's Q, R, P0,
# K, L and disturbance order come out. The expressions are parsed by SymPy here.

_STATE_NAMES = ("x1", "x2", "x3", "x4", "x5", "x6")


def _expression(text: str, n: int, params: dict[str, float]):
    """A scenario expression as SymPy, in the states x1..xn and t, parameters set."""
    import sympy as sp

    names = {name: sp.Symbol(name, real=True) for name in _STATE_NAMES[:n]}
    names |= {"t": sp.Symbol("t", real=True), "e": sp.E, "pi": sp.pi, "E": sp.E}
    names |= {name: sp.Float(value) for name, value in params.items()}
    names |= {"min": sp.Min, "max": sp.Max, "abs": sp.Abs}
    return sp.sympify(text, locals=names)


@dataclass(frozen=True)
class ObserverSettings:
    """The observer a scenario runs and every number of it, by the documented rules.

    ``q`` is the variance per sample of the filter's last disturbance state, ``r`` the
    measurement variances per channel, ``p0`` the initial covariance diagonal.
    """

    kind: str
    n: int
    Ts: float
    measured: tuple[int, ...]
    substeps: int
    model: Model
    epsilon: float
    lipschitz: float
    process_noise: float  # L_d (controller.observer_process_noise)
    q: float
    r: np.ndarray
    p0: np.ndarray
    order: int
    feedforward: bool
    disturbance_bound: float


def disturbance_numbers(scenario) -> tuple[float, float, float]:
    """D, max |d'| and max |d''| of a parsed scenario over its run.

    D is ``plant.disturbance_bound`` or max |d| on the RK4 stage grid (spacing Ts /
    substeps / 2, the times at which the simulation evaluates d); the rates are taken by
    differences on that grid, as smcde.control.laws.perturbation_rate documents.
    """
    import sympy as sp

    pl, sim = scenario.plant, scenario.simulation
    ts, substeps = float(sim.sample_time), int(sim.substeps)
    count = int(round(float(sim.t_final) / ts)) + 1
    h2 = ts / substeps / 2
    stage_t = np.arange(2 * substeps * (count - 1) + 1) * h2
    tsym = sp.Symbol("t", real=True)
    d = np.broadcast_to(np.asarray(sp.lambdify(tsym, _expression(pl.disturbance, pl.order,
                                                                  pl.params), "numpy")(stage_t),
                                   dtype=float), stage_t.shape)
    big_d = float(pl.disturbance_bound) if pl.disturbance_bound is not None \
        else float(np.max(np.abs(d)))
    d1 = np.diff(d) / h2
    rate = float(np.max(np.abs(d1))) if d1.size else 0.0
    rate2 = float(np.max(np.abs(np.diff(d1)))) / h2 if d1.size > 1 else 0.0
    return big_d, rate, rate2


def observer_settings(scenario) -> ObserverSettings:
    """The settings of a parsed, not yet resolved scenario (``smcde.load_scenario``).

    The rules (smcde.control.sensing's docstring): the channel noise std is
    sqrt(noise_std^2 + quantization^2 / 12), at least 1e-9 (1 + max |y_d^(i-1)|), or
    ``observer_measurement_noise`` on every channel; R is its square. The process noise
    L_d is ``observer_process_noise`` or 10 max(max |d'|, D) (r = 1), 10 max(max |d''|,
    max |d'|, D) (r = 2), 10 when they are all 0, and the last state's variance per
    sample is (L_d Ts)^2. P0 = (1 + max |y_d^(i-1)|)^2 for x_i, the channel's variance
    for a measured state, max(D, 1)^2 for d, max(max |d'|, 1)^2 for d'. epsilon = max(2
    Ts, (sigma_y / max(D, 1))^(1/n)) with sigma_y the noise std of y before the floor;
    Levant's L = max |f_hat| along y_d + |b_hat| max(u_max, -u_min) + D. D is
    ``plant.disturbance_bound`` or max |d| over the run; max |d'| and max |d''| are taken
    by differences of d on the RK4 stage grid (spacing Ts / substeps / 2), as
    smcde.control.laws.perturbation_rate documents. y_d and its derivatives are SymPy's,
    on the sample grid.
    """
    import sympy as sp

    pl, c, s, sim = scenario.plant, scenario.controller, scenario.sensor, scenario.simulation
    n, ts = int(pl.order), float(sim.sample_time)
    if not isinstance(sim.substeps, int):
        raise ValueError("the reference needs simulation.substeps given (the stiffness "
                         "rule that chooses it is not reproduced here)")
    if not isinstance(c.b_hat, (int, float)):
        raise ValueError("the reference needs a numeric controller.b_hat")
    substeps, b_hat = int(sim.substeps), float(c.b_hat)
    count = int(round(float(sim.t_final) / ts)) + 1
    t = np.arange(count) * ts
    tsym = sp.Symbol("t", real=True)
    states = [sp.Symbol(name, real=True) for name in _STATE_NAMES[:n]]
    y_d = _expression(scenario.reference.y_d, n, {})
    yd = np.column_stack([np.broadcast_to(np.asarray(
        sp.lambdify(tsym, sp.diff(y_d, tsym, i), "numpy")(t), dtype=float), t.shape)
        for i in range(n + 1)])
    big_d, rate, rate2 = disturbance_numbers(scenario)
    # the observer
    measured = tuple(int(i) for i in s.measured)
    exact = (not np.any(s.noise_std) and not np.any(s.quantization) and not np.any(s.bias)
             and s.delay == 0 and s.outlier_probability == 0)
    if c.observer in (None, "auto"):
        kind = "none" if measured == tuple(range(1, n + 1)) and exact else "extended-kalman"
    else:
        kind = c.observer
    m = len(measured)
    sigma = np.sqrt(np.square(np.broadcast_to(np.asarray(s.noise_std, dtype=float), (m,)))
                    + np.square(np.broadcast_to(np.asarray(s.quantization, dtype=float),
                                                (m,))) / 12.0)
    scale = 1.0 + np.array([np.max(np.abs(yd[:, i - 1])) for i in measured])
    std = np.full(m, float(c.observer_measurement_noise)) \
        if c.observer_measurement_noise is not None else np.maximum(sigma, 1e-9 * scale)
    r = np.square(std)
    order = int(c.observer_disturbance_order or 2)
    lip_d = max(rate, big_d) if order == 1 else max(rate2, rate, big_d)
    process = float(c.observer_process_noise) if c.observer_process_noise is not None \
        else 10.0 * (lip_d if lip_d > 0 else 1.0)
    p0 = list(np.square(1.0 + np.max(np.abs(yd[:, :n]), axis=0)))
    p0 += [max(big_d, 1.0) ** 2, max(rate, 1.0) ** 2][:order]
    p0 = np.array(p0)
    for ch, i in enumerate(measured):
        p0[i - 1] = r[ch]
    epsilon = float(c.observer_epsilon) if c.observer_epsilon is not None else \
        max(2.0 * ts, (float(sigma[0]) / max(big_d, 1.0)) ** (1.0 / n))
    params = {**pl.params, **c.params}
    f_expr = _expression(pl.f, n, params)
    f_num = sp.lambdify((*states, tsym), f_expr, "math")
    grads = [sp.lambdify((*states, tsym), sp.diff(f_expr, x), "math") for x in states]
    model = Model(f_hat=lambda v, tt: float(f_num(*v, tt)), b_hat=b_hat,
                  grad_f_hat=lambda v, tt: np.array([float(g(*v, tt)) for g in grads]))
    if c.observer_lipschitz is not None:
        lipschitz = float(c.observer_lipschitz)
    else:
        along = np.broadcast_to(np.asarray(sp.lambdify((*states, tsym), f_expr, "numpy")(
            *yd[:, :n].T, t), dtype=float), t.shape)
        lipschitz = float(np.max(np.abs(along))) + abs(b_hat) * max(pl.u_max, -pl.u_min) \
            + big_d
    widens = (kind == "extended-kalman" and c.boundary_layer_default and c.law == "smc"
              and c.switching in ("sat", "tanh") and s.present
              and not exact)
    feedforward = bool(c.disturbance_feedforward) if c.disturbance_feedforward is not None \
        else widens
    return ObserverSettings(kind=kind, n=n, Ts=ts, measured=measured, substeps=substeps,
                            model=model, epsilon=epsilon, lipschitz=lipschitz,
                            process_noise=process, q=(process * ts) ** 2, r=r, p0=p0,
                            order=order, feedforward=feedforward, disturbance_bound=big_d)


def reference_observer(scenario):
    """A fresh reference observer of a parsed scenario, from :func:`observer_settings`
    (None for ``observer = "none"``)."""
    st = observer_settings(scenario)
    if st.kind == "finite-difference":
        return FiniteDifference(st.n, st.Ts, st.measured)
    if st.kind == "levant":
        return Levant(st.n, st.Ts, st.measured, st.lipschitz)
    if st.kind == "high-gain":
        return HighGain(st.n, st.Ts, st.measured, st.model, st.epsilon, substeps=st.substeps)
    if st.kind == "extended-kalman":
        return ExtendedKalman(st.n, st.Ts, st.measured, st.model, q_x=0.0, q_d=st.q, r=st.r,
                              p0=st.p0, substeps=st.substeps, order=st.order)
    return None
