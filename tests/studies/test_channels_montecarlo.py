"""Monte Carlo of a multi-input scenario: the draws, and the summary per channel against
single runs of the variants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.engine.channels_simulate import channels_metrics

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


@pytest.fixture(scope="module")
def arm():
    return smcde.load_scenario(ARM_FILE).with_values({"simulation.t_final": 4.0})


@pytest.fixture(scope="module")
def study(arm):
    vary = [smcde.parse_vary("plant.params.m2=uniform(1.0, 1.8)"),
            smcde.parse_vary("controller.params.m2=normal(1.0, 0.05)")]
    return smcde.montecarlo(arm, vary, 5, rng=7, workers=2)


def test_the_draws_and_the_summary_per_channel_against_single_runs(study):
    rng = np.random.default_rng(7)  # the draws, one distribution after the other
    np.testing.assert_array_equal(study.batch.variants["plant.params.m2"],
                                  rng.uniform(1.0, 1.8, 5))
    np.testing.assert_array_equal(study.batch.variants["controller.params.m2"],
                                  rng.normal(1.0, 0.05, 5))
    singles = [channels_metrics(smcde.simulate(study.batch.scenario_of(i)))
               for i in range(5)]
    errors = np.array([[c.max_abs_tracking_error for c in s.channels] for s in singles])
    times = np.array([[c.time_to_accuracy for c in s.channels] for s in singles], dtype=float)
    mu = np.array([0.01, 0.01])
    within = np.array([[c.max_abs_tracking_error_second_half for c in s.channels]
                       for s in singles]) <= mu
    summary = study.summary()
    assert summary["samples"] == 5 and summary["diverged"] == 0
    assert summary["success_rate"] == np.mean(np.all(within, axis=1))
    assert summary["never_within_mu"] == [int(v) for v in np.sum(np.isnan(times), axis=0)]
    quantiles = summary["quantiles"]
    for i in range(2):
        got = quantiles["channels"][i]["max_abs_tracking_error"]
        assert got == {f"q{int(100 * q):02d}": float(np.quantile(errors[:, i], q))
                       for q in (0.05, 0.25, 0.5, 0.75, 0.95)}
    worst = quantiles["worst"]["max_abs_tracking_error"]
    assert worst["q50"] == float(np.quantile(errors.max(axis=1), 0.5))
    # the payload spread shows: joint 2's largest error differs between the variants
    assert np.ptp(errors[:, 1]) > 0.05


def test_the_same_seed_gives_the_same_study(arm, study):
    again = smcde.montecarlo(arm, list(study.distributions), 5, rng=7, workers=1)
    assert again.summary() == study.summary()


@pytest.mark.parametrize("vary, options, message", [
    ("controller.eta=uniform(1, 3)", {}, r"^distributions: 'controller.eta': a Monte Carlo "
     r"of a multi-input scenario draws plant.params.NAME and controller.params.NAME only"),
    ("plant.params.m2=uniform(1, 2)", {"checkpoint_dir": "out/checkpoint"},
     r"^plant.outputs: = 2: smcde.montecarlo with checkpoint_dir= does not take "
     r"multi-input scenarios yet"),
    (None, {}, r"^distributions: give at least one"),
], ids=["gain", "checkpoint", "none"])
def test_what_is_not_built_is_refused_in_one_line(arm, vary, options, message):
    with pytest.raises(smcde.ScenarioError, match=message) as info:
        smcde.montecarlo(arm, [smcde.parse_vary(vary)] if vary else [], 2, **options)
    assert "\n" not in str(info.value)
