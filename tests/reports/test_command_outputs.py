"""A run with reference.source = "command": metrics.json and Figure 5 speak of the filter."""

from __future__ import annotations

import json

import numpy as np

import smcde
from smcde.reports.outputs import write_simulation
from smcde.reports.plots import figure_state


def _result():
    return smcde.simulate(smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-x2", "b": 2.0, "u_max": 5.0},
        "reference": {"source": "command", "command": "1.5*sin(3*t)",
                      "filter_bandwidth": 15.0, "command_min": -1.0, "command_max": 1.0},
        "controller": {"eta": 0.5, "switching": "sat"},
        "simulation": {"t_final": 1.0}}))


def test_metrics_json_records_what_the_run_assumed_of_the_command(tmp_path):
    result = _result()
    write_simulation(result, smcde.compute_metrics(result), tmp_path / "out", figures=False)
    ref = json.loads((tmp_path / "out" / "metrics.json").read_text())["run"]["reference"]
    t = result.t
    commands = 1.5 * np.sin(3 * t)
    good = commands[np.abs(commands) <= 1.0]
    assert ref["command_range"] == [good.min(), good.max()]
    assert ref["command_faults"] == np.count_nonzero(np.abs(commands) > 1.0) > 0
    assert ref["max_abs_y_d"] == np.max(np.abs(result.reference), axis=0).tolist()
    assert ref["filter_bandwidth"] == 15.0 and ref["good_command_range"] == [-1.0, 1.0]


def test_figure_5_shows_the_command_beside_the_filtered_reference():
    fig = figure_state(_result(), 0)
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert labels[:2] == ["command r", "y_d (filtered)"]
