"""The implicit discretisation (controller.discretization = "implicit").

References: tests/reference_implicit.py (written from docs/implicit-law.md, imports
nothing of smcde), replayed on logged closed-loop runs sample by sample; the analytic
nominal case (f_hat = f, b_hat = b, no disturbance, a polynomial reference, limits never
reached), where s must reach 0 in finitely many samples and stay; the invariants with
saturation (|u| within the limits, lambda = 0 and xi = 0 while v never left them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcde
from smcde.control.implicit import prediction_tables
from smcde.errors import ScenarioError

from ..reference_implicit import ImplicitLaw


def _scenario(law, comp, kind="sign", *, u_max=1.2, u_min=-0.8, t_final=1.0, disc="implicit"):
    chosen = {} if disc is None else {"discretization": disc}
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 3.0, "u_max": u_max, "u_min": u_min,
                  "f": "-a*x2 + 0.5*sin(x1)", "params": {"a": 2.0}, "x0": [0.6, 0.0],
                  "disturbance": "0.3*sin(7*t)", "disturbance_bound": 0.3},
        "reference": {"y_d": "sin(2*t)"},
        "controller": {"c": [6.0, 1.0], "eta": 1.5, "k": 0.5, "m": [3.0, 4.0],
                       "b_hat": 2.6, "params": {"a": 1.5}, "law": law,
                       "compensation": comp, "switching": kind, "boundary_layer": 0.05,
                       **chosen},
        "simulation": {"t_final": t_final, "sample_time": 0.002}})


def _law(problem):
    sc, gains = problem.scenario, problem.controller.gains
    c = sc.controller
    return ImplicitLaw(c=tuple(c.c), eta=c.eta, k=c.k, m=tuple(c.m),
                       b_hat=problem.controller.b_hat, u_min=problem.plant.u_min,
                       u_max=problem.plant.u_max, ts=problem.sample_time, law=c.law,
                       switching=c.switching, phi=c.boundary_layer, k1=gains["k1"],
                       k2=gains["k2"], k_aw=gains["antiwindup_gain"], compensation=c.compensation,
                       kappa=gains["aux_gain"] if c.compensation == "chen-ge-ren" else 0.0)


CASES = [("smc", comp, kind) for comp in ("none", "paper", "deadzone", "chen-ge-ren")
         for kind in ("sign", "sat")] + \
        [("super-twisting", comp, "sign") for comp in
         ("none", "paper", "chen-ge-ren", "clamping", "back-calculation")]


@pytest.mark.parametrize(("law", "comp", "kind"), CASES, ids=["-".join(c) for c in CASES])
def test_the_compiled_sample_is_the_reference_on_a_logged_run(law, comp, kind):
    """Every sample of a run with saturation, model error and a disturbance: the logged
    x, y_d^(0..2), lambda, w, xi through the reference give the logged v and u."""
    problem = smcde.resolve(_scenario(law, comp, kind))
    result = smcde.simulate(problem)
    ref = _law(problem)
    yd = problem.yd
    x = np.asarray(result.x)
    lam = np.asarray(result.lambda_)
    w = np.asarray(result.w) if result.w is not None else np.zeros(len(result.t))
    xi = np.asarray(result.xi) if result.xi is not None else np.zeros(len(result.t))
    for k in range(len(result.t)):
        f_hat = -1.5 * x[k, 1] + 0.5 * math.sin(x[k, 0])
        got = ref.sample(x[k], yd[k], lam[k], f_hat=f_hat, w=w[k], xi=xi[k])
        assert result.s[k] == pytest.approx(got.s, rel=1e-9, abs=1e-12), k
        assert result.v[k] == pytest.approx(got.v, rel=1e-9, abs=1e-10), k
        assert result.u[k] == pytest.approx(got.u, rel=1e-9, abs=1e-10), k
        if k + 1 < len(result.t) and law == "super-twisting":
            assert w[k + 1] == pytest.approx(got.w_next, rel=1e-9, abs=1e-10), k
    saturated = np.count_nonzero(np.asarray(result.delta_u))
    assert 0 < saturated < len(result.t)  # both regimes are exercised


def test_explicit_is_the_default_and_implicit_cuts_the_chattering():
    wide = {"u_max": 20.0, "u_min": -20.0}
    explicit = smcde.simulate(_scenario("smc", "paper", disc="explicit", **wide))
    default = smcde.simulate(_scenario("smc", "paper", disc=None, **wide))
    assert default.scenario.controller.discretization == "explicit"
    for name in ("u", "v", "s", "lambda_"):
        np.testing.assert_array_equal(getattr(explicit, name), getattr(default, name))
    implicit = smcde.simulate(_scenario("smc", "paper", **wide))
    tv = [float(np.abs(np.diff(r.u)).sum()) for r in (explicit, implicit)]
    assert tv[1] < tv[0] / 10


def test_tanh_and_an_unknown_discretization_are_refused():
    with pytest.raises(ScenarioError, match="controller.discretization.*tanh"):
        _scenario("smc", "paper", "tanh")
    with pytest.raises(ScenarioError, match="controller.discretization.*'backward'.*"
                                            "\"explicit\" \\| \"implicit\""):
        _scenario("smc", "paper", disc="backward")


def test_prediction_tables_are_the_exact_step_of_the_chain():
    c = np.array([[6.0, 11.0, 6.0, 1.0]])
    ts = 0.01
    p, g = prediction_tables(c, ts)
    # E' = N E + e_n q: exp(N Ts) and Gamma by the series (N nilpotent)
    n = 4
    nil = np.diag(np.ones(n - 1), 1)
    expm = sum(np.linalg.matrix_power(nil * ts, j) / math.factorial(j) for j in range(n))
    gamma = sum(np.linalg.matrix_power(nil, j) @ np.eye(n)[:, -1] * ts ** (j + 1)
                / math.factorial(j + 1) for j in range(n))
    np.testing.assert_allclose(p[0], c[0] @ expm, rtol=1e-14)
    assert g[0] == pytest.approx(c[0] @ gamma, rel=1e-14)


@pytest.mark.parametrize("law", ["smc", "super-twisting"])
def test_nominal_loop_slides_exactly_in_finite_time_and_u_does_not_switch(law):
    """f_hat = f constant, b_hat = b, no disturbance, y_d of degree 2 (y_d'' constant),
    limits never reached: the prediction is exact, so s reaches 0 to rounding after
    finitely many samples and stays there, and u does not switch."""
    def run(disc):
        return smcde.simulate(smcde.scenario_from_dict({
            "plant": {"order": 2, "b": 2.0, "u_max": 50.0, "f": "-1.0", "x0": [0.3, 0.0]},
            "reference": {"y_d": "0.5*t**2"},
            "controller": {"c": [4.0, 1.0], "eta": 2.0, "k": 0.0, "law": law,
                           "compensation": "paper", "discretization": disc,
                           "k1": 3.0, "k2": 2.0},
            "simulation": {"t_final": 2.0, "sample_time": 0.005}}))
    implicit, explicit = run("implicit"), run("explicit")
    assert np.all(np.asarray(implicit.delta_u) == 0)  # the limits are never reached
    s = np.abs(np.asarray(implicit.s))
    scale = abs(float(implicit.s[0]))
    zero = np.flatnonzero(s > 1e-12 * scale + 1e-13)
    reached = int(zero[-1]) + 1 if zero.size else 0
    g = 0.005 + 4.0 * 0.005 ** 2 / 2
    if law == "smc":  # outside the band |s| falls by at least g eta per sample
        assert reached <= math.ceil(scale / (g * 2.0)) + 2
    assert 0 < reached < len(s) // 2
    assert np.all(s[reached:] <= 1e-12 * scale + 1e-13)  # and stays
    steps = np.diff(np.asarray(implicit.u)[reached + 1:])
    jump = np.abs(np.diff(np.asarray(explicit.u)[len(s) // 2:]))
    if law == "smc":  # the explicit law switches by 2 eta / b_hat = 2 every sample
        assert jump.max() > 1.9
    # on s = 0, e decays as exp(-c_1 t): u moves smoothly and monotonically to
    # (y_d'' - f) / b, by less than a hundredth of the explicit law's jump 2 eta / b
    assert np.abs(steps).max() < 0.01 * 2.0
    assert np.all(steps >= 0) or np.all(steps <= 0)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(law=st.sampled_from(["smc", "super-twisting"]),
       comp=st.sampled_from(["paper", "deadzone", "chen-ge-ren", "none"]),
       u_max=st.floats(0.4, 2.0), u_min=st.floats(-2.0, -0.2),
       kind=st.sampled_from(["sign", "sat"]))
def test_with_saturation_u_stays_within_the_limits_and_lambda_waits_for_it(
        law, comp, u_max, u_min, kind):
    if law == "super-twisting":
        kind = "sign"
        comp = "clamping" if comp == "deadzone" else comp
    r = smcde.simulate(_scenario(law, comp, kind, u_max=u_max, u_min=u_min, t_final=0.4))
    u = np.asarray(r.u)
    assert np.all(u <= u_max) and np.all(u >= u_min)
    du = np.asarray(r.delta_u)
    first = int(np.argmax(du != 0)) if np.any(du != 0) else len(du)
    # the states at t_k depend on the deficits of samples 0..k-1 only
    assert np.all(np.asarray(r.lambda_)[:first + 1] == 0)
    if r.xi is not None:
        assert np.all(np.asarray(r.xi)[:first + 1] == 0)


def test_batch_variants_carry_the_discretization_and_their_own_prediction():
    """A batch that varies c (so P and g per variant) gives each variant the metrics of
    its own single run (to rounding of the accumulated sum), and not the explicit law's."""
    scenario = _scenario("smc", "paper", u_max=20.0, u_min=-20.0, t_final=0.5)
    cs = np.array([[4.0, 1.0], [9.0, 1.0]])
    batch = smcde.simulate_batch(scenario, {"controller.c": cs}, workers=1)
    explicit = smcde.simulate_batch(_scenario("smc", "paper", u_max=20.0, u_min=-20.0,
                                              t_final=0.5, disc="explicit"),
                                    {"controller.c": cs}, workers=1)
    for i, c in enumerate(cs):
        single = smcde.simulate(scenario.with_values({"controller.c": list(c)}))
        tv = float(np.abs(np.diff(single.u)).sum())
        assert batch.metrics["control_total_variation"][i] == pytest.approx(tv, rel=1e-12)
        assert explicit.metrics["control_total_variation"][i] != pytest.approx(tv, rel=1e-3)
