"""Self-tests of tests/reference_observers.py on signals whose derivatives are known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from .reference_observers import (
    ExtendedKalman,
    FiniteDifference,
    HighGain,
    Levant,
    Model,
    chain_ad,
    high_gain_K,
    run_observer,
)

TS = 1e-3
T = np.arange(0.0, 2.0, TS)
Y, DY, D2Y = np.sin(2 * T), 2 * np.cos(2 * T), -4 * np.sin(2 * T)

#: y'' = -4 y (n = 2) and y''' = -4 y' (n = 3): exact models of sin(2t)
OSC2 = Model(lambda x, t: -4.0 * x[0], 0.0, lambda x, t: np.array([-4.0, 0.0]))
OSC3 = Model(lambda x, t: -4.0 * x[1], 0.0, lambda x, t: np.array([0.0, -4.0, 0.0]))


def simulate_osc(u, d: float, b: float, x0) -> np.ndarray:
    """Samples of x'' = -4 x + b u + d, u held over each interval (exact, via expm)."""
    big = np.zeros((3, 3))
    big[0, 1], big[1, 0], big[1, 2] = 1.0, -4.0, 1.0
    step = expm(big * TS)
    xs, x = [], np.array(x0, dtype=float)
    for k in range(len(u)):
        xs.append(x.copy())
        x = (step @ np.append(x, b * u[k] + d))[:2]
    return np.array(xs)


# ---- finite differences ---------------------------------------------------------------

@pytest.mark.parametrize("n", [2, 3])
def test_fd_sine(n):
    x = run_observer(FiniteDifference(n, TS, [1]), Y)
    assert np.array_equal(x[:, 0], Y)
    assert np.abs(x[1:, 1] - DY[1:]).max() < 2.05e-3  # Ts/2 max|y''| = 2e-3
    if n == 3:
        assert np.abs(x[2:, 2] - D2Y[2:]).max() < 8.1e-3  # Ts max|y'''| = 8e-3


def test_fd_first_sample_zeros_and_exact_on_polynomials():
    poly = 0.5 + 0.3 * T - 2.0 * T**2 + 1.5 * T**3  # y''' = 9 everywhere
    x = run_observer(FiniteDifference(4, TS, [1]), poly)
    assert np.array_equal(x[0], [poly[0], 0.0, 0.0, 0.0])
    assert np.allclose(x[3:, 3], 9.0, rtol=1e-5)
    # the history before k = 0 holds m_0: at k = 1, y' = (y_1 - y_0)/Ts, y'' = y''' = that/Ts...
    assert x[1, 2] == pytest.approx((poly[1] - poly[0]) / TS**2)


def test_fd_differences_the_nearest_measured_state_below():
    # n = 4, measured [1, 3]: x_2 from channel 1, x_4 from channel 3
    m = np.column_stack([Y, D2Y])
    x = run_observer(FiniteDifference(4, TS, [1, 3]), m)
    assert np.array_equal(x[:, 2], D2Y)
    assert np.abs(x[1:, 1] - DY[1:]).max() < 2.05e-3
    assert np.abs(x[1:, 3] + 8 * np.cos(2 * T[1:])).max() < 8.1e-3
    assert np.array_equal(x[0, [1, 3]], [0.0, 0.0])


# ---- Levant --------------------------------------------------------------------------

def test_levant_sine_n2():
    x = run_observer(Levant(2, TS, [1], L=10.0), Y)
    assert np.array_equal(x[:, 0], Y)
    assert np.array_equal(x[0], [Y[0], 0.0])
    assert np.abs(x[T >= 1.0, 1] - DY[T >= 1.0]).max() < 0.05


def test_levant_sine_n3_converges():
    t = np.arange(0.0, 3.0, TS)
    x = run_observer(Levant(3, TS, [1], L=10.0), np.sin(2 * t))
    late = t >= 2.0
    assert np.abs(x[late, 1] - 2 * np.cos(2 * t[late])).max() < 0.01
    assert np.abs(x[late, 2] + 4 * np.sin(2 * t[late])).max() < 0.1


def test_levant_one_step_by_hand():
    # n = 3, L = 10, z = [y0, 0, 0] at k = 0, then the update with y_1
    lev, L = Levant(3, TS, [1], L=10.0), 10.0
    y0, y1 = 0.2, 0.25
    lev.step(0, [y0])  # z -> z + Ts v with sigma_0 = 0: v = [0, 0, 0]
    assert np.array_equal(lev.z, [y0, 0.0, 0.0])
    x1 = lev.step(1, [y1])
    assert np.array_equal(x1, [y1, 0.0, 0.0])
    s0 = y0 - y1
    v0 = -2.0 * L ** (1 / 3) * abs(s0) ** (2 / 3) * np.sign(s0)
    v1 = -1.5 * L ** (1 / 2) * abs(0.0 - v0) ** (1 / 2) * np.sign(0.0 - v0)
    v2 = -1.1 * L * np.sign(0.0 - v1)
    assert np.allclose(lev.z, [y0 + TS * v0, TS * v1, TS * v2], rtol=1e-14, atol=0)


# ---- high-gain -----------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("eps", [0.02, 0.005, 0.1])
def test_high_gain_poles(n, eps):
    K, ad, p = high_gain_K(n, TS, eps), chain_ad(n, TS), math.exp(-TS / eps)
    assert np.allclose(ad, expm(np.diag(np.ones(n - 1), 1) * TS), rtol=1e-14, atol=0)
    M = (np.eye(n) - np.outer(K, np.eye(n)[0])) @ ad
    # a repeated root is found by eig to about machine-eps^(1/n): 1e-6 holds up to n = 2;
    # 3e-6 and 5e-5 are eig's own rounding for n = 3 and 4 (the check below is tighter)
    tol = {1: 1e-12, 2: 1e-6, 3: 2e-5, 4: 2e-4}[n]
    assert np.abs(np.linalg.eigvals(M) - p).max() / p < tol
    # all eigenvalues are p exactly when (M - p I)^n = 0: checked on D^-1 M D,
    # D = diag(Ts^-i), whose entries are O(1)
    D = np.diag(TS ** -np.arange(n, dtype=float))
    Ms = np.linalg.solve(D, M @ D)
    assert np.abs(np.linalg.matrix_power(Ms - p * np.eye(n), n)).max() < 1e-12
    if n == 2:
        assert np.allclose(K, [1 - p**2, (1 - p) ** 2 / TS], rtol=1e-9)


def test_high_gain_sine_n2_and_n3():
    x = run_observer(HighGain(2, TS, [1], OSC2, eps=0.02), Y)
    assert np.array_equal(x[0], [Y[0], 0.0])
    assert np.array_equal(x[:, 0], Y)
    assert np.abs(x[T >= 0.5, 1] - DY[T >= 0.5]).max() < 1e-3
    x = run_observer(HighGain(3, TS, [1], OSC3, eps=0.02, substeps=3), Y)
    assert np.abs(x[T >= 0.5, 1] - DY[T >= 0.5]).max() < 1e-3
    assert np.abs(x[T >= 0.5, 2] - D2Y[T >= 0.5]).max() < 1e-3


def test_high_gain_overwrite_feedback_is_the_slow_loop():
    # feeding back the overwritten estimate: x_2's error shrinks by p (2 - p) per sample
    p = math.exp(-TS / 0.02)
    x = run_observer(HighGain(2, TS, [1], OSC2, eps=0.02, overwrite_feedback=True), Y)
    err = DY[1:] - x[1:, 1]
    assert err[500] / err[0] == pytest.approx((p * (2 - p)) ** 500, rel=0.05)
    assert abs(err[500]) > 0.1


def test_high_gain_uses_the_held_command():
    u = 0.5 * np.sign(np.sin(7 * T))
    xs = simulate_osc(u, 0.0, 3.0, [0.1, -0.4])
    model = Model(lambda x, t: -4.0 * x[0], 3.0)
    x = run_observer(HighGain(2, TS, [1], model, eps=0.02, substeps=2), xs[:, 0], u)
    assert np.abs(x[T >= 0.5, 1] - xs[T >= 0.5, 1]).max() < 1e-6


# ---- extended Kalman -----------------------------------------------------------------

def ekf_run(ekf, meas, u=None):
    u = np.zeros(len(meas)) if u is None else u
    xs, ds = [], []
    for k in range(len(meas)):
        xs.append(ekf.step(k, np.atleast_1d(meas[k]), u[k - 1] if k else 0.0))
        ds.append(ekf.d_hat)
    return np.array(xs), np.array(ds)


def test_ekf_sine():
    ekf = ExtendedKalman(2, TS, [1], OSC2, q_x=1e-10, q_d=1e-8, r=[1e-10], p0=[1e-10, 1, 1])
    x, d = ekf_run(ekf, Y)
    late = T >= 0.5
    assert np.abs(x[late, 1] - DY[late]).max() < 1e-3
    assert np.abs(x[late, 0] - Y[late]).max() < 1e-6
    assert np.abs(d[late]).max() < 1e-3 and np.abs(d).max() < 0.01
    # the output is the posterior: with r = 1e-4 the x_1 estimate is not the measurement
    ekf = ExtendedKalman(2, TS, [1], OSC2, q_x=1e-10, q_d=1e-8, r=[1e-4], p0=[1e-4, 1, 1])
    x, _ = ekf_run(ekf, Y)
    assert np.abs(x[1:, 0] - Y[1:]).max() > 1e-6
    assert np.abs(x[T >= 0.5, 0] - Y[T >= 0.5]).max() < 1e-4


def test_ekf_first_sample_and_two_channels():
    ekf = ExtendedKalman(3, TS, [1, 3], OSC3, q_x=1e-8, q_d=1e-6, r=[1e-6, 1e-4],
                         p0=[1.0, 1.0, 1.0, 1.0])
    x0 = ekf.step(0, [0.3, -1.0])
    # prior [0.3, 0, -1, 0], P0 = I: the gain on each measured state is 1/(1 + r)
    assert np.allclose(x0, [0.3, 0.0, -1.0])
    assert ekf.P[0, 0] == pytest.approx(1e-6 / (1 + 1e-6))
    x, _ = ekf_run(ExtendedKalman(3, TS, [1, 3], OSC3, q_x=1e-10, q_d=1e-8,
                                  r=[1e-10, 1e-8], p0=[1e-10, 1.0, 1e-8, 1.0]),
                   np.column_stack([Y, D2Y]))
    assert np.abs(x[T >= 0.5, 1] - DY[T >= 0.5]).max() < 1e-3


def test_ekf_estimates_a_constant_disturbance_with_input():
    u = 0.5 * np.sign(np.sin(5 * T))
    xs = simulate_osc(u, 0.7, 2.0, [0.0, 1.0])
    model = Model(lambda x, t: -4.0 * x[0], 2.0, lambda x, t: np.array([-4.0, 0.0]))
    ekf = ExtendedKalman(2, TS, [1], model, q_x=1e-10, q_d=1e-8, r=[1e-10],
                         p0=[1e-10, 1.0, 1.0], substeps=2)
    x, d = ekf_run(ekf, xs[:, 0], u)
    late = T >= 1.0
    assert np.abs(d[late] - 0.7).max() < 0.02
    assert np.abs(x[late, 1] - xs[late, 1]).max() < 1e-3


def test_ekf_jacobian_and_F():
    ekf = ExtendedKalman(3, TS, [1], OSC3, q_x=1.0, q_d=2.0, r=[1.0], p0=[1, 1, 1, 1])
    J = ekf.jacobian(np.zeros(4), 0.0)
    assert np.array_equal(J, [[0, 1, 0, 0], [0, 0, 1, 0], [0, -4, 0, 1], [0, 0, 0, 0]])
    assert np.array_equal(np.diag(ekf.Q), [0, 0, 1.0, 2.0])


# ---- order 1 and the driver ----------------------------------------------------------

def test_order_one_every_observer():
    ramp = 0.2 + 0.5 * T  # x' = d with d = 0.5 (b_hat u = 0, f_hat = 0)
    model = Model(lambda x, t: 0.0, 1.0, lambda x, t: np.array([0.0]))
    for obs in (FiniteDifference(1, TS, [1]), Levant(1, TS, [1], L=1.0),
                HighGain(1, TS, [1], model, eps=0.02)):
        assert np.array_equal(run_observer(obs, ramp), ramp[:, None])
    assert high_gain_K(1, TS, 0.02) == pytest.approx([1 - math.exp(-TS / 0.02)])
    ekf = ExtendedKalman(1, TS, [1], model, q_x=1e-12, q_d=1e-8, r=[1e-10], p0=[1.0, 1.0])
    x, d = ekf_run(ekf, ramp)
    assert x.shape == (len(T), 1)
    assert np.abs(x[:, 0] - ramp).max() < 1e-4
    assert np.abs(d[T >= 0.5] - 0.5).max() < 1e-3


def test_run_observer_feeds_u_prev():
    class Spy:
        def __init__(self):
            self.calls = []

        def step(self, k, m, u_prev):
            self.calls.append((k, list(m), u_prev))
            return np.array([m[0]])

    spy = Spy()
    out = run_observer(spy, [1.0, 2.0, 3.0], [10.0, 20.0, 30.0])
    assert spy.calls == [(0, [1.0], 0.0), (1, [2.0], 10.0), (2, [3.0], 20.0)]
    assert out.shape == (3, 1)
