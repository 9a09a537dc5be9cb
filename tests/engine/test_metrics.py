"""Tracking metrics (metrics.json keys)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.metrics import time_to_accuracy

from ..conftest import short

KEYS = {"rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
        "max_abs_tracking_error_second_half", "mu", "time_to_accuracy", "saturated_fraction",
        "control_total_variation", "max_abs_lambda_1", "feasibility"}


@pytest.mark.parametrize(
    ("error", "expected"),
    [([0.0, 0.0, 0.0], 0.0), ([1.0, 0.0, 0.0], 1.0), ([1.0, 0.0, 1.0, 0.0], 3.0),
     ([0.0, 0.0, 1.0], None)],
    ids=["always", "after-first", "last-excursion", "never"],
)
def test_time_to_accuracy_analytic(error, expected):
    t = np.arange(len(error), dtype=float)
    assert time_to_accuracy(t, np.array(error), 0.5) == expected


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
    assert feasible.max_abs_tracking_error_second_half < feasible.mu
    assert printed.time_to_accuracy is None
    assert printed.max_abs_tracking_error_second_half > 10 * printed.mu
