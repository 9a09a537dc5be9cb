"""A bad sample does not poison the deployed controller (DiscreteController and the C).

The rule, written here independently: a reading that is NaN, inf or beyond
+-simulation.state_limit is replaced by that channel's last good reading (y_d's value
before any), so a controller fed a bad reading at sample j equals one fed the held
value there; a sample whose result is not finite keeps the states and returns the last
u. Every u is finite and within the limits; faults counts the samples.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

import smcde
from smcde.export.c_code import SOURCE_NAME, export_c

from ..conftest import short

BAD = [math.nan, math.inf, -math.inf, 1e308, 2e6]  # the default state_limit here: 1e6 (scale 1)


def _readings(sc, count=300):
    run = smcde.simulate(sc.with_values({"simulation.t_final": (count - 1) * 1e-3}))
    return run, (run.measurement if run.measurement is not None else run.x)


def _drive(ctrl, readings):
    return np.array([ctrl.step(k * ctrl.sample_time, r) for k, r in enumerate(readings)])


SCENARIOS = {"full-state": short("liu-motor", 1.0),
             "encoder-ekf": short("liu-motor", 1.0, sensor__measured="y",
                                  sensor__noise_std=1e-3),
             "third-order-fd": short("third-order", 1.0, sensor__measured=[1, 2],
                                     sensor__quantization=1e-4,
                                     controller__observer="finite-difference")}


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("bad", BAD, ids=[repr(b) for b in BAD])
def test_a_bad_reading_is_the_held_reading(name, bad):
    sc = SCENARIOS[name]
    run, readings = _readings(sc)
    j, channel = 120, 0
    poisoned, held = readings.copy(), readings.copy()
    poisoned[j, channel] = bad
    held[j, channel] = readings[j - 1, channel]
    a, b = smcde.DiscreteController(run.problem), smcde.DiscreteController(run.problem)
    ua, ub = _drive(a, poisoned), _drive(b, held)
    np.testing.assert_array_equal(ua, ub)
    assert a.faults == 1 and b.faults == 0
    lo, hi = run.problem.plant.u_min, run.problem.plant.u_max
    assert np.isfinite(ua).all() and (ua >= lo).all() and (ua <= hi).all()
    # before the bad sample both are the simulation's controller
    np.testing.assert_array_equal(ua[:j], run.u[:j])


def test_a_bad_first_reading_uses_the_reference():
    sc = SCENARIOS["full-state"]
    run, readings = _readings(sc, 50)
    yd0 = run.problem.yd[0, :2]
    a, b = smcde.DiscreteController(run.problem), smcde.DiscreteController(run.problem)
    first = readings.copy()
    first[0] = [math.nan, math.nan]
    reference = readings.copy()
    reference[0] = yd0
    np.testing.assert_array_equal(_drive(a, first), _drive(b, reference))
    assert a.faults == 1


def test_a_result_that_is_not_finite_keeps_the_states_and_the_last_u():
    # b_hat = 5e-324: v = (...) / b_hat overflows to inf at the first sample
    sc = short("liu-motor", 0.01, controller__b_hat=5e-324)
    ctrl = smcde.DiscreteController(sc)
    u = [ctrl.step(k * ctrl.sample_time, [0.4, 0.0]) for k in range(5)]
    assert u == [0.0] * 5  # 0 is within [u_min, u_max]
    assert ctrl.faults == 5
    assert not ctrl.state.lambda_.any() and math.isnan(ctrl.state.v)


CC = shutil.which("cc") or shutil.which("gcc")


@pytest.mark.skipif(CC is None, reason="no C compiler")
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_c_controller_survives_what_the_python_one_survives(tmp_path, name):
    sc = SCENARIOS[name]
    run, readings = _readings(sc, 200)
    rng = np.random.default_rng(5)
    poisoned = readings.copy()
    for k in rng.choice(np.arange(1, 200), 12, replace=False):
        poisoned[k, rng.integers(poisoned.shape[1])] = BAD[rng.integers(len(BAD))]
    python = smcde.DiscreteController(run.problem)
    expected = _drive(python, poisoned)
    export_c(run.problem, tmp_path, prefix="ctl")
    lib = tmp_path / "libctl.so"
    done = subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                           "-ffp-contract=off", "-shared", "-fPIC", "-o", str(lib),
                           str(tmp_path / SOURCE_NAME), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    c = ctypes.CDLL(str(lib))
    state = ctypes.create_string_buffer(1 << 16)  # larger than the struct
    c.ctl_step.restype = ctypes.c_double
    c.ctl_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    c.ctl_faults.restype = ctypes.c_long
    c.ctl_init(state)
    m = poisoned.shape[1]
    got = []
    for k, reading in enumerate(poisoned):
        buf = (ctypes.c_double * m)(*reading)
        got.append(c.ctl_step(state, ctypes.c_double(k * 1e-3), buf))
    np.testing.assert_array_equal(np.array(got), expected)
    assert c.ctl_faults(state) == python.faults == 12
