"""The criterion J of Eq. 10: zero at the truth on clean data, least squares, ill-posed data."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smcde
from smcde.errors import DataError, ScenarioError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.identification import (
    EquationErrorData,
    Integrator,
    OutputErrorData,
    run_experiment,
)
from smcde.model.plant import Plant


def _scenario(f="-a*x2", params=None, bounds=None, noise=0.0):
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": f, "b": 5.0, "u_max": 1.0, "x0": [0.1, -0.2],
                  "params": {"a": 2.0} if params is None else params},
        "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 0.5},
        "estimation": {"samples": 80, "sample_time": 0.02, "noise": noise,
                       "parameters": bounds or {"b": [1.0, 10.0], "a": [0.1, 10.0]}}})


#: (scenario, true theta in the order of estimation.parameters, linear in theta?)
CLEAN = {
    "paper-motor-b": (lambda: smcde.load_scenario("paper-motor"), [23.0], True),
    "linear-b-a": (lambda: _scenario(), [5.0, 2.0], True),
    "linear-a-only": (lambda: _scenario(bounds={"a": [0.1, 10.0]}), [2.0], True),
    "nonlinear-b-a-w": (lambda: _scenario(
        f="-a*x2 - sin(w*x1)", params={"a": 2.0, "w": 3.0},
        bounds={"b": [1.0, 10.0], "a": [0.1, 10.0], "w": [0.5, 5.0]}), [5.0, 2.0, 3.0], False),
}


@pytest.mark.parametrize("case", list(CLEAN), ids=list(CLEAN))
def test_equation_error_j_is_zero_at_the_truth_and_positive_elsewhere(case):
    make, truth, linear = CLEAN[case]
    sc = make()
    crit = build_criterion(sc, run_experiment(sc))
    assert crit.form == "equation-error" and crit.linear == linear
    truth = np.array(truth)
    # J = 1/2 sum (x_n' - f - b u)^2 of rounding-level residuals (|x_n'| ~ 1)
    assert crit.evaluate(truth[None, :])[0] <= 1e-25
    rng = np.random.default_rng(0)
    others = truth * (1 + rng.choice([-1, 1], size=(20, len(truth))) * rng.uniform(
        1e-3, 0.3, size=(20, len(truth))))
    assert np.all(crit.evaluate(others) > 1e-9)


def test_paper_motor_j_is_exactly_zero_at_b_23():
    sc = smcde.load_scenario("paper-motor")
    crit = build_criterion(sc, run_experiment(sc))
    assert crit.evaluate(np.array([[23.0]]))[0] == 0.0


def test_j_is_half_the_sum_of_squared_residuals():
    sc = _scenario(noise=0.01)
    data = run_experiment(sc)
    crit = build_criterion(sc, data)
    theta = np.array([[4.0, 2.5], [6.0, 1.0]])
    for row in theta:  # y_hat = f(x; a) + b u = -a x2 + b u
        residual = data.target - (-row[1] * data.x[:, 1] + row[0] * data.u)
        assert crit.evaluate(row[None, :])[0] == pytest.approx(0.5 * np.sum(residual**2),
                                                               rel=1e-12, abs=0)


def test_linear_regressors_give_the_least_squares_minimiser():
    sc = _scenario(noise=0.05)  # noisy: the minimiser is not the truth
    data = run_experiment(sc)
    crit = build_criterion(sc, data)
    assert crit.names == ("b", "a") and crit.linear
    # y_hat = offset + R theta with R = [u, -x2] (d y_hat / d b, d y_hat / d a)
    np.testing.assert_array_equal(crit.regressors[:, 0], data.u)
    np.testing.assert_allclose(crit.regressors[:, 1], -data.x[:, 1], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(crit.offset, np.zeros(80))
    theta, *_ = np.linalg.lstsq(crit.regressors, crit.target - crit.offset, rcond=None)
    assert np.max(np.abs(theta - [5.0, 2.0])) > 1e-4
    # the normal equations hold, and J grows in every direction from theta
    residual = crit.target - crit.offset - crit.regressors @ theta
    np.testing.assert_allclose(crit.regressors.T @ residual, 0.0, rtol=0, atol=1e-10)
    best = crit.evaluate(theta[None, :])[0]
    steps = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, 1]]) * 1e-3
    assert np.all(crit.evaluate(theta + steps) > best)


def _output_error_data(sc, noise=0.0):
    plant = Plant.from_scenario(sc)
    t = np.arange(101) * 0.02
    u = 0.8 * np.sin(3 * t) + 0.2 * np.sign(np.sin(11 * t))
    # the model of J is integrated the same way (simulation.substeps): J(truth) = 0 exactly
    x = Integrator(plant).run({}, np.array([plant.b]), t, u, plant.x0,
                              substeps=sc.simulation.substeps)[0]
    y = x[:, 0] + noise * np.random.default_rng(4).standard_normal(len(t))
    return OutputErrorData(t=t, u=u, y=y, x0=plant.x0, assumed_zero=(), description="sim")


def test_output_error_j_is_minimal_at_the_truth():
    sc = _scenario(bounds={"b": [1.0, 10.0]})
    crit = build_criterion(sc, _output_error_data(sc))
    assert crit.form == "output-error" and not crit.linear
    grid = np.linspace(4.0, 6.0, 41)  # contains b = 5 exactly
    j = crit.evaluate(grid[:, None])
    assert j[20] == 0.0 and grid[20] == 5.0
    assert np.all(np.diff(j[:21]) < 0) and np.all(np.diff(j[20:]) > 0)


def test_output_error_j_is_minimal_near_the_truth_on_noisy_data():
    sc = _scenario()
    crit = build_criterion(sc, _output_error_data(sc, noise=1e-3))
    b, a = np.meshgrid(np.linspace(4.5, 5.5, 21), np.linspace(1.5, 2.5, 21))
    j = crit.evaluate(np.column_stack([b.ravel(), a.ravel()]))
    best = np.argmin(j)
    assert abs(b.ravel()[best] - 5.0) <= 0.1 and abs(a.ravel()[best] - 2.0) <= 0.1


def _data(u, x2=None):
    t = np.arange(len(u)) * 0.01
    x = None if x2 is None else np.column_stack([np.zeros(len(u)), x2])
    return EquationErrorData(t=t, u=np.asarray(u, dtype=float), x=x,
                             target=np.ones(len(u)), description="test")


@pytest.mark.parametrize(
    ("bounds", "data", "match"),
    [({"b": [1.0, 10.0]}, _data(np.zeros(50)), "the input u is identically 0"),
     ({"b": [1.0, 10.0], "a": [0.1, 10.0]}, _data(np.full(50, 0.3), np.linspace(0, 1, 50)),
      r"the input is constant \(0.3\) with 2 unknowns"),
     ({"b": [1.0, 10.0], "a": [0.1, 10.0]},
      _data(np.sin(np.arange(50.0)), -2.0 * np.sin(np.arange(50.0))),
      r"regressors of b, a have rank 1 < 2"),
     ({"b": [1.0, 10.0], "a": [0.1, 10.0]}, _data([0.5], [0.1]),
      "1 samples for 2 unknowns")],
    ids=["u-zero", "u-constant", "rank-deficient", "too-few-samples"],
)
def test_ill_posed_data_are_refused(bounds, data, match):
    with pytest.raises(DataError, match=match):
        build_criterion(_scenario(bounds=bounds), data)


def test_no_parameter_to_estimate_is_refused():
    sc = smcde.load_scenario("liu-motor")  # no [estimation.parameters]
    with pytest.raises(ScenarioError, match="estimation.parameters: no parameter to estimate"):
        build_criterion(sc, run_experiment(_scenario()))


def test_f_parameters_cannot_come_from_a_y_file():
    with pytest.raises(ScenarioError, match=r"a cannot be estimated from a file with columns"):
        build_criterion(_scenario(), _data(np.sin(np.arange(50.0))))


def test_fixed_parameters_are_the_controllers_knowledge_and_say_where_they_came_from(
        tmp_path, capsys):
    # liu-motor x2' = -a x2 + b u + d (true a = 25); the controller believes a = 20.
    # Estimating b alone, the model takes a = 20 (what f-hat uses), not the true 25.
    from smcde.cli.main import main
    from smcde.estimation.identification import run_experiment
    from smcde.estimation.knowledge import CONTROLLER_SOURCE, PLANT_SOURCE

    sc = smcde.load_scenario("liu-motor").with_values({
        "controller.params": {"a": 20.0}, "estimation.parameters": {"b": [10.0, 500.0]}})
    data = run_experiment(sc)
    crit = build_criterion(sc, data)
    assert crit.fixed == {"a": {"value": 20.0, "source": CONTROLLER_SOURCE}}
    x1, x2 = data.x.T  # independent: y_hat = -20 x2 + b u at b = 133
    expected = data.target - (-20.0 * x2 + 133.0 * data.u)
    np.testing.assert_allclose(crit.residual(np.array([[133.0]]))[0], expected, rtol=1e-12,
                               atol=1e-9)
    toml = tmp_path / "sc.toml"
    toml.write_text(sc.to_toml())
    main(["estimate", str(toml), "--out", str(tmp_path / "out")])
    saved = json.loads((tmp_path / "out" / "estimation.json").read_text())
    assert saved["fixed"] == {"a": {"value": 20.0, "source": CONTROLLER_SOURCE}}
    assert "a        20   fixed, from controller.params" in capsys.readouterr().out
    # without a controller value the model takes plant.params and says so
    plain = build_criterion(sc.with_values({"controller.params": {}}), data)
    assert plain.fixed == {"a": {"value": 25.0, "source": PLANT_SOURCE}}
    assert "plant.params" in PLANT_SOURCE and "controller" in PLANT_SOURCE
