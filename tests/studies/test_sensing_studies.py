"""The studies with a [sensor]: each variant its own noise stream, the same seed the same
study, the observer in every run."""

from __future__ import annotations

import numpy as np

import smcde

from ..conftest import short


def _sensed():
    return short("liu-motor", 0.5, sensor__measured="y", sensor__noise_std=1e-3)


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
