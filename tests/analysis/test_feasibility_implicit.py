"""The feasibility band of the implicit law (docs: the implicit law, Section 7).

Once slid the implicit sign law holds |s| <= g delta, g = sum_i c_i Ts^(n-i+1)/(n-i+1)!
(the input's gain in the exact one-step prediction of s, written here from its
formula) and delta the report's mismatch bound; with a layer phi delta / eta is added.
It needs delta < eta and 0 < b / b_hat < 2, else the report states no band.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde


def _g(c, ts):
    n = len(c)
    return sum(c[i] * ts ** (n - i) / math.factorial(n - i) for i in range(n))


def _motor(**values):
    return smcde.load_scenario("paper-motor-feasible").with_values(
        {"controller.b_hat": 23.0, "controller.discretization": "implicit", **values})


def test_the_implicit_sign_band_is_g_times_the_mismatch_and_holds_on_the_run():
    sc = _motor()
    rep = smcde.feasibility(sc)
    delta = 10.0  # b_hat = b, f = f_hat: the mismatch bound is D = max |10 sin t|
    g = _g(list(sc.controller.c), sc.simulation.sample_time)
    assert rep.quasi_sliding_band == pytest.approx(g * delta, rel=1e-12)
    assert "implicit sign law" in rep.verdict
    explicit = smcde.feasibility(sc.with_values({"controller.discretization": "explicit"}))
    assert rep.quasi_sliding_band < explicit.quasi_sliding_band  # about half of it here
    r = smcde.simulate(sc)
    half = len(r.t) // 2
    assert np.max(np.abs(r.s[half:])) <= rep.quasi_sliding_band * (1 + 1e-6)


def test_a_layer_adds_phi_delta_over_eta():
    sc = _motor(**{"controller.switching": "sat", "controller.boundary_layer": 0.05})
    rep = smcde.feasibility(sc)
    g = _g(list(sc.controller.c), sc.simulation.sample_time)
    eta = float(sc.controller.eta)
    assert rep.quasi_sliding_band == pytest.approx(0.05 * 10.0 / eta + g * 10.0, rel=1e-12)


@pytest.mark.parametrize("b_hat", [11.0, 5.0], ids=["b-over-b_hat-2.1", "b-over-b_hat-4.6"])
def test_no_band_is_stated_when_the_deadbeat_correction_overshoots(b_hat):
    rep = smcde.feasibility(_motor(**{"controller.b_hat": b_hat}))
    assert math.isinf(rep.quasi_sliding_band)
    assert not rep.sample_time_fits
    assert "deadbeat correction is not bounded" in rep.verdict
    assert rep.classification != "FEASIBLE"


@pytest.mark.parametrize(("alpha", "limit"), [(1.0, 4 / 3), (0.5, 1.6)])
def test_with_the_disturbance_estimate_the_gain_limit_is_four_over_two_plus_alpha(alpha,
                                                                                   limit):
    """b / b_hat = 1.5, eta above the mismatch bound (10 + (b - b_hat) u_max = 13.8):
    inside (0, 2) without the estimate, so a band; with it the limit
    is 4 / (2 + alpha) (docs: the implicit law, Section 6a): no band at alpha = 1 (the
    run chatters, done_check.md), the band at alpha = 0.5."""
    values = {"controller.b_hat": 23.0 / 1.5, "controller.eta": 20.0}  # delta < eta
    assert math.isfinite(smcde.feasibility(_motor(**values)).quasi_sliding_band)
    rep = smcde.feasibility(_motor(**values, **{
        "controller.disturbance_estimate": "one-sample",
        "controller.disturbance_estimate_gain": alpha}))
    assert math.isinf(rep.quasi_sliding_band) is (1.5 >= limit)
    if 1.5 >= limit:
        assert f"outside (0, 4 / (2 + alpha) = {limit:.4g}, with the estimate)" in rep.verdict
