"""The feasibility report: the necessary condition, the law's sufficient conditions."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.analysis.feasibility_bounds import quasi_sliding_band, surface_filter

from ..conftest import short
from ..reference_controller import ReferenceController

#: the paper motors' b_hat set by hand (they estimate it otherwise)
B_HAT_23 = {"controller.b_hat": 23.0}

#: Fields of the report before the sufficient conditions were added (metrics.json keys,
#: a promised interface: they must stay).
OLD_FIELDS = {
    "disturbance_bound", "disturbance_bound_source", "max_abs_disturbance",
    "disturbance_bound_understated", "authority", "authority_exceeds_disturbance",
    "peak_required_u", "required_exceeds_limit_fraction", "peak_required_u_actual",
    "actual_exceeds_limit_fraction", "undefined_fraction", "eta_covers_disturbance",
    "sign_matches", "eta_covers_mismatch", "switching_demand", "peak_nominal_control",
    "switching_fits", "feasible", "verdict"}
#: One field per condition the verdict rests on.
CONDITIONS = {"required_exceeds_limit_fraction", "actual_exceeds_limit_fraction",
              "undefined_fraction", "disturbance_bound_understated", "sign_matches",
              "eta_covers_uncertainty", "switching_fits", "saturation_recovery_guaranteed",
              "reaching_fits", "sample_time_fits", "classification"}


def _scenario(**values):
    data = {"plant": {"order": 2, "b": 1.0, "u_max": 2.0, "u_min": -0.1, "disturbance": "0"},
            "reference": {"y_d": "t**2/2"}, "controller": {"eta": 0.5},
            "simulation": {"t_final": 2.0}}
    for dotted, value in values.items():
        section, key = dotted.split("__")
        data[section][key] = value
    return smcde.scenario_from_dict(data)


def _second_half(result):
    return result.t >= result.t[-1] / 2


# --------------------------------------------------------------------------- old tests

def test_paper_numbers_are_declared_infeasible():
    rep = smcde.feasibility(smcde.load_scenario("paper-motor").with_values(B_HAT_23))
    assert rep.authority == pytest.approx(23 * 0.43)  # 9.89 < D = 10 (informational)
    assert not rep.authority_exceeds_disturbance and not rep.feasible
    assert rep.classification == "INFEASIBLE" and rep.verdict.startswith("INFEASIBLE")
    assert "9.89 <= D = 10" in rep.verdict and "no controller can" in rep.verdict
    # analytic: y_d = sin t, f = 0: u_req = (-sin t -+ 10) / 23, peak (1 + 10) / 23.
    assert rep.peak_required_u == pytest.approx(11 / 23, rel=1e-6)
    assert rep.required_u_max == pytest.approx(11 / 23, rel=1e-6)
    assert rep.required_u_min == pytest.approx(-11 / 23, rel=1e-6)
    assert rep.required_exceeds_limit_fraction == 1.0  # 10/23 = 0.435 > 0.43 always
    # per side: (10 - sin t)/23 > 0.43 where sin t < 0.11, about half of the samples
    assert 0.45 < rep.required_above_u_max_fraction < 0.6
    assert rep.switching_demand == pytest.approx(10.5 / 23)
    assert not rep.switching_fits


def test_feasible_variant_saturates_while_sliding():
    # Was FEASIBLE under the old rule (feed-forward + eta/b_hat = (1 + 10.5)/23 = 0.5 <=
    # 0.5). The full law on the sampled band adds the -c_1 e' term: 2 c_1 (eta + D) Ts
    # / b_hat = 0.0178, so the law asks for 0.518 and saturates while sliding; the run
    # confirms it (|v| up to about 0.507 and saturated samples in the second half).
    sc = smcde.load_scenario("paper-motor-feasible")
    rep = smcde.feasibility(sc.with_values(B_HAT_23))
    assert rep.authority == pytest.approx(11.5)
    assert rep.classification == "NOT GUARANTEED" and not rep.switching_fits
    assert rep.band_control_terms == pytest.approx(2 * 10 * 0.0205 / 23, rel=1e-3)
    assert rep.manifold_control_max == pytest.approx((1 + 10.5 + 0.41) / 23, rel=1e-3)
    assert "saturates even while sliding" in rep.verdict
    r = smcde.simulate(sc.with_values({"controller.b_hat": 23.0}))
    half = _second_half(r)
    assert 0.5 < np.max(np.abs(r.v[half])) <= rep.manifold_control_max
    assert np.mean(r.delta_u[half] != 0.0) > 0.05


def test_actual_disturbance_need_is_analytic():
    # y_d = sin t, d = 10 sin t: u = (-sin t - 10 sin t) / 23 -> peak 11/23, and it
    # exceeds 0.43 where |sin t| > 0.43 * 23 / 11.
    rep = smcde.feasibility(short("paper-motor", 20.0).with_values(B_HAT_23))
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
    assert rep.feasible, rep.verdict


def test_eta_below_d_is_reported():
    rep = smcde.feasibility(short("paper-motor-feasible", 2.0, controller__eta=5.0,
                                  controller__b_hat=23.0))
    assert not rep.eta_covers_disturbance and not rep.eta_covers_uncertainty
    assert not rep.feasible and rep.classification == "NOT GUARANTEED"
    assert "eta = 5 < D + max|f - f_hat| + |b - b_hat| max|u| = 10 + 0 + 0 = 10" in rep.verdict
    assert math.isinf(rep.quasi_sliding_band) and "no bounded sliding band" in rep.verdict


def test_asymmetric_limits_are_checked_side_by_side():
    # y_d'' = 1 needs u = 1 in [-0.1, 2]; v = 1 +- (0.5 + band terms) stays inside:
    # feasible, and the run confirms it (no sample saturates).
    sc = _scenario()
    rep = smcde.feasibility(sc)
    assert rep.switching_fits and rep.feasible, rep.verdict
    assert smcde.compute_metrics(smcde.simulate(sc)).saturated_fraction == 0.0


def test_understated_disturbance_bound_is_not_feasible():
    sc = short("paper-motor-feasible", 20.0, plant__disturbance_bound=0.0,
               controller__eta=0.5, plant__u_max=0.45, plant__u_min=-0.45)
    rep = smcde.feasibility(sc.with_values(B_HAT_23))
    assert rep.disturbance_bound_understated and not rep.feasible
    assert rep.verdict.startswith("INFEASIBLE")  # the actual d(t) cannot be tracked either
    assert "own d(t)" in rep.headline and "bound is too small" in rep.verdict


@pytest.mark.parametrize("b_hat", [-23.0, 1000.0], ids=["wrong-sign", "far-off"])
def test_bad_estimates_are_not_feasible(b_hat):
    rep = smcde.feasibility(smcde.load_scenario("paper-motor-feasible").with_values(
        {"controller.b_hat": b_hat}))
    assert not rep.feasible and rep.verdict.startswith("NOT GUARANTEED")
    assert ("opposite sign" in rep.verdict) == (b_hat < 0)
    assert rep.b_mismatch_term == pytest.approx(abs(23.0 - b_hat) * 0.5)


def test_need_beyond_the_limit_with_the_actual_disturbance_is_infeasible():
    rep = smcde.feasibility(short("paper-motor", 20.0, plant__disturbance_bound=9.0,
                                  controller__b_hat=23.0))
    assert rep.authority_exceeds_disturbance  # 9.89 > 9 ...
    assert rep.verdict.startswith("INFEASIBLE")  # ... but the need still leaves the limit


def test_undefined_f_on_the_reference_is_reported_not_raised():
    rep = smcde.feasibility(_scenario(plant__f="sqrt(x1)", reference__y_d="sin(t)",
                                      simulation__t_final=5.0))
    assert rep.undefined_fraction > 0 and not rep.feasible
    assert "not finite" in rep.verdict


# ------------------------------------------- the issue's wrong verdicts, (a) to (f)

CASES = {
    # (a) asymmetric limits with feed-forward: |b| min(u_max, -u_min) = 2.3 < D = 5, yet
    # exact tracking needs u in [(10 - 0.1 - 5)/23, (10 + 0.1 + 5)/23] = [0.213, 0.657]
    "a-asymmetric-feedforward": ({
        "plant": {"order": 2, "f": "-10", "b": 23.0, "u_min": -0.1, "u_max": 0.7,
                  "disturbance": "5*sin(t)", "disturbance_bound": 5.0, "x0": [0.0, 0.1]},
        "reference": {"y_d": "0.1*sin(t)"}, "controller": {"eta": 5.5},
        "simulation": {"t_final": 10.0}}, "FEASIBLE"),
    # (b) f_hat with gl = 8 for the true 9.81: |f - f_hat| = 1.81 sin(0.8) = 1.298 > eta
    "b-wrong-f-hat": ({
        "plant": {"order": 2, "f": "-gl*sin(x1)", "params": {"gl": 9.81}, "b": 1.0,
                  "u_max": 10.0, "x0": [0.0, 0.8]},
        "reference": {"y_d": "0.8*sin(t)"}, "controller": {"eta": 1.0, "params": {"gl": 8.0}},
        "simulation": {"t_final": 10.0}}, "NOT GUARANTEED"),
    # (c) paper-motor-feasible with sample_time = 1.0 (a typo for 1 ms)
    "c-sample-time": ("paper-motor-feasible", "NOT GUARANTEED"),
    # (d) s(0) = c_1 e(0) = 10 x (-6) = -60 and eta - D = 1: about 60 s to reach, 10 s run
    "d-slow-reaching": ({
        "plant": {"order": 2, "b": 1.0, "u_max": 50.0, "disturbance": "sin(t)",
                  "x0": [-6.0, 0.0]},
        "reference": {"y_d": "0"}, "controller": {"eta": 2.0},
        "simulation": {"t_final": 10.0}}, "NOT GUARANTEED"),
    # (e) triple integrator: on the manifold v = -cos t +- 0.3 fits [-1.5, 1.5], but the
    # full law at t = 0 asks for (-c_1 e' + y_d''' - eta sgn s - k s) = 4 - 1 + 0.3 + 4
    "e-full-law": ({
        "plant": {"order": 3, "b": 1.0, "u_max": 1.5, "disturbance": "0.2*sin(t)"},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.3, "k": 1.0,
                                                        "c": [4.0, 4.0, 1.0]},
        "simulation": {"t_final": 10.0}}, "NOT GUARANTEED"),
    # (f) integrator chains f = -x5 of order 5 and 6, default gains, compensator on
    "f-chain-5": ({
        "plant": {"order": 5, "f": "-x5", "b": 1.0, "u_max": 3.0, "disturbance": "0.5*sin(t)"},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 1.0},
        "simulation": {"t_final": 5.0}}, "NOT GUARANTEED"),
    "f-chain-6": ({
        "plant": {"order": 6, "f": "-x5", "b": 1.0, "u_max": 3.0, "disturbance": "0.5*sin(t)"},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 1.0},
        "simulation": {"t_final": 5.0}}, "NOT GUARANTEED"),
}


def _case(name):
    data, expected = CASES[name]
    if isinstance(data, str):
        return smcde.load_scenario(data).with_values(
            {"controller.b_hat": 23.0, "simulation.sample_time": 1.0}), expected
    return smcde.scenario_from_dict(data), expected


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def case(request):
    sc, expected = _case(request.param)
    return request.param, sc, expected, smcde.feasibility(sc), smcde.simulate(sc)


def test_issue_cases_get_the_right_verdict(case):
    name, _, expected, rep, _ = case
    assert rep.classification == expected, rep.verdict
    assert rep.verdict.startswith(expected + ":") and rep.feasible == (expected == "FEASIBLE")
    assert rep.required_exceeds_limit_fraction == 0.0  # none of them is INFEASIBLE
    failing = [key for key in ("sign_matches", "eta_covers_uncertainty", "switching_fits",
                               "saturation_recovery_guaranteed", "reaching_fits",
                               "sample_time_fits") if not getattr(rep, key)]
    assert (expected == "FEASIBLE") == (not failing)
    assert rep.headline.startswith(expected)


def test_issue_cases_runs_agree_with_the_verdicts(case):
    name, sc, _, rep, r = case
    m = smcde.compute_metrics(r)
    if name.startswith("a"):
        assert rep.required_u_min == pytest.approx(4.9 / 23, rel=1e-4)
        assert rep.required_u_max == pytest.approx(15.1 / 23, rel=1e-4)
        assert not rep.authority_exceeds_disturbance  # 2.3 <= 5: informational only
        assert m.settled and m.max_abs_tracking_error < 0.1 * m.mu  # measured about 5e-4
        assert m.max_abs_tracking_error <= rep.band_error_bound
    elif name.startswith("b"):
        assert rep.f_mismatch == pytest.approx(1.81 * math.sin(0.8), rel=1e-4)
        assert not rep.eta_covers_uncertainty and "1.298" in rep.verdict
        assert not m.settled and m.max_abs_tracking_error_second_half > m.mu
    elif name.startswith("c"):
        assert rep.quasi_sliding_band == pytest.approx((10.5 + 10) * 1.0)
        assert rep.band_error_bound == pytest.approx(2.05, rel=1e-3)
        assert not rep.sample_time_fits and "Ts = 1 s" in rep.verdict
        assert m.max_abs_tracking_error > 100 * m.mu
    elif name.startswith("d"):
        assert rep.initial_sliding_variable == pytest.approx(-60.0)
        # (|s(0)| - 0.05) / (eta - D): the reaching level is mu / (2 ||1/c||_1) = 0.05
        assert rep.reaching_time == pytest.approx(59.95, rel=1e-3)
        assert not rep.reaching_fits and rep.predicted_time_to_accuracy is None
        assert not m.settled and m.max_abs_tracking_error_second_half > 1.0
    elif name.startswith("e"):
        assert rep.switching_fits  # the old check alone would pass
        assert rep.initial_control == pytest.approx(7.3)
        assert rep.transient_saturates and not rep.saturation_recovery_guaranteed
        assert "no global stability guarantee" in rep.verdict
        assert m.max_abs_tracking_error_second_half > 1.0  # the compensated loop runs away
    else:
        assert rep.transient_saturates and not rep.saturation_recovery_guaranteed
        assert not rep.reaching_fits
        assert "chain of" in rep.verdict and "no global stability guarantee" in rep.verdict
        assert m.max_abs_tracking_error_second_half > 1.0 and m.max_abs_lambda_1 > 1.0


def test_without_the_compensator_the_triple_integrator_tracks_but_is_not_guaranteed():
    # case (e) with compensation = "none": the same saturation at t = 0 now enters s', so the
    # verdict stays NOT GUARANTEED; this run happens to track.
    sc, _ = _case("e-full-law")
    sc = sc.with_values({"controller.compensation": "none"})
    rep = smcde.feasibility(sc)
    assert rep.classification == "NOT GUARANTEED" and "without the compensator" in rep.verdict
    m = smcde.compute_metrics(smcde.simulate(sc))
    assert m.max_abs_tracking_error_second_half < m.mu  # the compensated run: > 1


# ------------------------------------------------------------ built-ins and bounds

@pytest.mark.parametrize(("name", "expected"),
                         [("paper-motor", "INFEASIBLE"),
                          ("paper-motor-feasible", "NOT GUARANTEED"),
                          ("liu-motor", "FEASIBLE"), ("third-order", "NOT GUARANTEED")],
                         ids=["paper-motor", "paper-motor-feasible", "liu-motor", "third-order"])
def test_builtin_verdicts(name, expected):
    sc = smcde.load_scenario(name)
    rep = smcde.feasibility(sc.with_values(B_HAT_23) if name.startswith("paper") else sc)
    assert rep.classification == expected, rep.verdict
    assert OLD_FIELDS | CONDITIONS <= set(rep.to_dict())
    if name == "third-order":  # v(0) = 6.9 saturates and n = 3 with the compensator
        assert rep.initial_control == pytest.approx(6.9, abs=1e-3)
        assert not rep.saturation_recovery_guaranteed


def test_initial_control_is_the_law_the_loop_runs():
    for sc in (smcde.load_scenario("third-order"), _case("e-full-law")[0]):
        problem = smcde.resolve(sc)
        rep = smcde.feasibility(problem)
        first = ReferenceController(problem).step(0, problem.plant.x0)
        assert rep.initial_sliding_variable == pytest.approx(first["s"], rel=1e-12)
        assert rep.initial_control == pytest.approx(first["v"], rel=1e-12)


def test_surface_filter_gains_are_analytic():
    # e' + c_1 e = s: ||1/(p + c_1)||_1 = 1/c_1, ||p/(p + c_1)||_1 = 1 + 1 = 2
    np.testing.assert_allclose(surface_filter([10.0, 1.0]).l1, [0.1, 2.0, 20.0], rtol=1e-4)
    # real (repeated) roots: h >= 0, so the L1 gain of 1/c(p) is the DC gain 1/c_1
    for c in ([25.0, 10.0, 1.0], [1e4, 4e3, 600.0, 40.0, 1.0]):
        assert surface_filter(c).l1[0] == pytest.approx(1 / c[0], rel=1e-3)


@pytest.mark.parametrize(("kind", "expected"),
                         [("sign", (10.5 + 10.0) * 1e-3), ("sat", 10.0 / (10.5 / 0.5)),
                          ("tanh", 0.5 * math.atanh(10.0 / 10.5))],
                         ids=["sign", "sat", "tanh"])
def test_quasi_sliding_band_is_analytic(kind, expected):
    # sign: (eta + Delta) Ts; sat: Delta phi / eta; tanh: phi atanh(Delta / eta)
    assert quasi_sliding_band(kind, 10.5, 0.0, 0.5, 10.0, 1e-3) == pytest.approx(expected)


@pytest.mark.parametrize(("name", "sample_time"),
                         [("liu-motor", 1e-3), ("liu-motor", 1e-2), ("third-order", 1e-3)],
                         ids=["liu-1ms", "liu-10ms", "third-order-tanh"])
def test_band_bound_against_a_measured_run(name, sample_time):
    # The derived band (module feasibility_bounds) against the second half of a run:
    # measured |s| and |y - y_d| within a factor of a few below the bound (same order of
    # magnitude), and the measured v inside the predicted range on the band.
    sc = short(name, 10.0, simulation__sample_time=sample_time)
    rep = smcde.feasibility(sc)
    r = smcde.simulate(sc)
    half = _second_half(r)
    s_ratio = np.max(np.abs(r.s[half])) / rep.quasi_sliding_band
    e_ratio = np.max(np.abs(r.tracking_error[half])) / rep.band_error_bound
    assert 0.5 < s_ratio < 1.1 and 0.2 < e_ratio < 1.1, (s_ratio, e_ratio)
    assert rep.manifold_control_min <= np.min(r.v[half])
    assert np.max(r.v[half]) <= rep.manifold_control_max


def test_a_saturating_transient_names_the_limit_it_leaves():
    import smcde

    base = {"plant": {"order": 2, "b": 1.0, "u_max": 5.0, "u_min": -2.0},
            "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.5, "switching": "tanh"}, "simulation": {"t_final": 10.0}}
    up = smcde.feasibility(smcde.scenario_from_dict(
        {**base, "plant": {**base["plant"], "x0": [2.0, 0.0]}}))
    assert up.transient_saturation_side == "u_max" and "above u_max = 5 from t" in up.verdict
    down = smcde.feasibility(smcde.scenario_from_dict(
        {**base, "plant": {**base["plant"], "x0": [-2.0, 3.0]}}))
    assert down.transient_saturation_side == "u_min" and "below u_min = -2 from t" in down.verdict


def test_a_stated_bound_far_above_the_actual_d_is_named_as_what_fails():
    # Issue 19 (d): D = 10 but d = 0.5 sin t. Against every |d| <= 10 the need (1 + 10) / 23
    # = 0.478 leaves u_max = 0.43: INFEASIBLE, and rightly so for that D, but the verdict
    # must say that D is what fails. Analytic: the limits allow D <= 23 x 0.43 - 1 = 8.89.
    sc = smcde.load_scenario("paper-motor").with_values(
        {**B_HAT_23, "plant.disturbance": "0.5*sin(t)", "controller.eta": 1.0})
    rep = smcde.feasibility(sc)
    assert rep.classification == "INFEASIBLE" and rep.actual_exceeds_limit_fraction == 0
    assert rep.max_abs_disturbance == pytest.approx(0.5, rel=1e-6)
    assert rep.disturbance_bound_limit == pytest.approx(23 * 0.43 - 1, rel=1e-6)
    assert rep.required_u_actual_max == pytest.approx(1.5 / 23, rel=1e-4)
    assert "It is the stated D that fails" in rep.verdict and "peaks at 0.5" in rep.verdict
    m = smcde.compute_metrics(smcde.simulate(sc))
    assert m.max_abs_tracking_error_second_half < m.mu  # the loop does track
    # with D at the limit the need fits
    ok = smcde.feasibility(sc.with_values({"plant.disturbance_bound": 8.8}))
    assert ok.classification != "INFEASIBLE"


@pytest.mark.parametrize("name", ["paper-motor", "paper-motor-feasible", "liu-motor",
                                  "third-order"])
def test_verdict_is_one_short_sentence_per_condition(name):
    sc = smcde.load_scenario(name)
    rep = smcde.feasibility(sc.with_values(B_HAT_23) if name.startswith("paper") else sc)
    sentences = [s for s in rep.verdict.split(". ") if s]
    assert len(rep.verdict) < 1500, len(rep.verdict)
    assert max(len(s) for s in sentences) < 300
    assert "NOT GUARANTEED: NOT GUARANTEED" not in rep.verdict
