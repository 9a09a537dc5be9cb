"""The reference filter (source = "command") against one written here from its ODE."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from smcde.control.reference_filter import (
    filter_coefficients,
    reference_filter,
    run_filter,
)


def _ode_filter(n, w, ts, inputs, y0):
    """(d/dt + w)^(n+1) y = w^(n+1) p with p held over each sample, by an adaptive
    integrator: the state y_d^(0..n) at every sample time (before its sample's input)."""
    poly = np.poly(np.full(n + 1, -w))  # (s + w)^(n+1), leading 1, written independently
    gain = w ** (n + 1)

    def rhs(_, y, p):
        top = -sum(poly[n + 1 - i] * y[i] for i in range(n + 1)) + gain * p
        return np.append(y[1:], top)

    out, y = [], np.array(y0, dtype=float)
    for p in inputs:
        out.append(y.copy())
        y = solve_ivp(rhs, (0.0, ts), y, args=(p,), rtol=1e-12, atol=1e-14,
                      method="DOP853").y[:, -1]
    return np.array(out)


def test_coefficients_are_the_binomial_expansion():
    for n in range(1, 6):
        w = 3.5
        np.testing.assert_allclose(filter_coefficients(n, w)[::-1],
                                   np.poly(np.full(n + 1, -w))[1:], rtol=1e-13)


@pytest.mark.parametrize(("n", "w", "ts"), [(1, 5.0, 0.01), (2, 20.0, 0.001), (3, 8.0, 0.005),
                                      (4, 6.0, 0.004)],
                         ids=["n=1", "n=2", "n=3", "n=4-generic"])
def test_linear_filter_matches_its_ode(n, w, ts):
    rng = np.random.default_rng(n)
    commands = np.repeat(rng.uniform(-2.0, 2.0, size=8), 40)  # steps, each held 40 samples
    table, faults = run_filter(reference_filter(n, w, ts), commands)
    expected = _ode_filter(n, w, ts, commands, np.r_[commands[0], np.zeros(n)])
    scale = np.max(np.abs(expected), axis=0)
    np.testing.assert_allclose(table, expected, rtol=0, atol=1e-9 * max(scale.max(), 1.0))
    assert faults == 0
    assert table[0].tolist() == [commands[0], *([0.0] * n)]  # at rest at r(0)


def _braking_m(distance, accel, ts):
    """The largest m with Ts^2 A sum_j max(m - j, 0) <= distance, by bisection on the sum
    (the braking distance of a rate A Ts m slowed by A Ts a sample; the sum over
    j = 0..floor(m) is (floor(m) + 1) (m - floor(m) / 2))."""
    def travelled(m):
        whole = math.floor(m)
        return ts * ts * accel * (whole + 1) * (m - whole / 2)
    lo, hi = 0.0, 1.0
    while travelled(hi) <= distance:
        hi *= 2.0
    for _ in range(64):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if travelled(mid) <= distance else (lo, mid)
    return lo


def _limited(commands, ts, rate, accel):
    """The limiter of the module docstring, written here from its equations."""
    p, q, out = commands[0], 0.0, []
    for r in commands:
        if accel is None:
            p = p + min(max(r - p, -rate * ts), rate * ts)
        else:
            e = r - p
            target = min(math.inf if rate is None else rate,
                         accel * ts * _braking_m(abs(e), accel, ts))
            target = math.copysign(target, e) if e != 0 else 0.0
            q = q + min(max(target - q, -accel * ts), accel * ts)
            p = p + ts * q
        out.append(p)
    return np.array(out)


@pytest.mark.parametrize(("rate", "accel"), [(2.0, None), (2.0, 10.0), (None, 10.0)],
                         ids=["rate", "rate+accel", "accel"])
def test_limited_filter_matches_its_equations_and_respects_the_limits(rate, accel):
    n, w, ts = 2, 15.0, 0.005
    commands = np.repeat([0.0, 1.5, -1.0, 0.4], 360)
    filt = reference_filter(n, w, ts, rate_limit=rate, accel_limit=accel)
    table, _ = run_filter(filt, commands)
    p = _limited(commands, ts, rate, accel)
    expected = _ode_filter(n, w, ts, p, np.r_[commands[0], np.zeros(n)])
    np.testing.assert_allclose(table, expected, rtol=0, atol=1e-8)
    slack = 1 + ts * w * 2 ** 2 * math.exp(-2) / 2  # 1 + Ts max h, h the impulse response
    if rate is not None:
        assert np.max(np.abs(table[:, 1])) <= rate * slack
    if accel is not None:
        assert np.max(np.abs(table[:, 2])) <= accel * slack
    assert abs(table[-1, 0] - commands[-1]) < 1e-2  # it gets there


def test_bad_commands_are_held_and_counted():
    filt = reference_filter(1, 10.0, 0.01, low=-2.0, high=2.0)
    good = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    bad = np.array([1.0, np.nan, 3.0, np.inf, 0.5, -np.inf, -2.5])
    table, faults = run_filter(filt, bad)
    expected, none = run_filter(filt, good)
    assert faults == 5 and none == 0
    np.testing.assert_array_equal(table, expected)


def test_a_first_bad_command_holds_zero_clamped_into_the_range():
    filt = reference_filter(1, 10.0, 0.01, low=0.5, high=2.0)
    table, faults = run_filter(filt, np.array([np.nan, 1.0]))
    assert faults == 1 and table[0].tolist() == [0.5, 0.0]


@settings(max_examples=40, deadline=None)
@given(levels=st.lists(st.floats(-5.0, 5.0), min_size=1, max_size=6),
       n=st.integers(1, 5), w=st.floats(0.5, 200.0),
       rate=st.one_of(st.none(), st.floats(0.1, 50.0)),
       accel=st.one_of(st.none(), st.floats(1.0, 500.0)))
def test_the_output_stays_within_the_commands_and_their_rates(levels, n, w, rate, accel):
    """A positive impulse response and DC gain 1: y_d never leaves [min r, max r], and a
    rate limit bounds y_d' (to 1 + Ts max h)."""
    ts = 0.002
    commands = np.repeat(levels, 150)
    table, faults = run_filter(reference_filter(n, w, ts, rate_limit=rate, accel_limit=accel),
                               commands)
    lo, hi = min(levels), max(levels)
    slack = 1e-9 * max(1.0, abs(lo), abs(hi))
    assert faults == 0
    assert np.all(table[:, 0] >= lo - slack) and np.all(table[:, 0] <= hi + slack)
    if rate is not None:
        peak = w * n ** n * math.exp(-n) / math.factorial(n)  # max of the impulse response
        assert np.max(np.abs(table[:, 1])) <= rate * (1 + ts * peak) * (1 + 1e-9)
