"""The studies with a [sensor]: each variant its own noise stream, the same seed the same
study, the observer in every run."""

from __future__ import annotations

import numpy as np
import pytest

import smcde

from ..conftest import short


def _sensed():
    return short("liu-motor", 0.5, sensor__measured="y", sensor__noise_std=1e-3)


def _own_cost(scenario):
    """tune's cost of a scenario, computed here from its own run: weight_ise ISE +
    weight_tv TV(u), each divided by the untuned run's (pinned in the tuned scenario as
    tune.ise_scale and tune.tv_scale) when the cost is normalised."""
    run = smcde.simulate(scenario)
    ts, spec = scenario.simulation.sample_time, scenario.tune
    ise = float(np.sum((run.x[:, 0] - run.reference[:, 0]) ** 2) * ts)
    tv = float(np.sum(np.abs(np.diff(run.u))))
    if spec.normalise:
        ise, tv = ise / spec.ise_scale, tv / spec.tv_scale
    return spec.weight_ise * ise + spec.weight_tv * tv


def test_montecarlo_with_a_sensor_is_reproducible_and_noisy_per_variant():
    dists = [smcde.parse_vary("b=uniform(120,150)")]
    a = smcde.montecarlo(_sensed(), dists, 12, rng=3)
    b = smcde.montecarlo(_sensed(), dists, 12, rng=3)
    for key, value in a.batch.metrics.items():
        np.testing.assert_array_equal(b.batch.metrics[key], value, err_msg=key)
    same_plant = smcde.simulate_batch(_sensed(), {"plant.b": np.full(3, 133.0)})
    assert len(set(same_plant.metrics["rms_tracking_error"].tolist())) == 3


def test_compensation_study_and_tuning_run_the_observer():
    study = smcde.compare_compensation(_sensed())
    assert len(study.variants) == 4 and all(not v.diverged for v in study.variants)
    tuned = smcde.tune(_sensed().with_values({"tune.bounds": {"eta": [5.0, 15.0]},
                                              "tune.generations": 2, "tune.population": 5}))
    assert np.isfinite(tuned.fun) and 5.0 <= tuned.x["eta"] <= 15.0
    assert smcde.resolve(tuned.scenario).observer.kind == "extended-kalman"  # auto, kept


def test_an_observer_gain_is_tuned_and_the_tuned_scenario_costs_what_tune_found():
    sc = short("liu-motor", 0.5, sensor__measured="y", sensor__quantization=2e-3,
               controller__observer="high-gain")  # deterministic: cost = one run
    bounds = {"observer_epsilon": [0.005, 0.08]}
    tuned = smcde.tune(sc.with_values({"tune.bounds": bounds, "tune.generations": 3,
                                       "tune.population": 6}))
    assert 0.005 <= tuned.x["observer_epsilon"] <= 0.08
    assert tuned.fun <= tuned.initial_cost
    # the cost of the tuned scenario, computed here from its own run
    assert _own_cost(tuned.scenario) == pytest.approx(tuned.fun, rel=1e-9)


def test_tuning_a_gain_the_observer_does_not_use_is_refused_before_any_run():
    sc = short("liu-motor", 0.5, sensor__measured="y", controller__observer="levant")
    with pytest.raises(smcde.ScenarioError, match=r"tune.bounds.observer_epsilon: .*'levant'"):
        smcde.tune(sc.with_values({"tune.bounds": {"observer_epsilon": [0.01, 0.1]}}))
    with pytest.raises(smcde.ScenarioError, match="positive lower bound"):
        sc.with_values({"tune.bounds": {"observer_lipschitz": [0.0, 10.0]}})


def test_a_tuned_filter_keeps_the_layer_its_candidates_ran_with():
    """With the boundary layer left out and widened for the noise, tune's candidates run
    with the nominal filter's layer and d_hat setting; tuned.toml pins them, so its own
    run costs what tune found even though the tuned Q would widen it otherwise."""
    sc = short("liu-motor", 0.5, sensor__measured="y", sensor__quantization=0.05,
               controller__switching="sat")
    nominal = smcde.resolve(sc)
    assert "sigma_s" in nominal.observer.gain_sources["boundary_layer"]
    assert nominal.scenario.controller.boundary_layer > 0.1  # widened
    bounds = {"observer_process_noise": [1.0, 100.0]}
    tuned = smcde.tune(sc.with_values({"tune.bounds": bounds, "tune.generations": 3,
                                       "tune.population": 6}))
    c = tuned.scenario.controller
    assert c.boundary_layer == nominal.scenario.controller.boundary_layer
    assert not c.boundary_layer_default and c.disturbance_feedforward is True
    assert _own_cost(tuned.scenario) == pytest.approx(tuned.fun, rel=1e-9)
