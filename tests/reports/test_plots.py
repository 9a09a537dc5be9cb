"""Figures of a run: which files are written for which plant order."""

from __future__ import annotations

import pytest
from matplotlib.figure import Figure

import smcde
from smcde.reports import plots
from smcde.reports.plots import FIGURES, write_figures

from ..conftest import short


def _first_order():
    return smcde.scenario_from_dict({
        "plant": {"order": 1, "f": "-x1", "b": 2.0, "u_max": 1.0, "x0": [0.5]},
        "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 0.3, "c": [1.0], "switching": "tanh"},
        "simulation": {"t_final": 0.2}})


@pytest.fixture
def drawn(monkeypatch):
    """Record every figure write_figures saves; write a stub file instead of drawing it.

    Rendering a PNG costs about half a second per figure; the real save (atomic,
    Agg canvas) is exercised by the simulate and reproduce tests.
    """
    saved = {}

    def save(fig, path):
        assert isinstance(fig, Figure)
        saved[path.name] = fig
        path.write_bytes(b"stub")
        return path

    monkeypatch.setattr(plots, "save_figure", save)
    return saved


@pytest.mark.parametrize(("make", "expected", "views"), [
    (_first_order, [name for name in FIGURES if name not in ("fig6_speed.png", "sensing.png")],
     1),
    (lambda: short("third-order", 0.2), [name for name in FIGURES if name != "sensing.png"],
     2),
], ids=["n=1-no-fig6", "n=3-no-sensor"])
def test_write_figures_writes_the_figures_of_its_order(tmp_path, drawn, make, expected, views):
    result = smcde.simulate(make())
    written = write_figures(result, tmp_path)
    assert [p.name for p in written] == list(drawn) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(expected)  # nothing else
    assert all(p.parent == tmp_path for p in written)
    # Figure 4: (a) control and (b) lambda, one line per lambda_i
    control = drawn["fig4_control.png"].axes
    assert len(control) == 2 and len(control[1].lines) == result.x.shape[1]
    # Figure 7: a 3-D view of x_1, and of x_2 when there is one
    assert len(drawn["fig7_3d.png"].axes) == views


def test_figures_lists_what_each_file_shows():
    assert set(FIGURES) == {"fig4_control.png", "fig5_output.png", "fig6_speed.png",
                            "fig7_3d.png", "tracking_error.png", "sensing.png"}
    assert "n >= 2" in FIGURES["fig6_speed.png"]


def test_a_dollar_in_the_name_is_drawn_as_written():
    from smcde.reports.plots import plain

    assert plain("$\\frac{$") == "\\$\\frac{\\$"
    assert plain("motor") == "motor"


def test_a_run_with_a_sensor_draws_the_measurement_and_the_estimate(tmp_path, drawn):
    result = smcde.simulate(short("liu-motor", 0.3, sensor__measured="y",
                                  sensor__noise_std=1e-3))
    written = [p.name for p in write_figures(result, tmp_path)]
    assert written[-1] == "sensing.png" and len(written) == len(FIGURES)
    axes = drawn["sensing.png"].axes
    assert len(axes) == 3  # x_1, x_2, the estimation error
    x1 = {line.get_label(): line for line in axes[0].lines}
    assert set(x1) == {"x_1 (true)", "measured (channel 1)", "x_hat_1 (extended-kalman)"}
    assert list(x1["measured (channel 1)"].get_ydata()) == list(result.measurement[:, 0])
    assert len(axes[1].lines) == 2  # x_2 is not measured: true and estimate
    error = axes[2].lines[1].get_ydata()
    expected = abs(result.x_hat[:, 1] - result.x[:, 1])
    assert max(abs(error - expected.clip(min=plots.error_floor(result)))) == 0.0
