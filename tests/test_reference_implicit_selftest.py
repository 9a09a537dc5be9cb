"""Self-tests of tests/reference_implicit.py: the implicit law on a double integrator
simulated here with its exact zero-order hold, and the scalar solutions against their
inclusions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from .reference_implicit import (
    ImplicitLaw,
    layer_target,
    prediction_row,
    sign_target,
    super_twisting_target,
)

B = 2.0
C = (3.0, 1.0)
X0 = (1.0, 0.0)


def reference(t: float) -> np.ndarray:
    """y_d = 0.5 + 0.2 t + 0.3 t^2 and its derivatives: y_d'' is constant, so the
    prediction's held q is exact (docs/implicit-law.md, section 2)."""
    return np.array([0.5 + 0.2 * t + 0.3 * t * t, 0.2 + 0.6 * t, 0.6])


def run(law: ImplicitLaw, samples: int, *, explicit: bool = False, b: float = B,
        d: float = 0.0, miss: bool = False) -> dict[str, np.ndarray]:
    """x1' = x2, x2' = b u + d with u held over each sample: the exact ZOH step.

    lambda stays 0 (the limits are never reached: checked by the callers' delta_u).
    ``miss``: the one-sample disturbance estimate (s_k minus the last prediction)."""
    ts = law.ts
    x = np.array(X0, dtype=float)
    w = 0.0
    out = {k: np.empty(samples) for k in ("s", "u", "du", "zeta", "w")}
    lam = np.zeros(2)
    previous = None
    for i in range(samples):
        if explicit:
            step = law.explicit(x, reference(i * ts), lam, w=w)
        else:
            s_k = law.sample(x, reference(i * ts), lam, w=w).s
            step = law.sample(x, reference(i * ts), lam, w=w,
                              miss=s_k - previous if miss and previous is not None else 0.0)
            previous = step.prediction
        acc = b * step.u + d
        x = np.array([x[0] + ts * x[1] + 0.5 * ts * ts * acc, x[1] + ts * acc])
        w = step.w_next
        for key, value in (("s", step.s), ("u", step.u), ("du", step.delta_u),
                           ("zeta", step.zeta), ("w", w)):
            out[key][i] = value
    return out


def law_of(ts: float, **kw) -> ImplicitLaw:
    values = dict(c=C, eta=1.0, k=0.0, m=(5.0, 5.0), b_hat=B, u_min=-100.0, u_max=100.0,
                  ts=ts)
    values.update(kw)
    return ImplicitLaw(**values)


def total_variation(u: np.ndarray) -> float:
    return float(np.sum(np.abs(np.diff(u))))


def sign_changes(u: np.ndarray) -> int:
    du = np.diff(u)
    du = du[np.abs(du) > 1e-9]  # rounding of p / g (p ~ 1e-14, g ~ 1e-2) is ignored
    return int(np.sum(du[1:] * du[:-1] < 0))


@pytest.mark.parametrize("k", [0.0, 4.0], ids=["k0", "k4"])
def test_nominal_sign_law_slides_exactly_in_finite_time(k):
    ts = 0.01
    law = law_of(ts, k=k)
    out = run(law, 400)
    assert np.all(out["du"] == 0.0)  # never saturated: lambda stays 0
    s0 = abs(out["s"][0])
    # reaching: |s| drops by at least g eta per sample (more with k > 0)
    bound = math.ceil(s0 / (law.g * law.eta)) + 1
    reached = int(np.argmax(np.abs(out["s"]) < 1e-12))
    assert 0 < reached <= bound
    assert np.max(np.abs(out["s"][reached:])) < 1e-12  # exactly 0, to rounding, for good
    # after reaching the input does not switch: Delta u keeps its sign
    assert sign_changes(out["u"][reached:]) <= 1
    explicit = run(law, 400, explicit=True)
    tv_implicit = total_variation(out["u"][reached:])
    tv_explicit = total_variation(explicit["u"][reached:])
    assert tv_explicit > 100.0 * tv_implicit, (tv_explicit, tv_implicit)
    assert sign_changes(explicit["u"][reached:]) > 0.8 * (400 - reached)


def test_euler_prediction_leaves_a_second_order_residual():
    """The forward-Euler prediction is not exact on the chain: s stays at O(Ts^2)."""
    tails = []
    for ts in (0.01, 0.005):
        out = run(law_of(ts, prediction="euler"), int(3.0 / ts))
        tails.append(float(np.max(np.abs(out["s"][len(out["s"]) // 2:]))))
    assert tails[0] > 1e-7
    assert 3.0 < tails[0] / tails[1] < 5.0  # second order: 4 for a halved Ts


def test_prediction_rows_for_n2():
    row, g = prediction_row([3.0, 1.0], 0.1)
    np.testing.assert_allclose(row, [3.0, 1.3], rtol=1e-15)
    assert g == pytest.approx(0.1 + 3.0 * 0.01 / 2, rel=1e-15)
    row, g = prediction_row([6.0, 3.0, 1.0], 0.1)  # third order, by the formula
    np.testing.assert_allclose(row, [6.0, 3.6, 1.0 + 0.3 + 0.03], rtol=1e-14)
    assert g == pytest.approx(0.1 + 3.0 * 0.005 + 6.0 * 0.001 / 6, rel=1e-14)


def test_constant_disturbance_leaves_s_at_g_times_d():
    """Model error: s_{k+1} = g d after the reaching phase, and u still does not switch."""
    law = law_of(0.01)
    out = run(law, 400, d=0.3)
    tail = out["s"][200:]
    np.testing.assert_allclose(tail, law.g * 0.3, rtol=1e-9)
    assert sign_changes(out["u"][200:]) <= 1


@pytest.mark.parametrize("ratio, settles", [(0.6, True), (1.5, True), (2.5, False)],
                         ids=["b-below", "b-above", "b-over-twice"])
def test_gain_error_contracts_only_below_twice_b_hat(ratio, settles):
    """Inside the band the law is deadbeat with loop gain b / b_hat: the miss is
    multiplied by (1 - b / b_hat) each sample, so s settles for 0 < b / b_hat < 2, at
    s = g (b - b_hat) u (the gain error acts as the disturbance (b - b_hat) u), and
    chatters again beyond (the projection then clips at +-1)."""
    law = law_of(0.01)
    out = run(law, 800, b=ratio * B)
    tail = out["s"][600:]
    if settles:
        np.testing.assert_allclose(tail, law.g * (ratio - 1.0) * B * out["u"][600:],
                                   rtol=1e-6)
        assert sign_changes(out["u"][600:]) <= 1
    else:
        assert np.max(np.abs(tail)) > 0.5 * law.g * law.eta
        assert sign_changes(out["u"][600:]) > 100


def test_disturbance_estimate_cancels_a_constant_disturbance():
    """With the miss added to the prediction, a constant d is cancelled exactly."""
    law = law_of(0.01)
    out = run(law, 400, d=0.3, miss=True)
    assert np.max(np.abs(out["s"][250:])) < 1e-11
    assert sign_changes(out["u"][250:]) <= 1


@pytest.mark.parametrize("ratio, settles", [(1.25, True), (1.45, False)],
                         ids=["inside-4/3", "beyond-4/3"])
def test_disturbance_estimate_narrows_the_gain_margin(ratio, settles):
    """The miss feedback makes the interior loop second order, z^2 - 2 (1 - r) z +
    (1 - r) with r = b / b_hat: stable (Jury) only for 0 < r < 4/3."""
    out = run(law_of(0.01), 1500, b=ratio * B, miss=True)
    tail = out["u"][1200:]
    if settles:
        assert sign_changes(tail) <= 1
    else:
        assert sign_changes(tail) > 50


def settled_from(s: np.ndarray, tol: float = 1e-11) -> int:
    """The first sample from which |s| < tol for good (len(s) if never)."""
    outside = np.nonzero(np.abs(s) >= tol)[0]
    return 0 if outside.size == 0 else int(outside[-1]) + 1


def test_nominal_super_twisting_slides_exactly_and_w_returns_to_zero():
    ts = 0.01
    law = law_of(ts, law="super-twisting", k1=1.5, k2=1.1, compensation="none")
    out = run(law, 1500)
    assert np.all(out["du"] == 0.0)
    reached = settled_from(out["s"])
    assert 0 < reached < 1000  # finite time, then exactly 0 to rounding
    assert np.max(np.abs(out["w"][reached + 2:])) < 1e-9
    assert sign_changes(out["u"][reached:]) <= 2
    explicit = run(law, 1500, explicit=True)
    assert total_variation(explicit["u"][reached:]) > 20 * total_variation(out["u"][reached:])


def test_super_twisting_constant_disturbance_fixed_point():
    """With q held and d unknown, the fixed point is s = g d, w = -d (section 4)."""
    law = law_of(0.01, law="super-twisting", k1=1.5, k2=1.1, compensation="none")
    out = run(law, 3000, d=0.3)
    np.testing.assert_allclose(out["s"][-100:], law.g * 0.3, rtol=1e-6)
    np.testing.assert_allclose(out["w"][-100:], -0.3, rtol=1e-6)


def test_saturation_clips_the_implicit_v_and_clamping_skips_the_step():
    law = law_of(0.01, law="super-twisting", k1=1.5, k2=1.1, compensation="clamping",
                 u_min=-0.2, u_max=0.2)
    x = np.array([1.0, 0.0])
    step = law.sample(x, reference(0.0), np.zeros(2), w=0.0)
    assert step.v < -0.2 and step.u == -0.2 and step.delta_u == step.u - step.v
    # s > 0 pushes w down (zeta = 1), which pushes v further below u_min: skipped
    assert step.w_next == 0.0
    free = law_of(0.01, law="super-twisting", k1=1.5, k2=1.1, compensation="none",
                  u_min=-0.2, u_max=0.2).sample(x, reference(0.0), np.zeros(2), w=0.0)
    assert free.w_next == pytest.approx(-0.01 * 1.1)
    assert free.v < step.v  # the re-solve without the integral step asks for less


finite = st.floats(-1e3, 1e3, allow_nan=False)
positive = st.floats(1e-4, 1e2)


@settings(max_examples=80, deadline=None)
@given(finite, positive, positive, st.floats(0.0, 1e2))
def test_sign_target_solves_its_inclusion(sigma, g, eta, k):
    target, zeta = sign_target(sigma, g, eta, k)
    assert abs(zeta) <= 1.0
    assert target * (1 + g * k) + g * eta * zeta == pytest.approx(
        sigma, abs=1e-9 * (1 + abs(sigma)))
    if target != 0.0:
        assert zeta == math.copysign(1.0, target)


@settings(max_examples=80, deadline=None)
@given(finite, positive, positive, st.floats(0.0, 1e2), positive)
def test_layer_target_solves_its_equation(sigma, g, eta, k, phi):
    target, value = layer_target(sigma, g, eta, k, phi)
    assert value == pytest.approx(min(1.0, max(-1.0, target / phi)), abs=1e-12)
    assert target * (1 + g * k) + g * eta * value == pytest.approx(
        sigma, abs=1e-9 * (1 + abs(sigma)))


@settings(max_examples=120, deadline=None)
@given(finite, positive, positive, positive, st.floats(0.0, 1e2), st.floats(0.0, 1e2))
def test_super_twisting_target_solves_its_inclusion(a, g, ts, k1, k2, k):
    target, zeta = super_twisting_target(a, g, ts, k1, k2, k)
    assert abs(zeta) <= 1.0
    root = math.copysign(math.sqrt(abs(target)), target) if target else 0.0
    lhs = target * (1 + g * k) + g * k1 * root + g * ts * k2 * zeta
    assert lhs == pytest.approx(a, abs=1e-9 * (1 + abs(a)))
    if target != 0.0:
        assert zeta == math.copysign(1.0, target)
