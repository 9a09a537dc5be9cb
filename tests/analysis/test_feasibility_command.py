"""Feasibility with reference.source = "command": it speaks of the filtered reference and
says what it assumes of a command sent at run time."""

from __future__ import annotations

import numpy as np

import smcde


def test_the_verdict_names_the_filter_and_the_command_it_assumed():
    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-x2", "b": 2.0, "u_max": 5.0},
        "reference": {"source": "command", "command": "0.4*sign(sin(2*t))",
                      "filter_bandwidth": 12.0, "rate_limit": 1.5},
        "controller": {"eta": 0.5, "c": [10.0, 1.0], "switching": "sat"},
        "simulation": {"t_final": 2.0}})
    report = smcde.feasibility(sc)
    problem = smcde.resolve(sc)
    text = report.verdict
    assert "y_d is the reference filter's output (order 3, every pole at -12 rad/s, rate " \
           "limit 1.5)" in text
    assert "the commands within [-0.4, 0.4]" in text
    peak = np.max(np.abs(problem.yd[:, 1]))
    assert peak <= 1.5 * 1.01  # the rate limit, through the filter
    assert f"|y_d^(1)| <= {peak:.4g}" in text
    plain = smcde.feasibility(smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-x2", "b": 2.0, "u_max": 5.0},
        "reference": {"y_d": "0.4*sin(2*t)"}, "controller": {"eta": 0.5},
        "simulation": {"t_final": 2.0}}))
    assert "reference filter" not in plain.verdict
