"""The ZOH step of Eq. 11 kept per row of m: the same bits as a fresh discretisation."""

from __future__ import annotations

import numpy as np
import pytest

from smcde.control.auxiliary import discretize, zoh_discretization
from smcde.engine import inputs
from smcde.engine.inputs import discretize_rows


@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("active", [True, False])
def test_rows_kept_between_calls_equal_a_fresh_discretization(n, active):
    rng = np.random.default_rng(n)
    m = rng.uniform(0.5, 20.0, (40, n))
    m[::4] = m[1]  # repeated rows
    discretize_rows(m[:15], 1e-3, active=active)  # some rows kept from an earlier call
    got = discretize_rows(m, 1e-3, active=active)
    for a, b in zip(got, discretize(m, 1e-3, active=active)):
        assert a.flags.c_contiguous and a.dtype == np.float64
        np.testing.assert_array_equal(a, b)  # bit for bit, not approximately


def test_kept_rows_are_per_sample_time():
    m = np.array([[5.0, 5.0]])
    a = discretize_rows(m, 1e-3)[1]
    b = discretize_rows(m, 1e-2)[1]
    np.testing.assert_array_equal(a[0], zoh_discretization(m[0], 1e-3)[0])
    np.testing.assert_array_equal(b[0], zoh_discretization(m[0], 1e-2)[0])


def test_the_kept_rows_are_bounded(monkeypatch):
    monkeypatch.setattr(inputs, "_ZOH_CACHE_SIZE", 5)
    discretize_rows(np.arange(1.0, 21.0).reshape(10, 2), 1e-3)
    assert len(inputs._ZOH) <= 5
