"""Estimation: DE (Eqs. 5-8) on J (Eq. 10), PSO, least squares, logged data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.identification import run_experiment
from smcde.estimation.optimizers import initial_population, minimize, streams

from ..conftest import short


def motor(b=23.0, bounds=(1.0, 50.0), **values):
    """The paper motor with true gain b, estimating b in ``bounds``."""
    changes = {"plant.b": b, "estimation.parameters": {"b": list(bounds)}}
    changes.update({k.replace("__", "."): v for k, v in values.items()})
    return smcde.load_scenario("paper-motor").with_values(changes)


def liu(**values):
    changes = {"estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
               "plant.x0": [0.0, 0.0]}
    changes.update({k.replace("__", "."): v for k, v in values.items()})
    return smcde.load_scenario("liu-motor").with_values(changes)


@pytest.mark.parametrize(("b", "bounds"), [(23.0, (1.0, 50.0)), (133.0, (10.0, 500.0)),
                                           (-5.0, (-20.0, -1.0)), (0.7, (0.1, 2.0))],
                         ids=["paper", "liu", "negative", "small"])
def test_de_recovers_b_on_clean_data(b, bounds):
    result = smcde.estimate(motor(b, bounds))
    assert abs(result.x["b"] - b) <= 1e-6 * abs(b)
    assert result.method == "de" and result.success and result.form == "equation-error"
    assert result.true_values == {"b": b}


@pytest.mark.parametrize("method", ["de", "pso"])
def test_history_never_increases_and_has_every_generation(method):
    result = smcde.estimate(motor(), method=method)
    assert len(result.history) == result.nit + 1 == 201
    assert np.all(np.diff(result.history) <= 0)
    assert result.nfev == 50 * 201  # true evaluations, generation 0 included


def test_same_seed_same_history_other_seed_other_history():
    a, b = smcde.estimate(motor()), smcde.estimate(motor())
    np.testing.assert_array_equal(a.history, b.history)
    c = smcde.estimate(motor(), rng=12345)
    assert not np.array_equal(a.history, c.history)


def test_pso_and_de_start_from_the_same_population_and_spend_the_same_evaluations():
    sc = motor()
    crit = build_criterion(sc, run_experiment(sc, streams(1)[0]))
    seen: dict[str, list[np.ndarray]] = {"de": [], "pso": []}
    for method in ("de", "pso"):
        def recording(theta, method=method):
            seen[method].append(np.array(theta))
            return crit.evaluate(theta)
        wrapped = dataclasses.replace(crit, evaluate=recording)
        init = initial_population(crit, 50, np.random.default_rng(7))
        minimize(wrapped, sc.estimation, method, np.random.default_rng(8), init=init)
    first_de, first_pso = seen["de"][0], seen["pso"][0]
    # SciPy maps the population to [0, 1] and back: equal to rounding.
    np.testing.assert_allclose(np.sort(first_de, axis=0), np.sort(first_pso, axis=0),
                               rtol=1e-13)
    assert sum(len(t) for t in seen["de"]) == sum(len(t) for t in seen["pso"]) == 50 * 201


@pytest.mark.parametrize("scenario", [motor(), liu()], ids=["b", "a-and-b"])
def test_de_agrees_with_least_squares(scenario):
    de = smcde.estimate(scenario)
    ls = smcde.estimate(scenario, method="lstsq")
    for name, value in ls.x.items():
        assert de.x[name] == pytest.approx(value, rel=1e-9)
    assert ls.nit == 0 and ls.message == "closed-form least squares"


def test_in_one_dimension_cr_has_no_effect():
    # DE/rand/1/bin always takes one component from the mutant: with one unknown
    # the trial is the mutant whatever CR is (documented in the estimate module).
    a = smcde.estimate(motor(estimation__CR=0.0))
    b = smcde.estimate(motor(estimation__CR=1.0))
    np.testing.assert_array_equal(a.history, b.history)


def test_tolerance_stops_early():
    result = smcde.estimate(motor(estimation__tol=1e-8))
    assert result.nit < 200 and result.history[-1] <= 1e-8
    assert "stopped at generation" in result.message


def test_estimate_at_a_bound_is_flagged():
    result = smcde.estimate(motor(23.0, (1.0, 10.0)))
    assert result.at_bound == ("b",)
    assert "WARNING" in result.message and "widen the bounds" in result.message
    # one line per warning, after the optimiser's line (the CLI prints them apart)
    assert result.warnings[0].startswith("WARNING: b = 10 in [1, 10]: at a bound")


def test_noise_and_disturbance_are_honoured():
    clean = smcde.estimate(motor())
    noisy = smcde.estimate(motor(estimation__noise=0.05))
    disturbed = smcde.estimate(motor(estimation__disturbance=True))
    assert clean.fun == pytest.approx(0.0, abs=1e-20)
    assert noisy.fun > 1e-3 and disturbed.fun > 1e-3
    assert "noise std 0.05" in noisy.data and "disturbance on" in disturbed.data
    # noise on Y = 23 u: b_hat within a few percent; the disturbance biases more.
    assert noisy.x["b"] == pytest.approx(23.0, rel=0.05)


@pytest.mark.parametrize("kind", ["multisine", "prbs", "0.3*sin(5*t)"])
def test_excitations_stay_inside_the_limits(kind):
    sc = motor(estimation__excitation=kind)
    data = run_experiment(sc, streams(1)[0])
    assert np.all(np.abs(data.u) <= 0.43)
    assert np.std(data.u) > 0.05
    assert abs(smcde.estimate(sc).x["b"] - 23.0) <= 1e-6 * 23


def _write_log(path, data, y):
    np.savetxt(path, np.column_stack([data.t, data.u, y]), delimiter=",", header="t,u,y",
               comments="")


def test_output_error_recovers_liu_motor_from_a_csv_log(tmp_path):
    sc = liu()
    data = run_experiment(sc, streams(3)[0])
    path = tmp_path / "run.csv"
    _write_log(path, data, data.x[:, 0])
    result = smcde.estimate(sc, data=path)
    assert result.form == "output-error"
    assert result.x["a"] == pytest.approx(25.0, rel=1e-3)
    assert result.x["b"] == pytest.approx(133.0, rel=1e-3)
    assert "x_2 not logged, taken as 0" in result.data


def test_output_error_with_noise_stays_within_three_percent(tmp_path):
    # Band measured over seeds 0..4: at most 0.7 % off with noise std 1e-3 on y
    # (y spans 0.33); 3 % leaves room for other machines' rounding.
    sc = liu()
    data = run_experiment(sc, streams(3)[0])
    y = data.x[:, 0] + np.random.default_rng(0).normal(0.0, 1e-3, len(data.t))
    path = tmp_path / "noisy.csv"
    _write_log(path, data, y)
    result = smcde.estimate(sc, data=path)
    assert result.x["a"] == pytest.approx(25.0, rel=0.03)
    assert result.x["b"] == pytest.approx(133.0, rel=0.03)


def test_equation_error_from_a_u_y_file(tmp_path):
    u = np.linspace(-0.4, 0.4, 50)
    path = tmp_path / "eq.csv"
    np.savetxt(path, np.column_stack([u, 23.0 * u]), delimiter=",", header="u,Y", comments="")
    assert smcde.estimate(motor(), data=path, method="lstsq").x["b"] == pytest.approx(23.0)
    assert smcde.estimate(motor(), data=path).x["b"] == pytest.approx(23.0, rel=1e-6)
    with pytest.raises(ScenarioError, match="cannot be estimated from a file with columns u, Y"):
        smcde.estimate(liu(), data=path)


def test_lstsq_is_refused_for_output_error(tmp_path):
    sc = liu()
    data = run_experiment(sc, streams(1)[0])
    path = tmp_path / "run.csv"
    _write_log(path, data, data.x[:, 0])
    with pytest.raises(ScenarioError, match="needs J linear in the parameters"):
        smcde.estimate(sc, data=path, method="lstsq")


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"estimation.parameters": {"b": [50.0, 1.0]}}, "lower < upper"),
        ({"estimation.parameters": {"b": [1.0, float("inf")]}}, "finite numbers"),
        ({"estimation.parameters": {"b": [-1.0, 50.0]}}, r"exclude 0 \(b != 0\)"),
        ({"estimation.parameters": {"c": [1.0, 2.0]}}, "unknown parameter.*estimable: b"),
        ({"estimation.population": 4}, "estimation.population: = 4 .*from 5"),
        ({"estimation.F": 0.0}, r"estimation.F: .*\(0, 2\]"),
        ({"estimation.F": 2.5}, r"estimation.F: .*\(0, 2\]"),
        ({"estimation.CR": 1.5}, r"estimation.CR: .*\[0, 1\]"),
        ({"estimation.generations": 0}, "estimation.generations"),
        ({"estimation.method": "ga"}, "estimation.method"),
        ({"estimation.parameters": {}}, "controller.b_hat = 'estimate' needs bounds for b"),
    ],
    ids=["lower>=upper", "non-finite", "b-contains-0", "unknown-name", "NP<5", "F=0",
         "F>2", "CR>1", "G<1", "method", "no-b"],
)
def test_bad_estimation_settings_are_refused(values, match):
    with pytest.raises(ScenarioError, match=match):
        smcde.load_scenario("paper-motor").with_values(values)


def test_simulate_with_b_hat_estimate_records_the_estimate():
    result = smcde.simulate(short("paper-motor-feasible", 1.0))
    assert result.estimation is not None and result.estimation.method == "de"
    assert result.b_hat == result.estimation.x["b"]
    assert result.b_hat == pytest.approx(23.0, rel=1e-6)


def test_estimated_parameters_of_f_enter_f_hat():
    sc = liu(**{"controller.b_hat": "estimate", "simulation.t_final": 1.0})
    result = smcde.simulate(sc)
    assert set(result.estimation.x) == {"a", "b"}
    assert result.b_hat == pytest.approx(133.0, rel=1e-6)


def test_output_error_with_a_known_disturbance(tmp_path):
    sc = liu(**{"estimation.disturbance": True})
    data = run_experiment(sc, streams(3)[0])  # the log includes d = 10 sin t
    path = tmp_path / "disturbed.csv"
    _write_log(path, data, data.x[:, 0])
    blind = smcde.estimate(sc, data=path)
    assert "set estimation.known_disturbance = true" in blind.message
    known = smcde.estimate(sc.with_values({"estimation.known_disturbance": True}), data=path)
    assert known.x["a"] == pytest.approx(25.0, rel=1e-3)
    assert known.x["b"] == pytest.approx(133.0, rel=1e-3)
    assert abs(blind.x["b"] - 133.0) > abs(known.x["b"] - 133.0)


@pytest.mark.parametrize(
    ("u", "scenario", "match"),
    [(np.zeros(50), "motor", "identically 0"),
     (np.full(50, 0.2), "liu", "constant"),
     (np.array([0.1]), "liu", "1 samples for 2 unknowns")],
    ids=["zero-input", "constant-input", "too-few"],
)
def test_ill_posed_identification_data_is_refused_before_de(u, scenario, match):
    from smcde.errors import DataError
    from smcde.estimation.identification import EquationErrorData

    sc = motor() if scenario == "motor" else liu()
    data = EquationErrorData(t=np.arange(len(u)) * 0.01, u=u, x=np.zeros((len(u), 2)),
                             target=np.zeros(len(u)), description="test data")
    with pytest.raises(DataError, match=match):
        smcde.estimate(sc, data=data)


def test_proportional_regressors_are_refused():
    from smcde.errors import DataError
    from smcde.estimation.identification import EquationErrorData

    u = np.linspace(-0.2, 0.2, 40)
    x = np.column_stack([np.zeros(40), u * 3.0])  # x2 proportional to u: a and b confounded
    data = EquationErrorData(t=np.arange(40) * 0.01, u=u, x=x, target=np.zeros(40),
                             description="test data")
    with pytest.raises(DataError, match="rank 1 < 2"):
        smcde.estimate(liu(), data=data)


def test_a_logged_csv_reports_no_true_values(tmp_path):
    import smcde as _smcde

    sc = _smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 2.0, "estimation.generations": 30,
         "estimation.parameters": {"b": [50.0, 300.0]}})
    run = _smcde.simulate(sc)
    run.to_csv(tmp_path / "log.csv")
    est = _smcde.estimate(sc, data=tmp_path / "log.csv")
    assert est.true_values == {} and "true_values" not in est.to_dict()
    assert _smcde.estimate(sc).true_values == {"b": sc.plant.b}
