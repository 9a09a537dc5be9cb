"""Model parameters as batch keys (plant.params.NAME, controller.params.NAME)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.studies.sampling import parse_vary

PENDULUM = {
    "name": "pendulum",
    "plant": {"order": 2, "f": "-9.81*sin(x1) - beta*x2", "b": 2.0, "u_max": 6.0,
              "params": {"beta": 0.5, "g": 1.0}, "disturbance": "0.3*g*sin(t)"},
    "reference": {"y_d": "sin(t)"},
    "controller": {"eta": 1.0, "switching": "tanh"},
    "simulation": {"t_final": 2.0},
}


@pytest.fixture(scope="module")
def problem():
    return smcde.resolve(smcde.scenario_from_dict(PENDULUM))


def test_a_plant_parameter_batch_equals_one_by_one_runs(problem):
    values = np.array([0.1, 0.5, 1.3])
    batch = smcde.simulate_batch(problem, {"plant.params.beta": values})
    for i, value in enumerate(values):
        sc = batch.scenario_of(i)
        assert sc.plant.params["beta"] == value
        assert sc.controller.params["beta"] == 0.5  # f-hat keeps the nominal model
        m = smcde.compute_metrics(smcde.simulate(sc))
        assert batch.metrics["rms_tracking_error"][i] == m.rms_tracking_error
        assert batch.metrics["max_abs_tracking_error_second_half"][i] == \
            m.max_abs_tracking_error_second_half


def test_a_controller_parameter_batch_is_the_f_hat(problem):
    batch = smcde.simulate_batch(problem, {"controller.params.beta": [0.0, 0.5]})
    exact = smcde.compute_metrics(smcde.simulate(problem))
    assert batch.metrics["rms_tracking_error"][1] == exact.rms_tracking_error
    wrong = smcde.simulate(batch.scenario_of(0))
    assert batch.metrics["rms_tracking_error"][0] == \
        smcde.compute_metrics(wrong).rms_tracking_error


def test_a_parameter_of_d_cannot_vary_per_variant(problem):
    with pytest.raises(smcde.ScenarioError, match=r"variants\['plant.params.g'\]: g appears "
                                                  "in plant.disturbance"):
        smcde.simulate_batch(problem, {"plant.params.g": [1.0, 2.0]})


def test_an_unstable_step_at_the_range_end_is_refused(problem):
    with pytest.raises(smcde.ScenarioError, match=r"at beta = 5000 the plant's fastest mode "
                                                  r"is rho = .* h rho = .* > 1, unstable"):
        smcde.simulate_batch(problem, {"plant.params.beta": [0.5, 5000.0]})


def test_unknown_parameter_keys_get_a_hint(problem):
    with pytest.raises(smcde.ScenarioError, match=r"did you mean 'plant.params.beta'"):
        smcde.simulate_batch(problem, {"plant.params.bta": [1.0]})


def test_short_names_resolve_to_plant_parameters_with_the_scenario():
    sc = smcde.scenario_from_dict(PENDULUM)
    assert parse_vary("beta=uniform(0.1,1)", scenario=sc).key == "plant.params.beta"
    assert parse_vary("b=uniform(1,3)", scenario=sc).key == "plant.b"
    with pytest.raises(smcde.ScenarioError, match="'beta' cannot be varied"):
        parse_vary("beta=uniform(0.1,1)")
    with pytest.raises(smcde.ScenarioError, match="'zeta' is not a parameter of plant.f"):
        parse_vary("plant.params.zeta=uniform(0.1,1)", scenario=sc)


def test_montecarlo_cli_over_friction(tmp_path, capsys):
    import tomli_w

    path = tmp_path / "p.toml"
    path.write_text(tomli_w.dumps(PENDULUM))
    assert main(["montecarlo", str(path), "--samples", "20", "--vary",
                 "beta=uniform(0.1,1)", "--out", str(tmp_path / "mc")]) == 0
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["vary"] == ["plant.params.beta=uniform(0.1, 1)"]
    header = (tmp_path / "mc" / "variants.csv").read_text().splitlines()[0]
    assert header.startswith("variant,plant.params.beta,")


def test_tune_averages_over_sampled_friction():
    sc = smcde.scenario_from_dict({**PENDULUM, "tune": {
        "population": 6, "generations": 2, "plants": 4, "vary": {"beta": "uniform(0.1, 1)"},
        "bounds": {"eta": [0.5, 3.0]}}})
    result = smcde.tune(sc, workers=1)
    assert 0.5 <= result.x["eta"] <= 3.0 and np.isfinite(result.fun)
