"""The FMU with reference.source = "command" (inputs command_1..) against simulate, by FMPy."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.export.fmu import write_fmu
from smcde.export.stepping import DiscreteController

from .fmu_helpers import Instance, needs_cc

pytest.importorskip("fmpy")

PLANT = {"order": 2, "f": "-x2 - 0.5*sin(x1)", "b": 2.0, "u_max": 4.0, "x0": [0.1, 0.0]}
VARIANTS = {
    "rate-paper": ({"rate_limit": 2.0}, {"compensation": "paper", "switching": "sat"}, None),
    "accel-high-gain": ({"accel_limit": 20.0, "command_min": -1.0, "command_max": 1.0},
                        {"observer": "high-gain", "switching": "tanh"},
                        {"measured": [1], "noise_std": [1e-4], "seed": 5}),
    # both blocks at the end of the state: the disturbance estimate's, then the filter's
    "implicit-estimate": ({"rate_limit": 2.0}, {"discretization": "implicit",
                                                "disturbance_estimate": "one-sample",
                                                "compensation": "paper"}, None),
}


def _scenario(name):
    reference, controller, sensor = VARIANTS[name]
    data = {"plant": PLANT,
            "reference": {"source": "command", "command": "0.6*sign(sin(5*t))",
                          "filter_bandwidth": 25.0, **reference},
            "controller": {"eta": 0.8, "c": [8.0, 1.0], **controller},
            "simulation": {"t_final": 0.5, "sample_time": 0.001}}
    if sensor:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("fmu_command")
    out = {}
    for name in VARIANTS:
        run = smcde.simulate(_scenario(name))
        out[name] = run, write_fmu(run.problem, root / name)
    return out


@needs_cc
@pytest.mark.parametrize("name", list(VARIANTS), ids=list(VARIANTS))
def test_fed_the_command_the_fmu_returns_simulate_u_to_the_bit(exported, name, tmp_path):
    run, fmu = exported[name]
    inst = Instance(fmu.path, tmp_path)
    readings = run.measurement if run.measurement is not None else run.x
    assert inst.inputs[-1] == "command_1" and len(inst.inputs) == readings.shape[1] + 1
    commands = run.problem.reference.commands
    u = inst.drive(np.column_stack([readings, commands]))
    np.testing.assert_array_equal(u, run.u)
    assert inst.get("faults") == 0 and inst.messages == []
    inst.close()


@needs_cc
def test_bad_commands_are_held_and_counted_as_in_python(exported, tmp_path):
    run, fmu = exported["accel-high-gain"]  # command range [-1, 1]
    inst, py = Instance(fmu.path, tmp_path), DiscreteController(run.problem)
    sent = np.sin(np.arange(200) * 0.05)
    sent[[0, 3, 90, 91]] = [np.nan, 2.0, -np.inf, np.nan]
    for k, r in enumerate(sent):
        y = 0.1 * np.sin(k * 0.01)
        assert inst.step([y, r]) == py.step(k * 0.001, [y], command=r)
    assert inst.get("faults") == py.faults == py.command_faults == 4
    inst.close()


def test_the_model_description_declares_the_command_input(exported):
    _, fmu = exported["rate-paper"]
    assert fmu.inputs == ("x_1", "x_2", "command_1")
