"""The implicit law's one-sample disturbance estimate (controller.disturbance_estimate).

References: the estimate's recurrence written here from docs/implicit-law.md, section 6
(d_k = (1 - alpha) d_(k-1) + alpha (s_k - s^_k) / g, the law with R_k - d_k, s^_(k+1)
the model's s for the applied u), with the independent controller sample of
tests/reference_implicit.py, replayed on logged runs; the nominal case (the estimate
stays at rounding and the loop is the implicit law's without it); a constant
disturbance (estimated exactly after one sample, geometrically with alpha < 1); the
gain margin 0 < b / b_hat < 4 / (2 + alpha) derived for n = 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcde
from smcde.control.controller import state_size
from smcde.errors import ScenarioError
from smcde.model.controller_inputs import controller_config
from smcde.scenario.serialise import scenario_dict

from .test_implicit import _law, _scenario

ESTIMATE = "controller.disturbance_estimate"
GAIN = "controller.disturbance_estimate_gain"


def _estimated(scenario, alpha=1.0):
    return scenario.with_values({ESTIMATE: "one-sample", GAIN: alpha})


def _estimates(result):
    """d_k of every sample, from the stepping controller fed the logged readings (its
    state vector ends with d, s^, primed)."""
    problem = result.problem
    ctrl = smcde.DiscreteController(problem)
    config = controller_config(problem)
    states = np.zeros(state_size(problem.order, config.observer,
                                 len(problem.scenario.sensor.measured),
                                 problem.observer.disturbance_order, config.estimate))
    out = []
    for k, x in enumerate(result.x):
        signals, states = ctrl.evaluate(k, x, states)
        assert signals["u"] == result.u[k]
        out.append(states[-3])
    for k, x in enumerate(result.x[:5]):  # the same through the snapshot of step()
        ctrl.step(k * problem.sample_time, x)
        assert ctrl.state.disturbance_estimate == out[k]
    return np.array(out)


CASES = [("smc", comp, kind, alpha) for comp in ("none", "paper", "deadzone", "chen-ge-ren")
         for kind, alpha in (("sign", 1.0), ("sat", 0.4))] + \
        [("super-twisting", "clamping", "sign", 1.0), ("super-twisting", "paper", "sign", 0.7)]


@pytest.mark.parametrize(("law", "comp", "kind", "alpha"), CASES,
                         ids=[f"{a}-{b}-{c}-{d}" for a, b, c, d in CASES])
def test_the_estimate_is_its_formula_on_a_logged_run(law, comp, kind, alpha):
    """Every sample of a run with saturation, model error (f_hat != f, b_hat != b) and a
    disturbance: the recurrence written here, through the reference sample, gives the
    logged s, v and u, and the stepping controller's d_k."""
    problem = smcde.resolve(_estimated(_scenario(law, comp, kind), alpha))
    result = smcde.simulate(problem)
    ref = _law(problem)
    g, b_hat = ref.g, ref.b_hat
    dead = problem.controller.gains["deadzone"]
    x, lam = np.asarray(result.x), np.asarray(result.lambda_)
    w = np.asarray(result.w) if result.w is not None else np.zeros(len(result.t))
    xi = np.asarray(result.xi) if result.xi is not None else np.zeros(len(result.t))
    d, s_hat, primed, ds = 0.0, 0.0, False, []
    for k in range(len(result.t)):
        f_hat = -1.5 * x[k, 1] + 0.5 * math.sin(x[k, 0])
        e, _ = ref.errors(x[k], problem.yd[k], lam[k])
        if primed:  # the miss of the last prediction, over g
            d = (1 - alpha) * d + alpha * (float(np.dot(ref.c, e)) - s_hat) / g
        ds.append(d)
        got = ref.sample(x[k], problem.yd[k], lam[k], f_hat=f_hat, w=w[k], xi=xi[k],
                         miss=g * d)
        assert result.s[k] == pytest.approx(got.s, rel=1e-9, abs=1e-12), k
        assert result.v[k] == pytest.approx(got.v, rel=1e-9, abs=1e-9), k
        assert result.u[k] == pytest.approx(got.u, rel=1e-9, abs=1e-9), k
        # got.prediction is the model's s_(k+1) for v; the deficit delta_u reaches s
        # except the part Eq. 11 takes into lambda_1^(n)
        du = got.u - got.v
        excess = abs(du) - dead
        drive = {"paper": b_hat * du,
                 "deadzone": b_hat * math.copysign(excess, du) if excess > 0 else 0.0
                 }.get(comp, 0.0)
        s_hat, primed = got.prediction + g * (b_hat * du - drive), True
    np.testing.assert_allclose(_estimates(result), ds, rtol=1e-7, atol=1e-7)
    assert 0 < np.count_nonzero(np.asarray(result.delta_u)) < len(result.t)
    assert np.ptp(ds) > 0.1  # the estimate has something to follow


def _nominal(estimate="none", *, disturbance="0", b_hat=2.0, alpha=1.0, u_max=50.0,
             comp="paper", law="smc", order=2, ts=0.005, t_final=2.0):
    """f_hat = f constant, y_d a polynomial with constant y_d^(n): the model's prediction
    is exact up to the disturbance and b_hat != b."""
    chain = {2: ([4.0, 1.0], [0.3, 0.0], "0.5*t**2"), 1: ([1.0], [0.5], "0.3*t")}[order]
    return smcde.simulate(smcde.scenario_from_dict({
        "plant": {"order": order, "b": 2.0, "u_max": u_max, "u_min": -u_max, "f": "-1.0",
                  "x0": chain[1], "disturbance": disturbance},
        "reference": {"y_d": chain[2]},
        "controller": {"c": chain[0], "eta": 2.0, "k": 0.0, "law": law, "b_hat": b_hat,
                       "compensation": comp, "discretization": "implicit", "k1": 3.0,
                       "k2": 2.0, "disturbance_estimate": estimate,
                       "disturbance_estimate_gain": alpha},
        "simulation": {"t_final": t_final, "sample_time": ts}}))


@pytest.mark.parametrize("law", ["smc", "super-twisting"])
def test_in_the_nominal_case_the_estimate_stays_at_rounding_and_changes_nothing(law):
    plain, estimated = _nominal(law=law), _nominal("one-sample", law=law)
    d = _estimates(estimated)
    assert np.abs(d).max() < 1e-9  # rounding of s over g
    u = np.asarray(estimated.u)
    np.testing.assert_allclose(u, plain.u, rtol=0, atol=1e-9 * np.abs(u).max())
    np.testing.assert_allclose(estimated.s, plain.s, rtol=0, atol=1e-12)
    assert np.all(np.asarray(estimated.delta_u) == 0) and np.all(np.abs(u) <= 50.0)
    assert np.all(np.asarray(estimated.lambda_) == 0)  # never saturated: lambda = 0


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_a_constant_disturbance_is_estimated_after_a_few_samples(alpha):
    """d = 0.7: the miss of every prediction is g d exactly, so d_k = 0.7 (1 - (1 -
    alpha)^k); once sliding, the estimate cancels d and s goes to 0 (without it, the
    implicit law settles at s = g d)."""
    with_it, without = _nominal("one-sample", disturbance="0.7", alpha=alpha), \
        _nominal(disturbance="0.7")
    d = _estimates(with_it)
    k = np.arange(len(d))
    np.testing.assert_allclose(d, 0.7 * (1 - (1 - alpha) ** k), rtol=0, atol=1e-9)
    assert abs(d[3] - 0.7) <= 0.7 * (1 - alpha) ** 3 + 1e-9  # stated: after 3 samples
    g = 0.005 + 4.0 * 0.005 ** 2 / 2
    half = len(d) // 2
    assert np.abs(np.asarray(without.s)[half:]) == pytest.approx(g * 0.7, rel=1e-6)
    assert np.abs(np.asarray(with_it.s)[half:]).max() < 1e-10


@pytest.mark.parametrize(("alpha", "ratio", "settles"),
                         [(1.0, 1.25, True), (1.0, 1.45, False), (0.5, 1.45, True),
                          (0.5, 1.75, False)])
def test_the_gain_margin_is_four_over_two_plus_alpha(alpha, ratio, settles):
    """n = 1 inside the band: (s/g, d) obey z^2 - (2 - r (1 + alpha)) z + (1 - r) with
    r = b / b_hat, stable (Jury) for 0 < r < 4 / (2 + alpha): 4/3 at alpha = 1, 1.6 at
    alpha = 0.5. Stable, s goes to 0 (the gain error is estimated too); unstable, the
    loop leaves the band and the projection clips (the sign law's chattering)."""
    run = _nominal("one-sample", disturbance="0.5", b_hat=2.0 / ratio, alpha=alpha,
                   order=1, ts=0.01, t_final=3.0)
    assert (ratio < 4 / (2 + alpha)) is settles
    tail = np.abs(np.asarray(run.s)[2 * len(run.t) // 3:]).max()
    assert (tail < 1e-9) if settles else (tail > 1e-3)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(comp=st.sampled_from(["none", "chen-ge-ren", "paper", "deadzone"]),
       u_max=st.floats(0.3, 0.8), alpha=st.floats(0.2, 1.0))
def test_with_saturation_u_stays_within_the_limits_and_the_deficit_is_no_disturbance(
        comp, u_max, alpha):
    """The nominal plant, saturated: |u| within the limits and lambda = 0 until the first
    deficit; where lambda stays 0 (none, chen-ge-ren) the prediction for the applied u
    is exact, so the estimate stays at rounding although u saturates."""
    # measured saturated samples (comp none): 60 at u_max = 0.7, 40 at 0.8, 10 at 0.89,
    # 5 at 0.9: up to 0.8 every draw saturates for long enough to test what follows
    r = _nominal("one-sample", u_max=u_max, alpha=alpha, comp=comp, t_final=0.6)
    u, du = np.asarray(r.u), np.asarray(r.delta_u)
    assert np.all(np.abs(u) <= u_max) and np.count_nonzero(du) > 10
    first = int(np.argmax(du != 0))
    assert np.all(np.asarray(r.lambda_)[:first + 1] == 0)
    if comp in ("none", "chen-ge-ren"):
        assert np.abs(_estimates(r)).max() < 1e-9


def test_bad_settings_are_refused_with_the_key():
    base = _scenario("smc", "paper")
    with pytest.raises(ScenarioError, match="controller.disturbance_estimate.*'two'"):
        base.with_values({ESTIMATE: "two"})
    with pytest.raises(ScenarioError, match="disturbance_estimate_gain.*1.5.*\\(0, 1\\]"):
        base.with_values({ESTIMATE: "one-sample", GAIN: 1.5})
    with pytest.raises(ScenarioError, match="needs controller.discretization = \"implicit\""):
        _scenario("smc", "paper", disc="explicit").with_values({ESTIMATE: "one-sample"})
    kalman = _estimated(base).with_values({
        "sensor.measured": "y", "sensor.noise_std": 1e-3,
        "controller.observer": "extended-kalman",
        "controller.disturbance_feedforward": True})
    with pytest.raises(ScenarioError, match="disturbance_feedforward.*false"):
        smcde.simulate(kalman)
    # the default keeps every run as it was, and a written scenario leaves it out
    assert base.controller.disturbance_estimate == "none"
    assert "disturbance_estimate" not in scenario_dict(base)["controller"]
    written = scenario_dict(_estimated(base, 0.5))["controller"]
    assert written["disturbance_estimate"] == "one-sample"
    assert written["disturbance_estimate_gain"] == 0.5
