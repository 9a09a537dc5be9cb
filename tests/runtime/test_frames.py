"""to_dataframe() of every result with a table (optional extra smcde[pandas])."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import smcde
from smcde.runtime.frames import require_pandas
from smcde.studies.compensation import compare_compensation
from smcde.studies.montecarlo import montecarlo
from smcde.studies.sampling import parse_vary

pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def scenario():
    return smcde.load_scenario("third-order").with_values({"simulation.t_final": 0.5})


def test_simulation_frame_equals_the_csv(tmp_path, scenario):
    r = smcde.simulate(scenario.with_values({"controller.law": "super-twisting"}))
    frame = r.to_dataframe()
    r.to_csv(tmp_path / "t.csv")
    csv = pd.read_csv(tmp_path / "t.csv")
    assert list(frame.columns) == list(csv.columns) == \
        smcde.trajectory_columns(3, extra=("w",))
    # pandas' default parser reads the exactly written doubles back bit for bit
    np.testing.assert_array_equal(frame.to_numpy().view(np.uint64),
                                  csv.to_numpy(float).view(np.uint64))
    np.testing.assert_array_equal(frame["u"].to_numpy(), r.u)


def test_montecarlo_frame_equals_variants_csv(tmp_path, scenario):
    mc = montecarlo(scenario, [parse_vary("b=uniform(3,6)")], 5, rng=1)
    mc.write_csv(tmp_path / "v.csv")
    csv = pd.read_csv(tmp_path / "v.csv")
    frame = mc.to_dataframe()
    assert list(frame.columns) == list(csv.columns)
    # every double written exactly: read back bit for bit (was %.10g, 1e-9 apart)
    np.testing.assert_array_equal(frame.to_numpy(float).view(np.uint64),
                                  csv.to_numpy(float).view(np.uint64))


def test_compensation_frame_has_one_row_per_variant(scenario):
    study = compare_compensation(scenario)
    frame = study.to_dataframe()
    assert list(frame["compensation"]) == [v.compensation for v in study.variants]
    assert frame["max_abs_tracking_error_second_half"].tolist() == \
        [v.metrics["max_abs_tracking_error_second_half"] for v in study.variants]


def test_estimation_frame_is_the_history():
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.generations": 5})
    est = smcde.estimate(sc)
    frame = est.to_dataframe()
    assert list(frame.columns) == ["generation", "best_J"]
    np.testing.assert_array_equal(frame["best_J"].to_numpy(), est.history)
    assert "EstimationResult(de: b = " in repr(est)


def test_missing_pandas_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(smcde.SmcdeError, match=r'pip install "smcde\[pandas\]"'):
        require_pandas()


def test_notebook_html_of_the_results(scenario):
    r = smcde.simulate(scenario)
    html = r._repr_html_()
    assert html.startswith("<table><caption>SimulationResult: third-order")
    assert "<th>compensation</th><td>paper</td>" in html
    study = compare_compensation(scenario)
    assert "best smc / " in study._repr_html_()
    mc = montecarlo(scenario, [parse_vary("b=uniform(3,6)")], 3, rng=1)
    assert "<th>variants</th><td>3</td>" in mc._repr_html_()
    assert repr(r).startswith("SimulationResult('third-order': n = 3")


def test_batch_frame_and_repr(scenario):
    batch = smcde.simulate_batch(smcde.resolve(scenario), {
        "plant.b": [4.0, 5.0], "plant.x0": [[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]]})
    frame = batch.to_dataframe()
    assert list(frame.columns[:4]) == ["plant.b", "plant.x0_1", "plant.x0_2", "plant.x0_3"]
    np.testing.assert_array_equal(frame["rms_tracking_error"].to_numpy(),
                                  batch.metrics["rms_tracking_error"])
    assert repr(batch).startswith("BatchResult('third-order': 2 variants of plant.b, plant.x0")
