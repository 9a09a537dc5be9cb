"""The generated C's reference form: smcde_step_reference(s, t, meas, reference) takes
y_d^(0..n) from the caller, as DiscreteController.step(t, x, reference=...) does, bit for
bit, bad references held and counted alike (either reference source)."""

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

PLANT = {"order": 2, "f": "-x2 - 0.5*sin(x1)", "b": 2.0, "u_max": 4.0, "u_min": -3.0,
         "x0": [0.1, 0.0]}
EXPRESSION = {"y_d": "0.4*sin(3*t)"}
COMMAND = {"source": "command", "command": "0.6*sign(sin(5*t))", "filter_bandwidth": 25.0,
           "rate_limit": 2.0}
VARIANTS = {  # reference, controller, sensor
    "expression-paper": (EXPRESSION, {"compensation": "paper", "switching": "sat"}, None),
    "command-paper": (COMMAND, {"compensation": "paper", "switching": "sat"}, None),
    "command-super-twisting": (COMMAND, {"law": "super-twisting",
                                         "compensation": "clamping"}, None),
    "expression-implicit-observer": (EXPRESSION, {"discretization": "implicit",
                                                  "observer": "high-gain"},
                                     {"measured": [1], "noise_std": [1e-4], "seed": 3}),
}


def _scenario(name):
    reference, controller, sensor = VARIANTS[name]
    data = {"plant": PLANT, "reference": reference,
            "controller": {"eta": 0.8, **controller},
            "simulation": {"t_final": 0.4, "sample_time": 0.001}}
    if sensor:
        data["sensor"] = sensor
    return smcde.scenario_from_dict(data)


def _references(count):
    """y_d^(0..2) of 0.3 sin(4 t) + 0.1 at t_k, written here from its derivatives."""
    t = np.arange(count) * 0.001
    return np.column_stack([0.3 * np.sin(4 * t) + 0.1, 1.2 * np.cos(4 * t),
                            -4.8 * np.sin(4 * t)])


class CGiven:
    """One exported controller stepped through smcde_step_reference."""

    def __init__(self, lib, prefix, m):
        self.state = ctypes.create_string_buffer(8192)
        self._step = getattr(lib, f"{prefix}_step_reference")
        self._step.restype = ctypes.c_double
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p,
                               ctypes.c_void_p]
        self.get = {}
        for name in ("last_v", "last_s", "last_e"):
            fn = getattr(lib, f"{prefix}_{name}")
            fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_void_p]
            self.get[name] = fn
        for name in ("faults", "reference_faults"):
            fn = getattr(lib, f"{prefix}_{name}")
            fn.restype, fn.argtypes = ctypes.c_long, [ctypes.c_void_p]
            self.get[name] = fn
        self._next = getattr(lib, f"{prefix}_next_reference", None)
        if self._next is not None:
            self._next.restype = ctypes.c_double
            self._next.argtypes = [ctypes.c_void_p, ctypes.c_int]
        self._meas = (ctypes.c_double * m)()
        self._reference = (ctypes.c_double * 3)()
        init = getattr(lib, f"{prefix}_init")
        init.argtypes = [ctypes.c_void_p]
        init(self.state)

    def step(self, t, meas, reference):
        self._meas[:] = [float(v) for v in meas]
        self._reference[:] = [float(v) for v in reference]
        return self._step(self.state, float(t), self._meas, self._reference)

    def value(self, name):
        return self.get[name](self.state)

    def filter_state(self):
        return [self._next(self.state, i) for i in range(3)]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Every variant exported with its own prefix, compiled once with -Werror."""
    root = tmp_path_factory.mktemp("c_reference")
    problems, lines = {}, []
    for i, name in enumerate(VARIANTS):
        problems[name] = smcde.resolve(_scenario(name))
        export_c(problems[name], root / f"v{i}", prefix=f"v{i}")
        lines.append(f'#include "v{i}/{SOURCE_NAME}"\n')
    (root / "all.c").write_text("".join(lines))
    lib = root / "libreference.so"
    done = subprocess.run([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib),
                           str(root / "all.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib)), problems


def _pair(built, name):
    handle, problems = built
    problem = problems[name]
    m = len(problem.scenario.sensor.measured)
    return CGiven(handle, f"v{list(VARIANTS).index(name)}", m), DiscreteController(problem), m


@pytest.mark.parametrize("name", list(VARIANTS), ids=list(VARIANTS))
def test_given_references_the_c_steps_as_discrete_controller_bit_for_bit(built, name):
    c, py, m = _pair(built, name)
    references = _references(300)
    y = 0.0
    for k, ref in enumerate(references):
        meas = [y, 0.5 * y][:m]
        u = c.step(k * 0.001, meas, ref)
        assert u == py.step(k * 0.001, meas, reference=ref), k
        state = py.state
        assert (c.value("last_v"), c.value("last_s"), c.value("last_e")) == \
            (state.v, state.s, state.e), k
        y += 0.001 * (u - y)  # a plant of the caller's, for readings that move
    assert c.value("faults") == py.faults == 0
    assert c.value("reference_faults") == py.reference_faults == 0


def test_the_c_reference_form_replays_simulate_of_the_y_d_scenario(built):
    c, _, _ = _pair(built, "expression-paper")
    result = smcde.simulate(_scenario("expression-paper"))
    u = [c.step(t, result.x[k], result.reference[k]) for k, t in enumerate(result.t)]
    np.testing.assert_array_equal(u, result.u)


def test_with_a_command_scenario_the_filter_neither_runs_nor_moves(built):
    c, _, _ = _pair(built, "command-paper")
    for k, ref in enumerate(_references(20)):
        c.step(k * 0.001, [0.0, 0.0], ref)
    assert c.filter_state() == [0.0, 0.0, 0.0]  # as smcde_init left it


def test_bad_references_are_held_and_counted_as_in_python(built):
    c, py, _ = _pair(built, "command-super-twisting")
    references = _references(200)
    references[0, 1] = np.nan  # before any good reference: zeros
    references[[5, 6], 0] = np.inf
    references[40, 2] = -np.inf
    references[90] = np.nan
    for k, ref in enumerate(references):
        meas = [0.05 * np.sin(0.02 * k), 0.0]
        if k in (6, 120):
            meas[1] = np.nan  # a bad reading in the same sample, and alone
        assert c.step(k * 0.001, meas, ref) == py.step(k * 0.001, meas, reference=ref), k
        assert c.value("last_v") == py.state.v, k
    assert c.value("reference_faults") == py.reference_faults == 5
    assert c.value("faults") == py.faults == 6


def test_the_header_declares_the_reference_form():
    for name in ("expression-paper", "command-paper"):
        header, source = c_source(_scenario(name))
        assert "#define SMCDE_REFERENCE_SIZE (SMCDE_ORDER + 1)" in header
        assert "const double reference[SMCDE_REFERENCE_SIZE]); /* y_d^(0..n) given */" in header
        assert "long   smcde_reference_faults(const smcde_state *s);" in header
        assert "double smcde_step_reference(smcde_state *s, double t" in source
