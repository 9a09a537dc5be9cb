"""The feasibility report: what exact tracking needs against the input limit."""

from __future__ import annotations

import pytest

import smcde

from ..conftest import short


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


def _scenario(**values):
    data = {"plant": {"order": 2, "b": 1.0, "u_max": 2.0, "u_min": -0.1, "disturbance": "0"},
            "reference": {"y_d": "t**2/2"}, "controller": {"eta": 0.5},
            "simulation": {"t_final": 2.0}}
    for dotted, value in values.items():
        section, key = dotted.split("__")
        data[section][key] = value
    return smcde.scenario_from_dict(data)


def test_asymmetric_limits_are_checked_side_by_side():
    # y_d'' = 1 needs u = 1 in [-0.1, 2]; v = 1 +- 0.5 stays inside: feasible, and the
    # run confirms it (no sample saturates).
    sc = _scenario()
    rep = smcde.feasibility(sc)
    assert rep.switching_fits and rep.feasible, rep.verdict
    assert smcde.compute_metrics(smcde.simulate(sc)).saturated_fraction == 0.0


def test_understated_disturbance_bound_is_not_feasible():
    sc = short("paper-motor-feasible", 20.0, plant__disturbance_bound=0.0,
               controller__eta=0.5, plant__u_max=0.45, plant__u_min=-0.45)
    rep = smcde.feasibility(sc, b_hat=23.0)
    assert rep.disturbance_bound_understated and not rep.feasible
    assert rep.verdict.startswith("INFEASIBLE")  # the actual d(t) cannot be tracked either
    assert "bound is too small" in rep.verdict


@pytest.mark.parametrize("b_hat", [-23.0, 1000.0], ids=["wrong-sign", "far-off"])
def test_bad_estimates_are_not_feasible(b_hat):
    rep = smcde.feasibility(smcde.load_scenario("paper-motor-feasible"), b_hat=b_hat)
    assert not rep.feasible and rep.verdict.startswith("NOT GUARANTEED")
    assert ("opposite sign" in rep.verdict) == (b_hat < 0)


def test_need_beyond_the_limit_with_the_actual_disturbance_is_infeasible():
    rep = smcde.feasibility(short("paper-motor", 20.0, plant__disturbance_bound=9.0),
                            b_hat=23.0)
    assert rep.authority_exceeds_disturbance  # 9.89 > 9 ...
    assert rep.verdict.startswith("INFEASIBLE")  # ... but the need still leaves the limit


def test_undefined_f_on_the_reference_is_reported_not_raised():
    rep = smcde.feasibility(_scenario(plant__f="sqrt(x1)", reference__y_d="sin(t)",
                                      simulation__t_final=5.0))
    assert rep.undefined_fraction > 0 and not rep.feasible
    assert "not finite" in rep.verdict
