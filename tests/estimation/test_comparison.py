"""DE against PSO over seeds (Figure 3)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde


@pytest.fixture(scope="module")
def comparison():
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.generations": 60})
    return smcde.compare_optimizers(sc, repeats=3)


def test_both_methods_share_start_and_budget(comparison):
    de, pso = comparison.histories["de"], comparison.histories["pso"]
    assert de.shape == pso.shape == (3, 61)
    # same initial population -> same generation-0 best J (to SciPy's rescaling)
    np.testing.assert_allclose(de[:, 0], pso[:, 0], rtol=1e-12)
    assert np.all(comparison.nfev["de"] == 50 * 61)
    assert np.all(comparison.nfev["pso"] == 50 * 61)
    assert comparison.lstsq == pytest.approx([23.0], rel=1e-12)


def test_summary_is_read_off_the_histories(comparison):
    s = comparison.summary()
    gens = comparison.generations_to_threshold("de")
    assert s["de"]["median_generations_to_threshold"] == np.median(gens)
    for g, row in zip(gens, comparison.histories["de"]):
        assert row[int(g)] <= comparison.threshold < row[int(g) - 1]


def test_seeds_in_worker_processes_give_the_same_comparison():
    from smcde.runtime.processes import process_pool

    sc = smcde.load_scenario("paper-motor").with_values({"estimation.generations": 15})
    calls = ([], [])
    here = smcde.compare_optimizers(sc, repeats=3, progress=lambda *a: calls[0].append(a))
    with process_pool(2) as pool:
        there = smcde.compare_optimizers(sc, repeats=3, executor=pool,
                                         progress=lambda *a: calls[1].append(a))
    assert calls[0] == calls[1] == [(1, 3), (2, 3), (3, 3)]
    for method in ("de", "pso"):
        np.testing.assert_array_equal(here.histories[method], there.histories[method])
        np.testing.assert_array_equal(here.estimates[method], there.estimates[method])
        np.testing.assert_array_equal(here.nfev[method], there.nfev[method])
        assert there.wall_time[method].shape == (3,) and np.all(there.wall_time[method] > 0)
    assert here.summary()["de"]["median_final_J"] == there.summary()["de"]["median_final_J"]
    np.testing.assert_array_equal(here.lstsq, there.lstsq)
