"""The feasibility report: what exact tracking needs against the input limit."""

from __future__ import annotations

import pytest

import smcde

from .conftest import short


def test_paper_numbers_are_declared_infeasible():
    rep = smcde.feasibility(smcde.load_scenario("paper-motor"), b_hat=23.0)
    assert rep.authority == pytest.approx(23 * 0.43)  # 9.89 < D = 10
    assert not rep.authority_exceeds_disturbance and not rep.feasible
    assert "INFEASIBLE" in rep.verdict and "9.89" in rep.verdict
    assert "no controller can" in rep.verdict
    # analytic: y_d = sin t, f = 0: u_req = (-sin t -+ 10) / 23, peak (1 + 10) / 23.
    assert rep.peak_required_u == pytest.approx(11 / 23, rel=1e-6)
    assert rep.required_exceeds_limit_fraction == 1.0  # 10/23 = 0.435 > 0.43 always
    assert rep.switching_demand == pytest.approx(10.5 / 23)
    assert not rep.switching_fits


def test_feasible_variant_is_feasible():
    rep = smcde.feasibility(smcde.load_scenario("paper-motor-feasible"), b_hat=23.0)
    assert rep.feasible and rep.authority == pytest.approx(11.5)
    assert rep.verdict.startswith("FEASIBLE")


def test_actual_disturbance_need_is_analytic():
    # y_d = sin t, d = 10 sin t: u = (-sin t - 10 sin t) / 23 -> peak 11/23, and it
    # exceeds 0.43 where |sin t| > 0.43 * 23 / 11.
    rep = smcde.feasibility(short("paper-motor", 20.0), b_hat=23.0)
    assert rep.peak_required_u_actual == pytest.approx(11 / 23, rel=1e-6)
    assert 0.2 < rep.actual_exceeds_limit_fraction < 0.35


def test_disturbance_bound_defaults_to_the_observed_maximum():
    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 5.0, "u_max": 1.0, "disturbance": "2*sin(t)"},
        "reference": {"y_d": "0"}, "controller": {"eta": 2.5},
        "simulation": {"t_final": 4.0}})
    rep = smcde.feasibility(sc)
    assert rep.disturbance_bound_source == "max |d| over the run"
    assert rep.disturbance_bound == pytest.approx(2.0, rel=1e-6)
    assert rep.feasible


def test_eta_below_d_is_reported():
    rep = smcde.feasibility(short("paper-motor-feasible", 2.0, controller__eta=5.0), b_hat=23.0)
    assert not rep.eta_covers_disturbance and not rep.feasible
    assert "eta = 5 < D = 10" in rep.verdict
