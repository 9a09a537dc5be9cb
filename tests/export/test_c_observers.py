"""The generated C with an observer: compiled with -Werror, fed the measurements a noisy
run logged, it returns that run's u and x_hat bit for bit, for every observer."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

import smcde
from smcde.export.c_code import HEADER_NAME, c_source

CC = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-pedantic"]
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

#: (name, scenario, sensor, observer)
CASES = [
    ("fd", "liu-motor", {"measured": "y", "noise_std": 1e-3}, "finite-difference"),
    ("fd3", "third-order", {"measured": [1, 3], "quantization": 1e-3}, "finite-difference"),
    ("levant", "liu-motor", {"measured": "y", "noise_std": 1e-4}, "levant"),
    ("hg", "liu-motor", {"measured": "y", "noise_std": 1e-3, "delay": 2}, "high-gain"),
    ("hg3", "third-order", {"measured": "y", "quantization": 1e-4}, "high-gain"),
    ("ekf", "liu-motor", {"measured": "y", "noise_std": 5e-3,
                          "quantization": 2 * np.pi / 2048}, "extended-kalman"),
    ("ekf3", "third-order", {"measured": [1, 2], "noise_std": [1e-3, 1e-2]}, "extended-kalman"),
]
#: Kalman filter settings of some cases (disturbance order r, d_hat in the law, the
#: boundary layer left out so that the noise widens it)
SETTINGS = {"ekf": {"controller.disturbance_feedforward": True},
            "ekf1": {"controller.observer_disturbance_order": 1},
            "ekf1ff": {"controller.observer_disturbance_order": 1,
                       "controller.disturbance_feedforward": True}}
CASES += [("ekf1", "liu-motor", {"measured": "y", "noise_std": 5e-3}, "extended-kalman"),
          ("ekf1ff", "third-order", {"measured": [1, 2], "noise_std": [1e-3, 1e-2]},
           "extended-kalman")]


def _scenario(name, sensor, observer, settings=None):
    # plants with f a program only (one compiled loop with observers for every case);
    # liu-motor's limit lowered so that the input saturates
    sc = smcde.load_scenario(name)
    values = {"simulation.t_final": 0.5, "controller.observer": observer,
              **{f"sensor.{k}": v for k, v in sensor.items()}, **(settings or {})}
    if name == "liu-motor":
        values["plant.u_max"] = 0.08
    if sc.controller.b_hat == "estimate":
        values["controller.b_hat"] = float(sc.plant.b) * 0.97
    return sc.with_values(values)


def _state_type(n, observer_size, m):
    fields = [("lambda_", ctypes.c_double * n), ("w", ctypes.c_double),
              ("xi", ctypes.c_double), ("k", ctypes.c_double),
              *[(f"last_{k}", ctypes.c_double) for k in ("u", "v", "s", "e", "delta_u")],
              ("good", ctypes.c_double * m), ("good_u", ctypes.c_double),
              ("faults", ctypes.c_double)]
    if observer_size is not None:
        fields += [("u_prev", ctypes.c_double), ("count", ctypes.c_double),
                   ("obs", ctypes.c_double * observer_size), ("x_hat", ctypes.c_double * n)]
    # the last good reference of smcde_step_reference, its fault count
    fields += [("given", ctypes.c_double * (n + 1)), ("given_faults", ctypes.c_double)]

    class State(ctypes.Structure):
        _fields_ = fields
    return State


def _observer_size(kind, n, m, order):
    big = n + order  # the Kalman filter's state: x, d (and d' for r = 2)
    return {"none": None, "finite-difference": n * m,
            "extended-kalman": big * big + big}.get(kind, n)


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Every case's controller in one shared library, and its simulated run."""
    folder = tmp_path_factory.mktemp("c-observers")
    runs, sources = {}, []
    for name, scenario, sensor, observer in CASES:
        r = smcde.simulate(_scenario(scenario, sensor, observer, SETTINGS.get(name)))
        header, source = c_source(r.problem, prefix=f"o_{name}")
        (folder / f"o_{name}.h").write_text(header)
        path = folder / f"o_{name}.c"
        path.write_text(source.replace(f'#include "{HEADER_NAME}"', f'#include "o_{name}.h"'))
        sources.append(str(path))
        runs[name] = r
    lib = folder / "libobservers.so"
    done = subprocess.run([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), *sources, "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib)), runs


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_the_c_observer_replays_the_run_bit_for_bit(library, case):
    lib, runs = library
    name = case[0]
    r = runs[name]
    n, m = r.problem.order, len(r.problem.scenario.sensor.measured)
    state = _state_type(n, _observer_size(r.problem.observer.kind, n, m,
                                          r.problem.observer.disturbance_order), m)()
    # a struct that starts as garbage (a stack variable): init must set every state
    ctypes.memset(ctypes.byref(state), 0x7F, ctypes.sizeof(state))
    getattr(lib, f"o_{name}_init")(ctypes.byref(state))
    step = getattr(lib, f"o_{name}_step")
    step.restype = ctypes.c_double
    step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    meas = (ctypes.c_double * m)()
    ts = r.problem.sample_time
    u, xhat = [], []
    for k, row in enumerate(r.measurement):
        meas[:] = [float(v) for v in row]
        u.append(step(ctypes.byref(state), k * ts, meas))
        xhat.append(list(state.x_hat) if hasattr(state, "x_hat") else list(row))
    np.testing.assert_array_equal(u, r.u)
    np.testing.assert_array_equal(np.array(xhat), r.x_hat)


def test_the_cases_exercise_saturation_and_every_observer(library):
    _, runs = library
    assert np.any(runs["ekf"].delta_u != 0) and np.any(runs["hg"].delta_u != 0)
    assert {r.problem.observer.kind for r in runs.values()} == {
        "finite-difference", "levant", "high-gain", "extended-kalman"}


def test_the_header_names_the_measured_channels_and_the_limits():
    r = smcde.simulate(_scenario("third-order", {"measured": [1, 3], "quantization": 1e-3},
                                 "finite-difference"))
    header, _ = c_source(r.problem)
    assert "#define SMCDE_MEASURED 2" in header and "x_1, x_3" in header
    assert f"#define SMCDE_U_MIN {r.problem.plant.u_min!r}" in header
    assert "double smcde_step(smcde_state *s, double t, const double meas[SMCDE_MEASURED])" \
        in header
