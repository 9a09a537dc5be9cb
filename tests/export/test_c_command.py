"""The generated C with reference.source = "command": smcde_step(s, t, meas, command)
replays simulate bit for bit, and holds and counts bad commands as DiscreteController does."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

import smcde
from smcde.export.c_code import SOURCE_NAME, c_source, export_c
from smcde.export.stepping import DiscreteController

FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-pedantic"]
CC = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

PLANT = {"order": 2, "f": "-x2 - 0.5*sin(x1)", "b": 2.0, "u_max": 4.0, "x0": [0.1, 0.0]}
VARIANTS = {
    "linear-paper": ({}, {"compensation": "paper", "switching": "sat"}, None),
    "rate-super-twisting": ({"rate_limit": 2.0}, {"law": "super-twisting",
                                                  "compensation": "clamping"}, None),
    "accel-implicit": ({"accel_limit": 20.0}, {"discretization": "implicit"}, None),
    # both blocks at the end of the state: the disturbance estimate's, then the filter's
    "implicit-estimate": ({"rate_limit": 2.0}, {"discretization": "implicit",
                                                "disturbance_estimate": "one-sample",
                                                "compensation": "paper"}, None),
    "rate-accel-observer": ({"rate_limit": 1.5, "accel_limit": 20.0, "command_min": -1.0,
                             "command_max": 1.0},
                            {"observer": "high-gain", "switching": "tanh"},
                            {"measured": [1], "noise_std": [1e-4], "seed": 2}),
    # the filter's other C sums: order n + 1 = 2 in pairs, 5 in column order
    "order-1": ({"rate_limit": 2.0}, {"compensation": "paper"}, None),
    "order-4": ({}, {"compensation": "paper", "switching": "sat"}, None),
}
PLANTS = {"order-1": {"order": 1, "f": "-x1", "b": 2.0, "u_max": 4.0, "x0": [0.1]},
          "order-4": {"order": 4, "f": "-x4", "b": 2.0, "u_max": 40.0,
                      "x0": [0.1, 0.0, 0.0, 0.0]}}


def _scenario(name):
    reference, controller, sensor = VARIANTS[name]
    data = {"plant": PLANTS.get(name, PLANT),
            "reference": {"source": "command", "command": "0.6*sign(sin(5*t))",
                          "filter_bandwidth": 25.0, **reference},
            "controller": {"eta": 0.8, **controller},
            "simulation": {"t_final": 0.6, "sample_time": 0.001}}
    if sensor:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


class CCommanded:
    """One exported controller, its state an opaque buffer read through the accessors."""

    def __init__(self, lib, prefix, m):
        self.state = ctypes.create_string_buffer(8192)
        self._step = getattr(lib, f"{prefix}_step")
        self._step.restype = ctypes.c_double
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p,
                               ctypes.c_void_p]
        self._init = getattr(lib, f"{prefix}_init")
        self.get = {}
        for name in ("last_v", "last_s"):
            fn = getattr(lib, f"{prefix}_{name}")
            fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_void_p]
            self.get[name] = fn
        for name in ("faults", "command_faults"):
            fn = getattr(lib, f"{prefix}_{name}")
            fn.restype, fn.argtypes = ctypes.c_long, [ctypes.c_void_p]
            self.get[name] = fn
        self._next = getattr(lib, f"{prefix}_next_reference")
        self._next.restype, self._next.argtypes = ctypes.c_double, [ctypes.c_void_p,
                                                                     ctypes.c_int]
        self._meas = (ctypes.c_double * m)()
        self._command = (ctypes.c_double * 1)()
        self._init(self.state)

    def step(self, t, meas, command):
        self._meas[:] = [float(v) for v in meas]
        self._command[0] = float(command)
        return self._step(self.state, float(t), self._meas, self._command)

    def next_reference(self, n):
        return np.array([self._next(self.state, i) for i in range(n + 1)])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("c_command")
    results, lines = {}, []
    for i, name in enumerate(VARIANTS):
        result = smcde.simulate(_scenario(name))
        export_c(result.problem, root / f"v{i}", prefix=f"v{i}")
        results[name] = result
        lines.append(f'#include "v{i}/{SOURCE_NAME}"\n')
    (root / "all.c").write_text("".join(lines))
    lib = root / "libcommand.so"
    done = subprocess.run([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), str(root / "all.c"),
                           "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    handle = ctypes.CDLL(str(lib))
    return handle, results


@pytest.mark.parametrize("name", list(VARIANTS), ids=list(VARIANTS))
def test_fed_the_command_the_c_replays_simulate_bit_for_bit(built, name):
    handle, results = built
    result = results[name]
    prefix = f"v{list(VARIANTS).index(name)}"
    meas = result.measurement if result.measurement is not None else result.x
    ctrl = CCommanded(handle, prefix, meas.shape[1])
    n = result.problem.order
    commands = result.problem.reference.commands
    u, v, s, yd = [], [], [], [result.reference[0]]
    for k, t in enumerate(result.t):
        u.append(ctrl.step(t, meas[k], commands[k]))
        v.append(ctrl.get["last_v"](ctrl.state))
        s.append(ctrl.get["last_s"](ctrl.state))
        yd.append(ctrl.next_reference(n))
    np.testing.assert_array_equal(u, result.u)
    np.testing.assert_array_equal(v, result.v)
    np.testing.assert_array_equal(s, result.s)
    np.testing.assert_array_equal(np.array(yd[:-1]), result.reference)
    assert ctrl.get["faults"](ctrl.state) == 0


def test_bad_commands_are_held_and_counted_as_in_python(built):
    handle, results = built
    name = "rate-accel-observer"  # command range [-1, 1]
    prefix = f"v{list(VARIANTS).index(name)}"
    problem = results[name].problem
    ctrl, py = CCommanded(handle, prefix, 1), DiscreteController(problem)
    rng = np.random.default_rng(4)
    sent = rng.uniform(-1.0, 1.0, 300)
    sent[[0, 7, 50, 51, 120]] = [np.nan, np.inf, 1.5, -np.inf, np.nan]
    for k, r in enumerate(sent):
        y = [0.1 * np.sin(k * 0.01)]
        assert ctrl.step(k * 0.001, y, r) == py.step(k * 0.001, y, command=r)
    assert ctrl.get["command_faults"](ctrl.state) == py.command_faults == 5
    assert ctrl.get["faults"](ctrl.state) == py.faults == 5


def test_the_header_declares_the_command_input():
    header, source = c_source(_scenario("linear-paper"))
    assert "#define SMCDE_COMMANDS 1" in header
    assert ("double smcde_step(smcde_state *s, double t, const double x[SMCDE_ORDER], "
            "const double command[SMCDE_COMMANDS]);") in header
    # no y_d function (smcde_step_reference and smcde_reference_faults are the reference form)
    assert "smcde_reference(" not in header and "smcde_reference(" not in source
    expression, _ = c_source(smcde.load_scenario("paper-motor"))
    assert "SMCDE_COMMANDS" not in expression
    assert "double smcde_step(smcde_state *s, double t, const double x[SMCDE_ORDER]);" \
        in expression
