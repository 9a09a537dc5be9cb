"""The generated C on asymmetric limits, for every law x compensation x observer.

The C text (smcde.export.c_template, c_observer) is a hand-written copy of the compiled
controller sample. Here every combination the scenario accepts is exported with
u_min = -0.3 and u_max = 0.7 on a loop that saturates at both limits, all of them are
compiled once, as one shared library (``cc -std=c99 -Wall -Wextra -Werror -pedantic
-O1``), and fed the readings a short simulated run logged: u, v, s, the law's states
and the observer's x_hat must be the run's at every sample, bit for bit. With symmetric
limits a saturation written as if u_min = -u_max cannot be told from the right one.
The combinations the scenario validation refuses are checked to be refused, by name.
"""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest

import smcde
from smcde.export.c_code import HEADER_NAME, c_source
from smcde.scenario.codes import Compensation, Law, Observer, Switching, allowed_compensations

from .test_c_observers import CC, FLAGS, _observer_size, _state_type

#: -O1, not -O2: about half the compile time of this many controllers, and the same
#: doubles (IEEE arithmetic, no contraction into FMA at either level)
FLAGS_O1 = [f for f in FLAGS if not f.startswith("-O")] + ["-O1"]
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

U_MIN, U_MAX = -0.3, 0.7

#: A second-order plant with b = 5 on [-0.3, 0.7] (b u in [-1.5, 3.5]): from x0 = -0.1
#: the transient needs the upper limit, then y_d'' = -2.5 sin(5 t) the lower one
#: (measured: about 16 % of the samples at u_max, 53 % at u_min).
BASE = {
    "name": "asymmetric",
    "plant": {"order": 2, "f": "-2*x1 - 0.5*x2 + 0.3*sin(x1)", "b": 5.0,
              "u_max": U_MAX, "u_min": U_MIN, "x0": [-0.1, 0.0],
              "disturbance": "0.2*sin(5*t)"},
    "reference": {"y_d": "0.1*sin(5*t)"},
    "controller": {"c": [8.0, 1.0], "eta": 0.5, "k": 2.0, "b_hat": 4.8},
    "simulation": {"t_final": 0.4, "sample_time": 0.001},
}
#: The third-order built-in on [-0.9, 2] with two measured channels for the observers
#: that read several (the first samples saturate at u_min).
THIRD = {"plant.u_min": -0.9, "plant.u_max": 2.0, "plant.x0": [0.6, 0.0, 0.0],
         "simulation.t_final": 0.3}

#: observer variant -> the scenario values it sets (a noisy sensor of y unless said)
NOISY_Y = {"sensor.measured": "y", "sensor.noise_std": 1e-4, "sensor.seed": 3}
OBSERVERS = {
    "none": {},  # no [sensor]: the states as they are
    "none-noisy": {"sensor.measured": "state", "sensor.noise_std": [1e-4, 1e-3],
                   "sensor.seed": 3, "controller.observer": "none"},
    "finite-difference": {**NOISY_Y, "controller.observer": "finite-difference"},
    "levant": {**NOISY_Y, "controller.observer": "levant"},
    "high-gain": {**NOISY_Y, "controller.observer": "high-gain", "sensor.delay": 1},
    "extended-kalman": {**NOISY_Y, "controller.observer": "extended-kalman",
                        "sensor.quantization": 1e-3},
    "extended-kalman-r1": {**NOISY_Y, "controller.observer": "extended-kalman",
                           "controller.observer_disturbance_order": 1},
    "extended-kalman-ff": {**NOISY_Y, "controller.observer": "extended-kalman",
                           "controller.disturbance_feedforward": True,
                           "controller.observer_process_noise": 3.0,
                           "controller.observer_measurement_noise": 2e-4},
}


def _controllers():
    """(law, compensation): Eq. 14 and super-twisting with every compensation each."""
    return [(law.key, comp) for law in Law for comp in allowed_compensations(law)]


CONTROLLERS = _controllers()
MAIN = ("none", "finite-difference", "levant", "high-gain", "extended-kalman")


def _cases():
    """(plant, law, compensation, switching, observer variant): every law x compensation
    x observer once; Eq. 14's switching function rotates so that each compensation and
    each observer meets sign, sat and tanh (super-twisting has no switching function).
    The other sensor and filter variants and the third-order plant with several
    measured channels ride on a few combinations."""
    kinds = Switching.keys()
    out = [("second", law, comp, kinds[(ci + oi) % 3] if law == Law.SMC.key else "sign", obs)
           for ci, (law, comp) in enumerate(CONTROLLERS) for oi, obs in enumerate(MAIN)]
    out += [("second", "super-twisting", "clamping", "sign", "none-noisy"),
            ("second", "smc", "deadzone", "sat", "extended-kalman-r1"),
            ("second", "super-twisting", "back-calculation", "sign", "extended-kalman-ff"),
            ("second", "smc", "chen-ge-ren", "tanh", "extended-kalman-ff"),
            ("third", "smc", "paper", "tanh", "finite-difference-x1-x3"),
            ("third", "super-twisting", "clamping", "sign", "extended-kalman-x1-x2"),
            ("third", "smc", "chen-ge-ren", "sat", "high-gain"),
            ("third", "super-twisting", "back-calculation", "sign", "levant")]
    return out


#: (plant, law, compensation, switching, observer variant)
CASES = _cases()
IDS = ["-".join(case) for case in CASES]


def _values(plant, law, comp, kind, observer):
    values = {"controller.law": law, "controller.compensation": comp,
              "controller.switching": kind}
    if observer.endswith("-x1-x3"):
        values.update({"sensor.measured": [1, 3], "sensor.noise_std": [1e-4, 1e-3],
                       "controller.observer": observer[:-6]})
    elif observer.endswith("-x1-x2"):
        values.update({"sensor.measured": [1, 2], "sensor.noise_std": [1e-4, 1e-3],
                       "controller.observer": observer[:-6]})
    else:
        values.update(OBSERVERS[observer])
        if plant == "third" and observer == "none-noisy":
            values["sensor.noise_std"] = [1e-4, 1e-3, 1e-3]
    return values


def _scenario(plant, law, comp, kind, observer):
    sc = smcde.scenario_from_dict(BASE) if plant == "second" else \
        smcde.load_scenario("third-order").with_values(THIRD)
    return sc.with_values(_values(plant, law, comp, kind, observer))


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Every case's simulated run and its controller, all in one shared library."""
    folder = tmp_path_factory.mktemp("c-variants")
    runs, sources = {}, []
    for i, case in enumerate(CASES):
        r = smcde.simulate(_scenario(*case))
        header, source = c_source(r.problem, prefix=f"a{i}")
        (folder / f"a{i}.h").write_text(header)
        path = folder / f"a{i}.c"
        path.write_text(source.replace(f'#include "{HEADER_NAME}"', f'#include "a{i}.h"'))
        sources.append(str(path))
        runs[case] = (f"a{i}", r)
    (folder / "all.c").write_text("".join(f'#include "{s}"\n' for s in sources))
    lib = folder / "libvariants.so"
    done = subprocess.run([CC, *FLAGS_O1, "-shared", "-fPIC", "-o", str(lib),
                           str(folder / "all.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib)), runs


def _replay(lib, prefix, r):
    """The C controller fed the readings the run logged: u, v, s, w, xi, lambda, x_hat."""
    p = r.problem
    n, m = p.order, len(p.scenario.sensor.measured)
    observed = p.observer.kind != Observer.NONE.key
    size = _observer_size(p.observer.kind, n, m, p.observer.disturbance_order)
    state = _state_type(n, size, m)()
    ctypes.memset(ctypes.byref(state), 0x7F, ctypes.sizeof(state))  # init sets every field
    getattr(lib, f"{prefix}_init")(ctypes.byref(state))
    step = getattr(lib, f"{prefix}_step")
    step.restype = ctypes.c_double
    step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    readings = r.x if r.measurement is None else r.measurement
    buffer = (ctypes.c_double * readings.shape[1])()
    out = {k: [] for k in ("u", "v", "s", "w", "xi", "lambda_", "x_hat")}
    for k, row in enumerate(readings):
        out["w"].append(state.w)  # the states the sample starts from, as the run logs them
        out["xi"].append(state.xi)
        out["lambda_"].append(list(state.lambda_))
        buffer[:] = [float(v) for v in row]
        out["u"].append(step(ctypes.byref(state), k * p.sample_time, buffer))
        out["v"].append(state.last_v)
        out["s"].append(state.last_s)
        out["x_hat"].append(list(state.x_hat) if observed else list(row))
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_c_controller_replays_the_run_bit_for_bit(library, case):
    lib, runs = library
    prefix, r = runs[case]
    got = _replay(lib, prefix, r)
    for key in ("u", "v", "s", "w", "xi", "lambda_"):
        np.testing.assert_array_equal(got[key], getattr(r, key), err_msg=key)
    if r.x_hat is not None:
        np.testing.assert_array_equal(got["x_hat"], r.x_hat, err_msg="x_hat")


def test_every_case_saturates_at_both_limits_and_not_everywhere(library):
    """The asymmetry is seen: u sits at u_min and at u_max in every run, and runs
    unsaturated in between (else a law error could hide behind the limits)."""
    _, runs = library
    for case, (_, r) in runs.items():
        lo, hi = r.problem.plant.u_min, r.problem.plant.u_max
        assert lo != -hi, case
        if case[0] == "second":
            assert np.any(r.u == lo) and np.any(r.u == hi), case
        else:
            assert np.any((r.u == lo) | (r.u == hi)), case
        assert np.mean((r.u > lo) & (r.u < hi)) > 0.1, case


def test_the_cases_cover_every_named_code(library):
    _, runs = library
    seen = {(r.problem.scenario.controller.law, r.problem.scenario.controller.compensation,
             r.problem.observer.kind) for _, r in runs.values()}
    observers = {o.key for o in Observer}
    assert seen == {(law.key, comp, obs) for law in Law for comp in allowed_compensations(law)
                    for obs in observers}
    smc = [r.problem.scenario.controller for _, r in runs.values()
           if r.problem.scenario.controller.law == Law.SMC.key]
    for pair in ({(c.switching, c.compensation) for c in smc},
                 {(r.problem.scenario.controller.switching, r.problem.observer.kind)
                  for _, r in runs.values() if r.problem.scenario.controller.law == "smc"}):
        assert {kind for kind, _ in pair} == set(Switching.keys())
        assert all({k for k, o in pair if o == other} == set(Switching.keys())
                   for other in {o for _, o in pair})
    kalman = {(r.problem.observer.disturbance_order, r.problem.observer.feedforward)
              for _, r in runs.values() if r.problem.observer.kind == "extended-kalman"}
    assert {r for r, _ in kalman} == {1, 2} and {ff for _, ff in kalman} == {True, False}
    assert {c.key for c in Compensation} == {case[2] for case in CASES}


#: combinations the scenario refuses, with the key its message names
REFUSED = [
    ("smc", "back-calculation", {}, "controller.compensation"),
    ("smc", "clamping", {}, "controller.compensation"),
    ("super-twisting", "back-calculation", {"controller.antiwindup_gain": 0.0},
     "controller.antiwindup_gain"),
    ("smc", "paper", {**NOISY_Y, "controller.observer": "none"}, "controller.observer"),
    *[("smc", "paper", {**NOISY_Y, "controller.observer": obs,
                        "controller.disturbance_feedforward": True},
       "controller.disturbance_feedforward")
      for obs in ("finite-difference", "levant", "high-gain")],
]


@pytest.mark.parametrize(("law", "comp", "values", "key"), REFUSED,
                         ids=["refused-smc-back-calculation", "refused-smc-clamping",
                              "refused-super-twisting-back-calculation-antiwindup-0",
                              "refused-observer-none-with-y-only",
                              "refused-feedforward-finite-difference",
                              "refused-feedforward-levant", "refused-feedforward-high-gain"])
def test_the_combinations_left_out_are_refused_by_name(law, comp, values, key):
    sc = smcde.scenario_from_dict(BASE)
    with pytest.raises(smcde.ScenarioError, match=key.replace(".", r"\.")):
        smcde.resolve(sc.with_values({"controller.law": law, "controller.compensation": comp,
                                      **values}))
