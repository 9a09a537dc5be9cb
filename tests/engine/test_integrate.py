"""RK4 under a held input: against a plain-Python RK4, the analytic solution, populations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from smcde.engine.integrate import open_loop, rk4_hold
from smcde.scenario.expressions import state_symbols
from smcde.scenario.program import compile_program

X1, X2 = state_symbols(2)
A = sp.Symbol("a", real=True)
#: x'' = -x + b u (+ d): f = -x1, compiled as the product -1.0 * x1 (exactly -x1)
OSCILLATOR = compile_program(-X1, (X1, X2))


def _python_rk4(x, bu, d_fine, base, d_scale, substeps, h, t0):
    """Classical RK4 of x1' = x2, x2' = -x1 + bu + d over one hold, written independently.

    The same floating-point operations in the same order as the compiled routine
    (stage times t0 + j h + q h / 2 read from the table at base + 2 j + q), so the
    result must agree bit for bit.
    """
    x1, x2 = float(x[0]), float(x[1])
    half, sixth = h / 2, h / 6
    for j in range(substeps):
        i0 = base + 2 * j
        d0, d1, d2 = (d_scale * float(d_fine[i0 + q]) for q in range(3))
        a1, b1 = x2, -1.0 * x1 + bu + d0
        s1, s2 = x1 + half * a1, x2 + half * b1
        a2, b2 = s2, -1.0 * s1 + bu + d1
        s1, s2 = x1 + half * a2, x2 + half * b2
        a3, b3 = s2, -1.0 * s1 + bu + d1
        s1, s2 = x1 + h * a3, x2 + h * b3
        a4, b4 = s2, -1.0 * s1 + bu + d2
        x1 = x1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        x2 = x2 + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return np.array([x1, x2])


def _hold(x, bu, d_fine, base, d_scale, substeps, h, t0, program=OSCILLATOR, p=None):
    x = np.array(x, dtype=float)
    p = np.zeros(0) if p is None else p
    scratch = [np.empty(2) for _ in range(5)]
    rk4_hold(x, bu, d_fine, base, d_scale, substeps, h, t0, program.code, program.consts, p,
             False, 0.0, np.empty(len(program.code) + 1), *scratch)
    return x


def _open_loop(t, u, x0, substeps, d_fine, b=2.0, program=OSCILLATOR, params=None,
               sample_time=0.0):
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    members = len(x0)
    params = np.zeros((members, 0)) if params is None else params
    out = np.empty((members, len(t), 2))
    open_loop(program.code, program.consts, params, np.broadcast_to(b, (members,)).copy(),
              t, u, x0, substeps, sample_time, d_fine, out)
    return out


def _table(t0, h, substeps, intervals):
    """A disturbance table: d = 0.3 sin(5 t) + 0.1 at the stage times."""
    return 0.3 * np.sin(5 * (t0 + np.arange(2 * substeps * intervals + 1) * (h / 2))) + 0.1


@pytest.mark.parametrize(("interval", "d_scale", "substeps"), [(0, 1.0, 1), (2, 0.5, 3),
                                                              (4, -2.0, 4)],
                         ids=["first-S1", "third-S3-half-d", "fifth-S4-negative-d"])
def test_rk4_hold_matches_a_plain_python_rk4_bit_for_bit(interval, d_scale, substeps):
    h = 0.01 / substeps
    d_fine = _table(0.0, h, substeps, 6)
    base, t0 = 2 * substeps * interval, interval * 0.01
    got = _hold([0.3, -0.7], 2.0 * 0.4, d_fine, base, d_scale, substeps, h, t0)
    expected = _python_rk4([0.3, -0.7], 2.0 * 0.4, d_fine, base, d_scale, substeps, h, t0)
    np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("sample_time", [0.0, 0.025], ids=["interval-lengths", "Ts"])
def test_open_loop_matches_the_python_rk4_interval_by_interval(sample_time):
    # sample_time = 0: h = (t[i+1] - t[i]) / S; sample_time = Ts: h = Ts / S as in the
    # kernel (on this grid t[i+1] - t[i] differs from Ts in the last bit)
    substeps, t = 3, np.arange(41) * 0.025
    assert np.any(np.diff(t) != 0.025)
    u = 0.5 * np.sin(7 * t)
    d_fine = _table(0.0, 0.025 / substeps, substeps, 40)
    out = _open_loop(t, u, [0.4, 0.1], substeps, d_fine, sample_time=sample_time)[0]
    x = np.array([0.4, 0.1])
    np.testing.assert_array_equal(out[0], x)
    for i in range(len(t) - 1):
        h = sample_time / substeps if sample_time else (t[i + 1] - t[i]) / substeps
        x = _python_rk4(x, 2.0 * u[i], d_fine, 2 * substeps * i, 1.0, substeps, h, t[i])
        np.testing.assert_array_equal(out[i + 1], x, err_msg=f"interval {i}")


@pytest.mark.parametrize("u0", [0.0, 0.3], ids=["free", "held-input"])
def test_open_loop_against_the_analytic_oscillator(u0):
    # x'' = -x + b u0, x(0) = 1, x'(0) = 0: x = b u0 + (1 - b u0) cos t (analytic);
    # RK4 with h = 5e-3 over one period errs by O(h^4) ~ 1e-10.
    t = np.linspace(0.0, 2 * np.pi, 629)
    b, substeps = 2.0, 2
    out = _open_loop(t, np.full_like(t, u0), [1.0, 0.0], substeps,
                     np.zeros(2 * substeps * (len(t) - 1) + 1), b=b)[0]
    np.testing.assert_allclose(out[:, 0], b * u0 + (1 - b * u0) * np.cos(t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(out[:, 1], -(1 - b * u0) * np.sin(t), rtol=0, atol=1e-9)


def test_rk4_hold_is_fourth_order():
    # halving h divides the error of one long hold by about 2^4 = 16
    errors = []
    for substeps in (20, 40):
        x = _hold([1.0, 0.0], 0.0, np.zeros(2 * substeps + 1), 0, 1.0, substeps,
                  2.0 / substeps, 0.0)
        errors.append(abs(x[0] - math.cos(2.0)))
    assert 14.0 < errors[0] / errors[1] < 18.0


def test_a_population_equals_its_members_run_one_by_one():
    program = compile_program(-A * X1 - sp.Rational(1, 10) * X2, (X1, X2), ("a",))
    substeps, t = 2, np.arange(31) * 0.02
    u = np.cos(3 * t)
    d_fine = _table(0.0, 0.01, substeps, 30)
    params = np.array([[1.0], [4.0], [9.0]])
    b = np.array([1.0, 2.0, -0.5])
    x0 = np.array([[0.1, 0.0], [0.0, 1.0], [-1.0, 0.5]])
    together = _open_loop(t, u, x0, substeps, d_fine, b=b, program=program, params=params)
    assert together.shape == (3, 31, 2)
    for m in range(3):
        alone = _open_loop(t, u, x0[m], substeps, d_fine, b=b[m], program=program,
                           params=params[m:m + 1])
        np.testing.assert_array_equal(together[m], alone[0], err_msg=f"member {m}")
    assert not np.array_equal(together[0], together[1])
