"""Estimates that know their limits (issue 19 point 2).

The case of the issue: a noise-free closed-loop log of an open-loop unstable
(inverted) pendulum, x2' = 9.81 sin x1 - beta x2 + b u with beta = 0.1 and b = 2,
held on y_d = 0.3 sin 2t by the sliding-mode controller for 4 s (401 samples),
written by ``SimulationResult.to_csv``. Output error with a small DE budget stops
far from the minimum (measured: beta = 1.10 for G = 40, NP = 10, J = 0.23, while J
at the truth is 3e-16); it must then warn and exit 4. Multiple shooting must
recover the truth. The paper motor and a noisy liu-motor log must get no warning.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import tomli_w
from scipy.integrate import solve_ivp

import smcde
from smcde.cli.main import main
from smcde.errors import DataError, ScenarioError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.datafile import read_log
from smcde.estimation.instability import unstable_growth
from smcde.estimation.profile import profile_interval
from smcde.estimation.shooting import segment_starts
from smcde.model.plant import Plant

TRUE = {"beta": 0.1, "b": 2.0}
PENDULUM = {
    "name": "inverted-pendulum",
    "plant": {"order": 2, "f": "9.81*sin(x1) - beta*x2", "b": 2.0, "u_max": 20.0,
              "params": {"beta": 0.1}, "x0": [0.2, 0.0]},
    "reference": {"y_d": "0.3*sin(2*t)"},
    "controller": {"eta": 1.0, "switching": "tanh", "c": [5.0, 1.0]},
    "simulation": {"t_final": 4.0, "sample_time": 0.01},
    "estimation": {"parameters": {"beta": [0.0, 2.0], "b": [0.5, 5.0]},
                   "population": 10, "generations": 40},
}


def _scenario(**estimation):
    return smcde.scenario_from_dict({**PENDULUM, "estimation": {
        **PENDULUM["estimation"], **estimation}})


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("pendulum") / "trajectory.csv"
    smcde.simulate(_scenario()).to_csv(path)
    return path


@pytest.fixture(scope="module")
def shooting(log):
    """Multiple shooting with the small budget (G = 40, NP = 10, 10 intervals a segment)."""
    return smcde.estimate(_scenario(formulation="multiple-shooting"), data=log)


def _outside(result, name, rtol=1e-6):
    """True when the truth lies outside ci95 by more than rtol of the truth."""
    lo, hi = result.uncertainty[name]["ci95"]
    margin = rtol * abs(TRUE[name])
    return not lo - margin <= TRUE[name] <= hi + margin


def test_small_budget_output_error_warns_and_exits_4(log, tmp_path, capsys):
    sc = _scenario()
    result = smcde.estimate(sc, data=log)
    found = all(abs(result.x[k] - v) < 1e-3 * abs(v) for k, v in TRUE.items())
    assert found or (not result.determined and result.warnings)
    toml = tmp_path / "p.toml"
    toml.write_text(tomli_w.dumps(PENDULUM))
    status = main(["estimate", str(toml), "--data", str(log), "--out", str(tmp_path / "o")])
    saved = json.loads((tmp_path / "o" / "estimation.json").read_text())
    captured = capsys.readouterr()
    assert status == (0 if found else 4)
    assert saved["determined"] is found
    assert saved["warnings"] == [w.removeprefix("WARNING: ") for w in result.warnings]
    assert all(f"WARNING: {w}" in captured.err for w in saved["warnings"])
    if not found:
        assert "NOT DETERMINED" in captured.out
        # the instability that makes output error hard is measured and named
        assert any("open-loop unstable" in w and "multiple-shooting" in w
                   for w in saved["warnings"])
        assert saved["diagnostics"]["growth"] > 1e3
    # the optimiser's own best stays on record
    assert saved["diagnostics"]["optimizer_fun"] >= saved["fun"]


@pytest.mark.parametrize("generations", [5, 10, 20], ids=lambda g: f"G{g}")
@pytest.mark.parametrize("formulation", ["auto", "multiple-shooting"])
def test_an_interval_that_excludes_the_truth_comes_with_a_warning(log, generations,
                                                                  formulation):
    result = smcde.estimate(_scenario(generations=generations, formulation=formulation),
                            data=log)
    if any(_outside(result, k) for k in TRUE):
        assert result.warnings, (result.x, result.uncertainty)


def test_multiple_shooting_recovers_the_truth(shooting):
    result = shooting
    assert result.form == "multiple-shooting"
    for name, value in TRUE.items():  # the log keeps 12 significant digits
        assert result.x[name] == pytest.approx(value, rel=1e-6)
        assert not _outside(result, name)
    assert result.determined
    assert result.diagnostics["growth"] < 2.0  # over one 0.1 s segment: exp(3.1 * 0.1)
    if any(_outside(result, k) for k in TRUE):  # G = 40 of the parametrised test above
        assert result.warnings


def test_multiple_shooting_residuals_match_solve_ivp(log):
    # Independent: each segment integrated by scipy's DOP853 from the logged state
    # under the held input.
    sc = _scenario(formulation="multiple-shooting", segment_samples=25)
    data = read_log(log, order=2)
    crit = build_criterion(sc, data)
    theta = np.array([0.4, 2.3])
    got = crit.residual(theta[None, :])[0]
    expected = np.zeros_like(data.t)
    for first in segment_starts(len(data.t), 25):
        last = min(first + 25, len(data.t) - 1)
        x = data.states[first].copy()
        for i in range(first, last):
            sol = solve_ivp(lambda t, z, u=data.u[i]: [z[1], 9.81 * np.sin(z[0]) - 0.4 * z[1]
                                                       + 2.3 * u],
                            (data.t[i], data.t[i + 1]), x, method="DOP853", rtol=1e-12,
                            atol=1e-12)
            x = sol.y[:, -1]
            expected[i + 1] = data.y[i + 1] - x[0]
    assert got[0] == 0.0
    np.testing.assert_allclose(got, expected, atol=1e-8)


def test_the_paper_motor_gets_no_warning():
    result = smcde.estimate(smcde.load_scenario("paper-motor"))
    assert result.warnings == [] and result.determined
    assert result.uncertainty_method == "jacobian" and not result.diagnostics["replaced"]
    assert result.to_dict()["warnings"] == []


def test_a_noisy_stable_log_gets_no_warning(tmp_path):
    # liu-motor (x2' = -25 x2 + 133 u, d off), 1 s, noise 1e-3 on y: output error is well
    # posed there; every check must stay quiet and the interval hold the truth.
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 1.0, "plant.disturbance": "0",
        "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
        "estimation.population": 30, "estimation.generations": 100})
    path = tmp_path / "liu.csv"
    smcde.simulate(sc).to_csv(path)
    header = path.read_text().splitlines()[0]
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    table[:, header.split(",").index("y")] += 1e-3 * np.random.default_rng(0).standard_normal(
        len(table))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.12g")
    result = smcde.estimate(sc, data=path)
    assert result.warnings == [] and result.determined
    assert result.uncertainty["b"]["ci95"][0] < 133.0 < result.uncertainty["b"]["ci95"][1]


def test_the_profile_interval_of_a_parabola_is_exact():
    # J linear in b (equation error of the paper motor, noise): SSR(b) is a parabola,
    # so the profile crossing of SSR_min (1 + c) is b_hat +- sqrt(c SSR_min / |u|^2).
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.noise": 0.05})
    from smcde.estimation.identification import run_experiment

    crit = build_criterion(sc, run_experiment(sc))
    u = crit.regressors[:, 0]
    b_hat = float(u @ (crit.target - crit.offset) / (u @ u))
    ssr = float(np.sum(crit.residual(np.array([[b_hat]]))[0] ** 2))
    (lo, hi), opened, lower = profile_interval(crit, np.array([b_hat]), 0, 1.3 * ssr, 0.01)
    half = np.sqrt(0.3 * ssr / (u @ u))
    assert lo == pytest.approx(b_hat - half, rel=1e-9)
    assert hi == pytest.approx(b_hat + half, rel=1e-9)
    assert opened == (False, False) and lower is None


def test_unstable_growth_of_a_linear_plant_is_analytic():
    # x2' = 4 x1 - 0 x2: eigenvalues +-2, so an error grows by exp(2 T) over T.
    sc = smcde.scenario_from_dict({**PENDULUM, "plant": {
        **PENDULUM["plant"], "f": "4*x1 - beta*x2", "params": {"beta": 0.0}}})
    t = np.linspace(0.0, 3.0, 301)
    crit = type("C", (), {"names": ("beta",)})()
    growth, rate = unstable_growth(Plant.from_scenario(sc), crit, np.array([0.0]), t,
                                   np.zeros((301, 2)))
    assert rate == pytest.approx(2.0) and growth == pytest.approx(np.exp(6.0), rel=1e-12)
    starts = segment_starts(301, 50)
    growth, _ = unstable_growth(Plant.from_scenario(sc), crit, np.array([0.0]), t,
                                np.zeros((301, 2)), starts)
    assert growth == pytest.approx(np.exp(1.0), rel=1e-12)


def test_a_formulation_that_does_not_fit_the_data_is_refused(log, tmp_path):
    with pytest.raises(ScenarioError, match="estimation.formulation = 'equation-error' needs "
                                            "x_n'"):
        smcde.estimate(_scenario(formulation="equation-error"), data=log)
    with pytest.raises(ScenarioError, match="'multiple-shooting' needs a logged run"):
        smcde.estimate(_scenario(formulation="multiple-shooting"))
    short = tmp_path / "no_x2.csv"
    table = np.loadtxt(log, delimiter=",", skiprows=1)
    header = log.read_text().splitlines()[0].split(",")
    keep = [header.index(k) for k in ("t", "u", "y")]
    np.savetxt(short, table[:, keep], delimiter=",", header="t,u,y", comments="",
               fmt="%.12g")
    with pytest.raises(DataError, match="x_2 not logged; log every x_k or use output-error"):
        smcde.estimate(_scenario(formulation="multiple-shooting"), data=short)
    with pytest.raises(ScenarioError,
                       match="estimation.formulation: = 'shooting' is invalid: expected auto"):
        _scenario(formulation="shooting")
    with pytest.raises(ScenarioError, match="estimation.segment_samples"):
        _scenario(segment_samples=0)


def test_two_minima_that_fit_equally_are_not_determined():
    # x2' = -a^2 x2 + b u: a = 5 and a = -5 give the same data exactly.
    sc = smcde.load_scenario("liu-motor").with_values({
        "plant.f": "-a**2*x2", "plant.params": {"a": 5.0},
        "estimation.parameters": {"a": [-6.0, 6.0]},
        "estimation.population": 10, "estimation.generations": 20})
    result = smcde.estimate(sc)
    assert abs(result.x["a"]) == pytest.approx(5.0, rel=1e-9)
    assert not result.determined
    found = [m["x"]["a"] for m in result.diagnostics["minima"]]
    assert min(found) == pytest.approx(-5.0, rel=1e-6) and max(found) == pytest.approx(5.0,
                                                                                         rel=1e-6)
    assert any(w.startswith("WARNING: J has distinct minima") and "a = -5" in w and "a = 5" in w
               for w in result.warnings)


def test_a_parameter_the_noise_hides_is_not_determined():
    # c enters as 1e-5 c^2 x1: with noise 0.05 on x2' the profile of c stays inside the
    # 95 % threshold over the whole bounds [0.1, 1] (a is determined to 0.03 %).
    sc = smcde.load_scenario("liu-motor").with_values({
        "plant.f": "-a*x2 - c**2*1e-5*x1", "plant.params": {"a": 25.0, "c": 0.5},
        "estimation.noise": 0.05,
        "estimation.parameters": {"a": [1.0, 50.0], "c": [0.1, 1.0]},
        "estimation.population": 10, "estimation.generations": 20})
    result = smcde.estimate(sc)
    assert not result.determined
    assert result.x["a"] == pytest.approx(25.0, rel=1e-3)
    assert any(w.startswith("WARNING: c: J stays within the 95 % threshold") and
               "over its whole bounds [0.1, 1]" in w for w in result.warnings)
    assert not any(w.startswith("WARNING: a:") for w in result.warnings)
