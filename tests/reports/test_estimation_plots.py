"""The estimation figure (measured against model output, residuals, J) and estimation.json."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import smcde
from smcde.reports.estimation_plots import figure_estimation, write_history
from smcde.reports.outputs import write_estimation

#: The keys estimation.json had before the fit quality (a promised interface).
EARLIER_KEYS = {"x", "fun", "nfev", "nit", "method", "success", "message", "form", "bounds",
                "true_values", "at_bound", "data", "settings", "wall_time", "versions"}


@pytest.fixture(scope="module")
def noisy_estimate():
    """paper-motor's equation-error experiment with noise 0.05 on x2', DE."""
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.noise": 0.05})
    return smcde.estimate(sc)


def test_the_figure_shows_measured_model_residual_and_j(noisy_estimate):
    result = noisy_estimate
    fig = figure_estimation(result)
    fit, residual, history = fig.axes
    measured, model = fit.get_lines()
    np.testing.assert_array_equal(measured.get_xdata(), result.t)
    np.testing.assert_array_equal(measured.get_ydata(), result.measured)
    np.testing.assert_array_equal(model.get_ydata(), result.predicted)
    np.testing.assert_array_equal(residual.get_lines()[0].get_ydata(),
                                  result.measured - result.predicted)
    assert len(history.get_lines()[0].get_xdata()) == result.nit + 1
    assert "r2 = " in fit.get_title() and "+- " in fit.get_title()
    assert [t.get_text() for t in fit.get_legend().get_texts()] == [
        "x_n' or Y (measured)", "f + b u (model)"]


def test_a_result_without_fit_samples_shows_j_only(noisy_estimate):
    bare = dataclasses.replace(noisy_estimate, t=np.zeros(0), measured=np.zeros(0),
                               predicted=np.zeros(0))
    assert len(figure_estimation(bare).axes) == 1


def test_infinite_generations_are_left_out(noisy_estimate):
    history = noisy_estimate.history.copy()
    history[:3] = np.inf
    fig = figure_estimation(dataclasses.replace(noisy_estimate, history=history))
    assert len(fig.axes[-1].get_lines()[0].get_xdata()) == len(history) - 3


@pytest.mark.figures
def test_estimation_json_adds_fit_and_uncertainty(noisy_estimate, tmp_path):
    written = write_estimation(noisy_estimate, tmp_path)
    assert [p.name for p in written] == ["estimation.json", "history.csv", "estimation.png"]
    data = json.loads((tmp_path / "estimation.json").read_text())
    assert EARLIER_KEYS <= set(data)
    assert set(data["fit"]) == {"rmse", "nrmse", "r2"}
    assert data["fit"]["r2"] == pytest.approx(noisy_estimate.fit["r2"], rel=1e-15)
    assert data["uncertainty_method"] == "jacobian"
    lo, hi = data["uncertainty"]["b"]["ci95"]
    assert lo < data["x"]["b"] < hi and data["uncertainty"]["b"]["stderr"] > 0
    assert (tmp_path / "estimation.png").stat().st_size > 10_000


@pytest.mark.figures
def test_output_error_labels(tmp_path):
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 0.2, "plant.disturbance": "0",
        "estimation.parameters": {"b": [10.0, 500.0]},
        "estimation.population": 10, "estimation.generations": 20})
    smcde.simulate(sc).to_csv(tmp_path / "run.csv")
    result = smcde.estimate(sc, data=tmp_path / "run.csv")
    assert result.fit["r2"] == pytest.approx(1.0, abs=1e-9)
    path = write_history(result, tmp_path / "estimation.png")
    assert path.stat().st_size > 10_000
    legend = figure_estimation(result).axes[0].get_legend()
    assert legend.get_texts()[0].get_text() == "y (logged)"
