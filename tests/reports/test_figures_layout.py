"""Figures a reader can use: nothing clipped, names and units on the axes, sane floors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcde
from smcde.reports.plots import (
    error_floor,
    figure_3d,
    figure_control,
    figure_error,
    figure_state,
)

NAMES = {"names.states": ["angle", "speed"], "names.units": ["rad", "rad/s"],
         "names.input": "torque", "names.input_unit": "N m"}


@pytest.fixture(scope="module")
def named():
    sc = smcde.load_scenario("paper-motor-feasible").with_values(
        {"controller.b_hat": 23.0, "simulation.t_final": 2.0, **NAMES})
    return smcde.simulate(sc)


@pytest.fixture(scope="module")
def plain_run():
    return smcde.simulate(smcde.load_scenario("third-order").with_values(
        {"simulation.t_final": 1.0}))


MAKERS = {"control": figure_control, "output": lambda r: figure_state(r, 0),
          "second-state": lambda r: figure_state(r, 1), "3d": figure_3d, "error": figure_error}


@pytest.mark.parametrize("name", list(MAKERS))
@pytest.mark.parametrize("which", ["named", "plain_run"])
def test_nothing_is_clipped(request, name, which):
    result = request.getfixturevalue(which)
    fig = MAKERS[name](result)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    tight, canvas = fig.get_tightbbox(renderer), fig.bbox
    # tight bbox is in inches; the canvas in pixels
    dpi = fig.dpi
    assert tight.x0 * dpi >= canvas.x0 - 1 and tight.y0 * dpi >= canvas.y0 - 1
    assert tight.x1 * dpi <= canvas.x1 + 1 and tight.y1 * dpi <= canvas.y1 + 1


def _labels(fig):
    out = []
    for ax in fig.axes:
        out += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        if hasattr(ax, "get_zlabel"):
            out.append(ax.get_zlabel())
    return " | ".join(out)


def test_names_and_units_are_on_the_axes(named):
    text = _labels(figure_state(named, 1))
    assert "x_2 (speed) [rad/s]" in text and "t [s]" in text and "speed tracking" in text
    assert "u (torque) [N m]" in _labels(figure_control(named))
    assert "x_1 (angle) [rad]" in _labels(figure_3d(named))
    assert "[rad]" in _labels(figure_error(named))


def test_no_invented_names_without_names(plain_run):
    text = _labels(figure_state(plain_run, 1)) + _labels(figure_3d(plain_run))
    assert "speed" not in text and "angle" not in text
    assert "x_2 tracking" in text


def test_error_axis_floor_is_relative_to_mu(named):
    fig = figure_error(named)
    bottom = fig.axes[0].get_ylim()[0]
    assert bottom == pytest.approx(error_floor(named)) == pytest.approx(1e-6 * 0.01)
    assert np.min(fig.axes[0].lines[0].get_ydata()) >= bottom


def test_chattering_input_is_drawn_as_envelope_and_mean(named):
    fig = figure_control(named)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["u envelope (20 ms)", "u, 20 ms mean"]
    assert any(ax.get_title() == "raw, zoomed" for ax in fig.axes[0].child_axes)


def test_names_table_is_validated():
    base = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.5}}
    with pytest.raises(smcde.ScenarioError, match="names.units: .* list of 2 strings"):
        smcde.scenario_from_dict({**base, "names": {"units": ["m"]}})
    with pytest.raises(smcde.ScenarioError, match=r"names.input: .* printable string"):
        smcde.scenario_from_dict({**base, "names": {"input": "a\nb"}})
    sc = smcde.scenario_from_dict({**base, "names": {"states": ["p", "v"]}})
    assert sc.to_dict()["names"] == {"states": ["p", "v"]}


def test_labels_matplotlib_cannot_draw_are_refused_at_validation():
    # before: '$\frac{$' passed validation and the computed run was lost at figure writing
    base = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.5}}
    for names, key in (({"states": ["$\\frac{$", "v"]}, r"names.states\[0\]"),
                       ({"time_unit": "$x^$"}, "names.time_unit"),
                       ({"units": ["a$", "$b"]}, r"names.units\[0\]")):  # would pair up
        with pytest.raises(smcde.ScenarioError, match=f"{key}: .* expected mathtext"):
            smcde.scenario_from_dict({**base, "names": names})


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.text(alphabet="$\\^_{}ab ", max_size=8), min_size=5, max_size=5))
def test_every_label_that_passes_validation_draws(texts):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    base = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.5}}
    names = {"states": texts[:2], "units": texts[2:4], "input": texts[4] or "u"}
    try:
        sc = smcde.scenario_from_dict({**base, "names": names})
    except smcde.ScenarioError:
        return
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xlabel(sc.names.time_label)
    ax.set_ylabel(sc.names.state(0) + sc.names.state(1) + sc.names.input_label)
    ax.set_title(f"{sc.names.states[0]} tracking and {sc.names.states[1]}")
    fig.canvas.draw()  # Matplotlib's own renderer, as in a figure file
