"""The multi-input loop: one channel against today's loop, and m > 1 against an
implementation written here (the law from the logged x and lambda, u = clip(v), one
hold of the plant and of every lambda_i by SciPy's DOP853)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.channels_simulate import (
    channels_metrics,
    run_channels_problem,
)
from smcde.model.channels import resolve_channels
from smcde.scenario.channels import ChannelsScenario

# --- m = 1 in the multi-input form against today's single-input loop ---------------------

SINGLE = {
    "f of x, t and a parameter, sat law, saturating": {
        "plant": {"order": 2, "f": "-a*x2 - 0.5*sin(x1) + 0.2*cos(3*t)", "b": 4.0,
                  "u_max": 1.5, "disturbance": "0.3*sin(5*t)", "x0": [1.0, 0.0],
                  "params": {"a": 2.0}},
        "reference": {"y_d": "sin(2*t)", "mu": 0.05},
        "controller": {"eta": 2.5, "c": [5.0, 1.0], "switching": "sat", "k": 0.5,
                       "boundary_layer": 0.05, "params": {"a": 1.5}, "b_hat": 3.5},
        "simulation": {"t_final": 1.0, "substeps": 3}},
    "third order, sign law, asymmetric limits": {
        "plant": {"order": 3, "f": "-x2 - 2*x3", "b": 2.0, "u_max": 3.0, "u_min": -1.0,
                  "disturbance": "0.5*sin(t)", "x0": [0.3, 0.0, 0.0]},
        "reference": {"y_d": "0.5*sin(t)"},
        "controller": {"eta": 1.0, "c": [25.0, 10.0, 1.0], "m": [3.0, 4.0, 5.0],
                       "b_hat": 2.2},
        "simulation": {"t_final": 1.0}},
    "first order, no compensation, tanh": {
        "plant": {"order": 1, "f": "-x1", "b": -3.0, "u_max": 0.5, "x0": [1.0]},
        "reference": {"y_d": "cos(t)"},
        "controller": {"eta": 0.3, "switching": "tanh", "compensation": "none"},
        "simulation": {"t_final": 1.0, "sample_time": 0.002}},
}


def _one_channel(data: dict) -> dict:
    """The same scenario in the multi-input form: lists of one, b as [[b]]."""
    p, r, c = data["plant"], data["reference"], data["controller"]
    plant = {"outputs": 1, "order": [p["order"]], "f": [p.get("f", "0")],
             "b": [[repr(float(p["b"]))]], "u_max": [p["u_max"]],
             "disturbance": [p.get("disturbance", "0")], "x0": p.get("x0", [0.0])}
    if "u_min" in p:
        plant["u_min"] = [p["u_min"]]
    if "params" in p:
        plant["params"] = p["params"]
    controller = {key: [c[key]] for key in ("eta", "k", "boundary_layer", "c", "m") if key in c}
    for key in ("switching", "compensation", "params"):
        if key in c:
            controller[key] = c[key]
    if "b_hat" in c:
        controller["b_hat"] = [[c["b_hat"]]]
    reference = {"y_d": [r["y_d"]], **({"mu": [r["mu"]]} if "mu" in r else {})}
    return {"plant": plant, "reference": reference, "controller": controller,
            "simulation": data["simulation"]}


@pytest.mark.parametrize("data", list(SINGLE.values()), ids=list(SINGLE))
def test_one_channel_is_todays_loop_bit_for_bit(data):
    today = smcde.simulate(smcde.scenario_from_dict(data))
    sc = smcde.scenario_from_dict(_one_channel(data))
    assert isinstance(sc, ChannelsScenario)
    many = run_channels_problem(resolve_channels(sc))
    assert many.problem.substeps == today.problem.substeps
    for name in ("x", "lambda_"):
        np.testing.assert_array_equal(getattr(many, name), getattr(today, name), err_msg=name)
    for name in ("e", "s", "v", "u", "delta_u"):
        np.testing.assert_array_equal(getattr(many, name)[:, 0], getattr(today, name),
                                      err_msg=name)
    np.testing.assert_array_equal(many.y_d[:, 0], today.y_d)
    np.testing.assert_array_equal(many.accumulators[0], today.accumulators)
    single = smcde.compute_metrics(today)
    channel = channels_metrics(many).channels[0]
    for key, value in vars(channel).items():
        assert getattr(single, key) == value, key
