"""The feasibility report for the super-twisting law (smcde.analysis.feasibility_st)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde import feasibility


def _scenario(**controller):
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 4.0, "u_max": 2.0, "disturbance": "0.5*sin(2*t)",
                  "x0": [0.3, 0.0]},
        "reference": {"y_d": "sin(t)", "mu": 0.02},
        "controller": {"c": [5.0, 1.0], "law": "super-twisting", **controller},
        "simulation": {"t_final": 2.0, "sample_time": 0.001}})


def test_levant_condition_with_L_the_disturbance_rate():
    # d = 0.5 sin 2t: L = max|d'| = 1; k2 = 3 > 1 and k1^2 = 9 >= 4 (3 + 1) / 2 = 8
    rep = feasibility(_scenario(k1=3.0, k2=3.0))
    assert rep.law == "super-twisting"
    assert rep.super_twisting_rate_bound == pytest.approx(1.0, rel=1e-5)
    assert rep.super_twisting_gain_condition and rep.eta_covers_uncertainty
    assert not rep.transient_saturates  # so the condition speaks: without "guaranteed"
    assert "s converges in finite time while the input stays unsaturated" in rep.verdict
    assert "is guaranteed" not in rep.verdict
    weak = feasibility(_scenario(k1=2.0, k2=3.0))  # 4 < 8
    assert not weak.super_twisting_gain_condition
    assert "k1^2 = 4 < 8" in weak.verdict


def test_never_feasible_and_says_why():
    rep = feasibility(_scenario(k1=3.0, k2=3.0))
    assert rep.classification == "NOT GUARANTEED" and not rep.feasible
    assert "not bounded for super-twisting" in rep.verdict
    assert not rep.reaching_fits and rep.predicted_time_to_accuracy is None


def test_initial_control_is_the_law_at_t0():
    rep = feasibility(_scenario(k1=3.0, k2=3.0, k=0.5))
    # e(0) = [0.3, -1], s0 = 5 * 0.3 - 1 = 0.5; v0 = (-5 (-1) + 0 - 0 - 3 sqrt(0.5) - 0.25) / 4
    assert rep.initial_sliding_variable == pytest.approx(0.5)
    assert rep.initial_control == pytest.approx((5.0 - 3.0 * math.sqrt(0.5) - 0.25) / 4.0)


def test_a_model_error_leaves_L_unknown():
    rep = feasibility(_scenario(k1=3.0, k2=3.0, b_hat=3.5))
    assert math.isnan(rep.super_twisting_rate_bound)
    assert not rep.super_twisting_gain_condition
    assert "Levant's gain condition is not shown" in rep.verdict


def test_the_necessary_condition_does_not_depend_on_the_law():
    printed = smcde.load_scenario("paper-motor").with_values({"controller.b_hat": 23.0})
    smc = feasibility(printed)
    st = feasibility(printed.with_values({"controller.law": "super-twisting"}))
    assert smc.classification == st.classification == "INFEASIBLE"
    assert (smc.required_u_min, smc.required_u_max) == (st.required_u_min, st.required_u_max)


# ------------------------------------- issue 19 (c): the transient, not v(0) alone

def _unstable(**values):
    # x2' = 3 x1 + u + d with |u| <= 4.6: exact tracking of sin t needs |u| <= 4.5
    data = {"plant": {"order": 2, "f": "3*x1", "b": 1.0, "u_max": 4.6, "x0": [0.3, 0.0],
                      "disturbance": "0.5*sin(5*t)"},
            "reference": {"y_d": "sin(t)"},
            "controller": {"law": "super-twisting", "compensation": "none"},
            "simulation": {"t_final": 10.0}}
    for dotted, value in values.items():
        section, key = dotted.split("__")
        data[section][key] = value
    return smcde.scenario_from_dict(data)


@pytest.mark.parametrize(("values", "saturates"), [
    ({}, True), ({"plant__u_max": 20.0}, False),
    ({"plant__x0": [0.0, 1.0]}, False), ({"plant__u_max": 1.2, "plant__f": "0"}, True)],
    ids=["saturates", "wide-limit", "on-reference", "tight-limit"])
def test_predicted_saturation_agrees_with_the_run(values, saturates):
    sc = _unstable(**values)
    rep = feasibility(sc)
    r = smcde.simulate(sc)
    measured = np.flatnonzero(r.u != r.v)
    assert bool(measured.size) == saturates == rep.transient_saturates, rep.verdict
    assert "is guaranteed" not in rep.verdict and not rep.feasible
    if saturates:
        # the prediction starts no later than the run (both from the same first sample)
        assert rep.transient_saturation_time <= r.t[measured[0]] + 1e-9
        assert not rep.saturation_recovery_guaranteed
        assert rep.windup_risk and "Windup" in rep.verdict
        assert "convergence is not shown" in rep.verdict or \
            not rep.super_twisting_gain_condition
    else:
        assert rep.transient_saturation_time is None and not rep.windup_risk


def test_clamping_is_not_warned_of_windup_back_calculation_is():
    clamped = feasibility(_unstable(controller__compensation="clamping"))
    assert clamped.transient_saturates and not clamped.windup_risk
    data = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
            "controller": {"law": "super-twisting"}}
    assert smcde.scenario_from_dict(data).controller.compensation == "clamping"  # default
    back = feasibility(_unstable(controller__compensation="back-calculation"))
    assert back.windup_risk and "k_aw b_hat (u - v)" in back.verdict


def test_no_runtime_warning_with_d_zero(recwarn):
    import warnings

    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 1.0, "u_max": 5.0, "x0": [0.5, 0.0]},
        "reference": {"y_d": "sin(t)"}, "controller": {"law": "super-twisting"},
        "simulation": {"t_final": 5.0}})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = feasibility(sc)
    assert rep.super_twisting_rate_bound == 0.0 and rep.classification == "NOT GUARANTEED"
