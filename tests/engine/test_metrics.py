"""Tracking metrics (metrics.json keys)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.kernel import ACCUMULATORS
from smcde.engine.summary import settling, summarize, time_to_accuracy

from ..conftest import short

KEYS = {"rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
        "max_abs_tracking_error_second_half", "mu", "time_to_accuracy", "settled",
        "saturated_fraction",
        "control_total_variation", "max_abs_lambda_1", "feasibility"}


@pytest.mark.parametrize(
    ("error", "expected"),
    [([0.0, 0.0, 0.0], 0.0), ([1.0, 0.0, 0.0], 1.0), ([1.0, 0.0, 1.0, 0.0, 0.0], 3.0),
     ([1.0, 0.0, 1.0, 0.0], None), ([0.0, 0.0, 1.0], None)],
    ids=["always", "after-first", "last-quarter-exactly", "last-excursion", "never"],
)
def test_time_to_accuracy_analytic(error, expected):
    # t = 0, 1, ..., N - 1: reported only when t_final - t* >= t_final / 4, so for
    # [1, 0, 1, 0] the crossing at t = 3 = t_final leaves nothing and is not reported.
    t = np.arange(len(error), dtype=float)
    assert time_to_accuracy(t, np.array(error), 0.5) == expected


def _accumulators(last_outside, samples):
    acc = np.zeros((len(last_outside), len(ACCUMULATORS)))
    acc[:, ACCUMULATORS.index("last_outside")] = last_outside
    acc[:, ACCUMULATORS.index("samples")] = samples
    acc[:, ACCUMULATORS.index("count_half")] = 1.0
    return acc


def test_settling_in_the_last_ten_percent_is_not_reported():
    # 1001 samples, Ts = 0.01 (t_final = 10 s): within mu from t = 9.2 s only (last 8 %),
    # from 7.5 s (exactly the last quarter) and from 7.51 s (just short of it).
    last = np.array([919.0, 749.0, 750.0, -1.0])
    m = summarize(_accumulators(last, 1001.0), np.zeros(4), 0.01, 0.1)
    assert m["settled"].tolist() == [False, True, False, True]
    np.testing.assert_equal(m["time_to_accuracy"], [np.nan, 7.5, np.nan, 0.0])
    t = np.arange(1001) * 0.01
    for k, expected in zip(last.astype(int), m["time_to_accuracy"]):
        error = np.where(np.arange(1001) <= k, 1.0, 0.0)
        got = time_to_accuracy(t, error, 0.1)
        assert (got is None and np.isnan(expected)) or got == pytest.approx(expected)


def test_diverged_runs_have_not_settled():
    m = summarize(_accumulators(np.array([-1.0]), 10.0), np.ones(1), 0.01, 0.1)
    assert not m["settled"][0] and np.isnan(m["time_to_accuracy"][0])


@pytest.mark.parametrize("samples", [2, 5, 101, 20001])
def test_settling_rule_is_the_last_quarter(samples):
    first, settled = settling(np.arange(-1, samples - 1), samples)
    rest = (samples - 1 - first) / (samples - 1)
    np.testing.assert_array_equal(settled, rest >= 0.25)


def test_metrics_agree_with_their_definitions():
    r = smcde.simulate(short("paper-motor", 4.0))
    m = smcde.compute_metrics(r)
    assert set(m.to_dict()) == KEYS
    err = r.y - r.y_d
    assert m.rms_tracking_error == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    assert m.max_abs_tracking_error == pytest.approx(np.max(np.abs(err)), rel=1e-12)
    second = err[r.t >= 2.0]
    assert m.rms_tracking_error_second_half == pytest.approx(np.sqrt(np.mean(second**2)))
    assert m.saturated_fraction == pytest.approx(np.mean(r.delta_u != 0.0))
    assert m.control_total_variation == pytest.approx(np.sum(np.abs(np.diff(r.u))))
    assert m.max_abs_lambda_1 == pytest.approx(np.max(np.abs(r.lambda_[:, 0])))


def test_feasible_variant_reaches_the_accuracy_and_the_printed_one_does_not():
    feasible = smcde.compute_metrics(smcde.simulate(short("paper-motor-feasible", 10.0)))
    printed = smcde.compute_metrics(smcde.simulate(short("paper-motor", 10.0)))
    assert feasible.time_to_accuracy is not None and feasible.time_to_accuracy < 2.0
    assert feasible.settled and not printed.settled
    assert feasible.max_abs_tracking_error_second_half < feasible.mu
    assert printed.time_to_accuracy is None
    assert printed.max_abs_tracking_error_second_half > 10 * printed.mu
