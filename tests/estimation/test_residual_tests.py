"""Estimates that notice a wrong model (issue 30 point 2), and the residual tests.

Each wrong-model case of the issue is built here and fitted both ways: with the
wrong model (the estimate cannot be trusted: ``determined`` false, a warning that
names the reason, ``smcde estimate`` exits 4) and with the right one on the same
log (determined, no warning). Logs are short closed-loop runs written by
``SimulationResult.to_csv``.

The whiteness and input tests are checked against the formulas written out here
(Ljung-Box, Ljung 1999 Section 16.6) and on synthetic white and coloured series.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

import smcde
from smcde.cli.main import main
from smcde.estimation.residual_tests import LAGS, residual_tests

PENDULUM = {
    "name": "pendulum",
    "plant": {"order": 2, "f": "9.81*sin(x1) - beta*x2", "b": 2.0, "u_max": 20.0,
              "params": {"beta": 0.2}, "x0": [0.2, 0.0]},
    "reference": {"y_d": "0.3*sin(2*t)"},
    "controller": {"eta": 1.0, "switching": "tanh", "c": [5.0, 1.0]},
    "simulation": {"t_final": 2.0, "sample_time": 0.01},
    "estimation": {"parameters": {"beta": [0.0, 2.0], "b": [0.5, 5.0]},
                   "population": 10, "generations": 20},
}


def _pendulum(f=None, disturbance="0", **estimation):
    plant = {**PENDULUM["plant"], "disturbance": disturbance, **({"f": f} if f else {})}
    return smcde.scenario_from_dict({**PENDULUM, "plant": plant, "estimation": {
        **PENDULUM["estimation"], **estimation}})


def _log(scenario, path):
    smcde.simulate(scenario).to_csv(path)
    return path


def _cli(tmp_path, scenario, log, name):
    toml = tmp_path / f"{name}.toml"
    toml.write_text(scenario.to_toml())
    out = tmp_path / name
    status = main(["estimate", str(toml), "--data", str(log), "--out", str(out)])
    return status, json.loads((out / "estimation.json").read_text())


def _has(result, start):
    return any(w.startswith(f"WARNING: {start}") for w in result.warnings)


# --- the residual tests against formulas written here ---------------------------------

class _Crit:
    def __init__(self, form, measured):
        self.form, self.measured = form, measured


def test_ljung_box_and_the_cross_correlation_match_their_formulas():
    rng = np.random.default_rng(3)
    r, u = rng.standard_normal(300), rng.standard_normal(300)
    got = residual_tests(_Crit("equation-error", np.linspace(0, 1, 300)), r, u,
                         closed_loop=False)
    n, m = 300, LAGS
    rho = [sum(r[t + k] * r[t] for t in range(n - k)) / sum(r * r) for k in range(1, m + 1)]
    q = n * (n + 2) * sum(rho[k - 1] ** 2 / (n - k) for k in range(1, m + 1))
    assert got.ljung_box == pytest.approx(q, rel=1e-12)
    assert got.ljung_box_limit == pytest.approx(stats.chi2.ppf(0.99, m), rel=1e-12)
    cross = [sum(r[t + k] * u[t] for t in range(n - k)) / np.sqrt(sum(r * r) * sum(u * u))
             for k in range(0, m + 1)]  # the open-loop experiment: lag 0 included
    np.testing.assert_allclose(got.cross_correlation, cross, rtol=1e-12, atol=1e-15)
    assert got.cross_band == pytest.approx(stats.norm.ppf(1 - 0.01 / (2 * (m + 1)))
                                           / np.sqrt(n), rel=1e-12)
    assert got.band == pytest.approx(stats.norm.ppf(0.995) / np.sqrt(n), rel=1e-12)


def test_white_noise_passes_about_99_percent_of_the_time_and_coloured_noise_fails():
    crit = _Crit("equation-error", np.linspace(0, 1, 400))
    rng = np.random.default_rng(0)
    flagged = sum(not (t.white and t.independent) for t in (
        residual_tests(crit, rng.standard_normal(400), rng.standard_normal(400),
                       closed_loop=False) for _ in range(200)))
    assert flagged <= 8  # two tests at 1 % each: about 4 of 200 expected
    e = rng.standard_normal(400)
    ar = np.zeros(400)
    for i in range(1, 400):  # AR(1), coefficient 0.5: rho(1) = 0.5
        ar[i] = 0.5 * ar[i - 1] + e[i]
    assert not residual_tests(crit, ar, rng.standard_normal(400), closed_loop=False).white
    u = rng.standard_normal(400)
    follows = rng.standard_normal(400) + 0.5 * np.roll(u, 3)  # r_t = ... + 0.5 u_{t-3}
    tests = residual_tests(crit, follows, u, closed_loop=False)
    assert tests.white and not tests.independent
    assert "at lag 3" in tests.warnings()[0]


def test_a_residual_at_the_resolution_of_the_data_is_not_tested():
    crit = _Crit("output-error", np.linspace(0, 1, 400))
    tiny = 1e-12 * np.sin(np.arange(400) / 10.0)  # coloured, but rounding
    assert not residual_tests(crit, tiny, np.ones(400)).tested


# --- the wrong models, each both ways -------------------------------------------

@pytest.fixture(scope="module")
def disturbed_log(tmp_path_factory):
    """A closed-loop pendulum log with d(t) = 0.5 sin 3t acting on the plant."""
    path = tmp_path_factory.mktemp("disturbed") / "trajectory.csv"
    return _log(_pendulum(disturbance="0.5*sin(3*t)"), path)


def test_an_unmodelled_disturbance_is_noticed_and_a_known_one_is_not(disturbed_log, tmp_path):
    # Before: beta = 3e-6 with ci95 [-0.086, 0.086] for a true 0.2, r2 0.99999, silent,
    # exit 0. The model without d(t) leaves d's response in the residuals.
    wrong = _pendulum(disturbance="0.5*sin(3*t)", formulation="multiple-shooting")
    status, saved = _cli(tmp_path, wrong, disturbed_log, "wrong")
    lo, hi = saved["uncertainty"]["beta"]["ci95"]
    assert not lo <= 0.2 <= hi  # the interval misses the truth ...
    assert status == 4 and saved["determined"] is False  # ... and the result says so
    assert any(w.startswith("the residuals are not white") for w in saved["warnings"])
    assert saved["diagnostics"]["residuals"]["ljung_box"] > \
        saved["diagnostics"]["residuals"]["ljung_box_limit"]
    right = wrong.with_values({"estimation.known_disturbance": True})
    status, saved = _cli(tmp_path, right, disturbed_log, "right")
    assert status == 0 and saved["determined"] is True and saved["warnings"] == []
    assert saved["x"]["beta"] == pytest.approx(0.2, rel=1e-6)


def test_linear_drag_fitted_to_quadratic_drag_is_noticed(tmp_path):
    # Before: beta = 0.09999 with ci95 [0.0977, 0.1023], r2 = 1.0, silent, exit 0.
    quadratic = "9.81*sin(x1) - beta*x2*abs(x2)"
    log = _log(_pendulum(f=quadratic), tmp_path / "drag.csv")
    wrong = smcde.estimate(_pendulum(formulation="multiple-shooting"), data=log)
    assert not wrong.determined and _has(wrong, "the residuals are not white")
    right = smcde.estimate(_pendulum(f=quadratic, formulation="multiple-shooting"), data=log)
    assert right.determined and right.warnings == []
    assert right.x["beta"] == pytest.approx(0.2, rel=1e-6)


@pytest.fixture(scope="module")
def unstable_log(tmp_path_factory):
    """4 s of the inverted pendulum held up by the controller (output error grows by
    3.6e4 along it: J has narrow valleys)."""
    path = tmp_path_factory.mktemp("unstable") / "trajectory.csv"
    return _log(_pendulum().with_values({"simulation.t_final": 4.0}), path)


def test_output_error_of_an_unstable_closed_loop_log_is_not_trusted(unstable_log):
    # Measured (G = 20, NP = 10): output error stops far from beta = 0.2 (the issue:
    # 0.96 with "DE stopped" and "open-loop unstable" warnings, still determined, exit
    # 0); the residuals of that wrong fit are far from white.
    result = smcde.estimate(_pendulum(), data=unstable_log)
    assert abs(result.x["beta"] - 0.2) > 0.1
    assert not result.determined
    assert _has(result, "the residuals are not white")


def test_multiple_shooting_of_the_same_log_has_no_false_dE_stopped_warning(unstable_log):
    # Before: the right estimate (beta = 0.2 to 1e-14) carried "WARNING: DE ... stopped
    # at J = 1.3e-11 ..., outside the 95 % region of the minimum": the local refinement
    # that found the minimum is the estimate, so that is a note, not a warning.
    result = smcde.estimate(_pendulum(formulation="multiple-shooting"), data=unstable_log)
    assert result.x["beta"] == pytest.approx(0.2, rel=1e-6)
    assert result.determined and result.warnings == []
    if result.diagnostics["replaced"]:
        assert "; note: DE (20 generations" in result.message


MAGLEV = {
    "name": "maglev",
    "plant": {"order": 2, "f": "a*x1", "b": 10.0, "u_max": 50.0, "params": {"a": 400.0},
              "x0": [0.01, 0.0]},
    "reference": {"y_d": "0.01*sin(2*t)"},
    "controller": {"eta": 1.0, "switching": "tanh", "c": [30.0, 1.0]},
    "simulation": {"t_final": 0.6, "sample_time": 0.002},
    "estimation": {"parameters": {"a": [100.0, 1000.0], "b": [1.0, 50.0]},
                   "population": 10, "generations": 15},
}


def test_a_diverging_output_error_fit_of_an_unstable_maglev_is_not_determined(tmp_path):
    # A linearised maglev, x2' = a x1 + b u with a = 400 (eigenvalue 20 1/s): output
    # error integrates the model open loop over the whole log. Before: the maglev
    # reported r2 = -2.7e87 "determined", exit 0; this one a = 539 for 400, exit 0.
    sc = smcde.scenario_from_dict(MAGLEV)
    log = _log(sc, tmp_path / "maglev.csv")
    status, saved = _cli(tmp_path, sc, log, "oe")
    assert status == 4 and saved["determined"] is False
    if saved["fit"]["r2"] < 0:
        assert any(w.startswith("r2 = ") and "< 0" in w for w in saved["warnings"])
    right = smcde.estimate(sc.with_values({"estimation.formulation": "multiple-shooting"}),
                           data=log)
    assert right.determined and right.warnings == []
    assert right.x["a"] == pytest.approx(400.0, rel=1e-6)


def test_r2_below_zero_is_never_determined():
    # y = 23 u fitted with b in [1, 5]: the model is farther from y than its mean.
    sc = smcde.load_scenario("paper-motor").with_values(
        {"estimation.parameters": {"b": [-5.0, -1.0]}, "estimation.samples": 60})
    result = smcde.estimate(sc)
    assert result.fit["r2"] < 0 and not result.determined
    assert _has(result, f"r2 = {result.fit['r2']:.4g} < 0: the model's output is farther")


def test_the_quick_start_estimate_of_its_own_trajectory_exits_4(tmp_path):
    # README quick start: simulate paper-motor-feasible, then estimate from the
    # trajectory it writes. Its d(t) = 10 sin t is not in the model, so output error
    # drives b to its bound 1 (truth 23) with r2 < 0. Before: exit 0.
    sc = smcde.load_scenario("paper-motor-feasible").with_values({
        "simulation.t_final": 1.0, "estimation.population": 10,
        "estimation.generations": 10})
    log = _log(sc, tmp_path / "trajectory.csv")
    status, saved = _cli(tmp_path, sc, log, "quick")
    assert status == 4 and saved["determined"] is False
    assert saved["at_bound"] == ["b"] or saved["fit"]["r2"] < 0
    known = sc.with_values({"estimation.known_disturbance": True})
    status, saved = _cli(tmp_path, known, log, "known")
    assert status == 0 and saved["warnings"] == []
    assert saved["x"]["b"] == pytest.approx(23.0, rel=1e-6)


def test_a_residual_at_the_noise_level_gets_no_r2_warning():
    # Noise std 20 on Y = 23 u (|u| <= 0.4): r2 ~ 0.1, yet the residual is the noise the
    # scenario declares. Before: "WARNING: r2 = ... < 0.9 ... not to be trusted".
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.noise": 20.0})
    result = smcde.estimate(sc)
    assert result.fit["r2"] < 0.9
    assert result.determined and result.warnings == []
    assert "at the noise level" in result.message
    lo, hi = result.uncertainty["b"]["ci95"]
    assert lo < 23.0 < hi
    # the same noise with the plant's d(t) = 10 sin t in the data, not in the model:
    # the residual is no longer the noise, and the estimate says so
    disturbed = smcde.estimate(sc.with_values({"estimation.disturbance": True}))
    assert not disturbed.determined and disturbed.warnings


def test_a_badly_conditioned_log_is_not_determined():
    # x2' = -(a + c^3) x2: a and c move y_hat along the same direction (the Jacobian's
    # columns are proportional), so no interval can be computed.
    sc = smcde.load_scenario("liu-motor").with_values({
        "plant.f": "-(a + c**3)*x2", "plant.params": {"a": 20.0, "c": 5.0},
        "estimation.parameters": {"a": [1.0, 50.0], "c": [1.0, 50.0]},
        "estimation.population": 10, "estimation.generations": 10})
    result = smcde.estimate(sc)
    assert result.diagnostics["condition_number"] > 6.7e7 and not result.determined
    assert _has(result, "the data condition the parameters badly")
    well = smcde.estimate(sc.with_values({"plant.f": "-a*x2 - c*x1",
                                          "plant.params": {"a": 25.0, "c": 5.0}}))
    assert well.diagnostics["condition_number"] < 1e4 and well.determined
