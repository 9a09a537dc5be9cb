"""The C export of a multi-input controller (smcde.export.c_channels) against simulate.

Every case is exported and compiled once, as one shared library (``cc -std=c99 -Wall
-Wextra -Werror -pedantic -O2``), and fed the states a short simulated run logged: u, v,
s, e and lambda must be the run's at every sample, bit for bit (the arm with its unknown
payload through both torque saturations; three channels of orders (2, 1, 3) with
asymmetric limits, u_min_2 > 0; one channel in the multi-input form). A B_hat that turns
singular gives a fault and the held u, never a NaN; bad readings are handled as the
stepping controller handles them. B_hat and f_hat of the C are checked against the arm's
mass matrix written here, and v against numpy's solve of B_hat v = w.
"""

from __future__ import annotations

import copy
import ctypes
import re
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

import smcde
from smcde.cli import main
from smcde.export.c_code import HEADER_NAME, c_source

from ..engine.test_channels_kernel import SINGLE, THREE, _one_channel
from .test_c_observers import CC, FLAGS

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


def _arm_data(t_final: float = 1.0) -> dict:
    data = tomllib.loads(ARM_FILE.read_text())
    data["simulation"]["t_final"] = t_final
    return data


def _arm():
    """The arm with a payload the controller does not know (link 2 of 1.3 kg, model 1 kg):
    both torques saturate in the first 0.64 s."""
    return smcde.scenario_from_dict(_arm_data()).with_values(
        {"plant.params.m2": 1.3, "controller.params": {"m2": 1.0}})


def _three():
    """Three channels of orders (2, 1, 3), B(x) coupled and state-dependent, B_hat != B;
    input 2 on [0.05, 2] (u = 0 is outside it), inputs 1 and 3 asymmetric."""
    data = copy.deepcopy(THREE)
    data["plant"]["u_min"] = [-1.0, 0.05, -2.0]
    data["plant"]["u_max"] = [1.5, 2.0, 2.0]
    data["simulation"]["t_final"] = 0.5
    return smcde.scenario_from_dict(data)


def _two(**controller):
    return smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 2], "b": [["1", "0.2"], ["0.1", "2"]],
                  "u_max": [1.0, 1.5], "u_min": [-0.5, -1.5], "x0": [0.0, 0.0, 0.0]},
        "reference": {"y_d": ["1", "sin(t)"]},
        "controller": {"eta": [0.5, 0.5], "c": [[1.0], [4.0, 1.0]], **controller},
        "simulation": {"t_final": 0.2}})


#: b_hat_22 = 0.3 - min(x1, 0.3) is 0 once y_1 passes 0.3: B_hat singular
SINGULAR = {"b_hat": [["1", "0"], ["0", "0.3 - min(x1, 0.3)"]]}
ONE = "f of x, t and a parameter, sat law, saturating"

#: name -> the scenario of a replayed run (None: the controller is driven by hand)
CASES = {"arm": _arm, "three": _three, "one": lambda: smcde.scenario_from_dict(
    _one_channel(SINGLE[ONE])), "singular": lambda: _two(**SINGULAR)}


def _state_type(nx: int, m: int):
    """ctypes layout of ``smcde_state`` for N states and m inputs (the header's)."""
    return type("State", (ctypes.Structure,), {"_fields_": [
        ("lambda_", ctypes.c_double * nx), ("k", ctypes.c_double),
        ("last_u", ctypes.c_double * m), ("last_v", ctypes.c_double * m),
        ("last_delta_u", ctypes.c_double * m), ("last_s", ctypes.c_double * m),
        ("last_e", ctypes.c_double * m), ("rcond", ctypes.c_double),
        ("good", ctypes.c_double * nx), ("good_u", ctypes.c_double * m),
        ("faults", ctypes.c_double)]})


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Every case's problem (and run) and its controller, all in one shared library."""
    folder = tmp_path_factory.mktemp("c-channels")
    cases, sources, texts = {}, [], {}
    for name, make in CASES.items():
        sc = make()
        run = smcde.simulate(sc) if name != "singular" else None
        problem = run.problem if run is not None else smcde.DiscreteController(sc).problem
        header, source = c_source(problem, prefix=name)
        texts[name] = header, source
        (folder / f"{name}.h").write_text(header)
        path = folder / f"{name}.c"
        path.write_text(source.replace(f'#include "{HEADER_NAME}"', f'#include "{name}.h"'))
        sources.append(str(path))
        cases[name] = (problem, run)
    (folder / "all.c").write_text("".join(f'#include "{s}"\n' for s in sources))
    lib = folder / "libchannels.so"
    done = subprocess.run([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib),
                           str(folder / "all.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib)), cases, texts


class Controller:
    """One C controller of the library, stepped as a caller does."""

    def __init__(self, lib, prefix: str, problem):
        sc = problem.scenario
        self.nx, self.m, self.ts = sc.states, sc.outputs, problem.sample_time
        self.state = _state_type(self.nx, self.m)()
        ctypes.memset(ctypes.byref(self.state), 0x7F, ctypes.sizeof(self.state))
        getattr(lib, f"{prefix}_init")(ctypes.byref(self.state))
        self._step = getattr(lib, f"{prefix}_step")
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p,
                               ctypes.c_void_p]
        self.lib, self.prefix = lib, prefix
        self._x = (ctypes.c_double * self.nx)()
        self._u = (ctypes.c_double * self.m)()

    def step(self, k: int, x) -> tuple[np.ndarray, int]:
        self._x[:] = [float(v) for v in x]
        fault = self._step(ctypes.byref(self.state), k * self.ts, self._x, self._u)
        return np.array(self._u[:]), fault

    def model(self, name: str, x, size: int) -> np.ndarray:
        """``{p}_f_hat`` or ``{p}_b_hat`` at (x, 0)."""
        call = getattr(self.lib, f"{self.prefix}_{name}")
        call.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        out = (ctypes.c_double * size)()
        self._x[:] = [float(v) for v in x]
        call(self._x, 0.0, out)
        return np.array(out[:])


def _replay(lib, prefix, run):
    c = Controller(lib, prefix, run.problem)
    out = {k: [] for k in ("u", "v", "s", "e", "delta_u", "lambda_", "rcond")}
    for k, x in enumerate(run.x):
        out["lambda_"].append(list(c.state.lambda_))  # logged before the sample, as the run
        u, fault = c.step(k, x)
        assert fault == 0
        out["u"].append(u)
        for name in ("v", "s", "e", "delta_u"):
            out[name].append(list(getattr(c.state, f"last_{name}")))
        out["rcond"].append(c.state.rcond)
    assert c.state.faults == 0 and c.state.k == len(run.t)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("name", ["arm", "three", "one"])
def test_the_c_controller_replays_the_run_bit_for_bit(library, name):
    lib, cases, _ = library
    problem, run = cases[name]
    got = _replay(lib, name, run)
    for key in ("u", "v", "s", "e", "delta_u", "lambda_"):
        np.testing.assert_array_equal(got[key], getattr(run, key), err_msg=key)
    assert np.all(got["rcond"] >= 1e-10)


def test_the_replayed_runs_saturate_every_input_and_not_everywhere(library):
    """The replays cross the saturations (else the limits could hide a law error): every
    input of the arm and of the three channels saturates, u_2 sits at u_min_2 = 0.05 > 0."""
    _, cases, _ = library
    for name in ("arm", "three"):
        run = cases[name][1]
        sc = run.scenario
        lo, hi = np.array(sc.u_min), np.array(sc.u_max)
        assert (((run.v > hi) | (run.v < lo)).any(axis=0)).all(), name
        assert (((run.u > lo) & (run.u < hi)).mean(axis=0) > 0.1).all(), name
    three = cases["three"][1]
    assert np.any(three.u[:, 1] == 0.05) and three.scenario.u_min[1] > 0


def test_one_channel_in_the_multi_input_form_gives_the_single_input_u(library):
    """m = 1 written in the multi-input form: its C (the multi-input text, a 1 x 1 solve)
    replays the single-input run of the same scenario bit for bit."""
    lib, cases, _ = library
    problem, run = cases["one"]
    single = smcde.simulate(smcde.scenario_from_dict(copy.deepcopy(SINGLE[ONE])))
    got = _replay(lib, "one", run)
    np.testing.assert_array_equal(got["u"][:, 0], single.u)
    np.testing.assert_array_equal(got["v"][:, 0], single.v)


def _arm_model(x, p):
    """f_hat and B_hat = M(q)^-1 of the two-link arm, from its mass matrix (written here)."""
    q1, w1, q2, w2 = x
    m11 = p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2 + 2 * p["l1"]
                                               * p["lc2"] * np.cos(q2)) + p["I1"] + p["I2"]
    m12 = p["m2"] * (p["lc2"] ** 2 + p["l1"] * p["lc2"] * np.cos(q2)) + p["I2"]
    m22 = p["m2"] * p["lc2"] ** 2 + p["I2"]
    h = p["m2"] * p["l1"] * p["lc2"] * np.sin(q2)
    n = np.array([-h * (2 * w1 * w2 + w2 ** 2) + (p["m1"] * p["lc1"] + p["m2"] * p["l1"])
                  * p["g"] * np.cos(q1) + p["m2"] * p["lc2"] * p["g"] * np.cos(q1 + q2),
                  h * w1 ** 2 + p["m2"] * p["lc2"] * p["g"] * np.cos(q1 + q2)])
    inverse = np.linalg.inv(np.array([[m11, m12], [m12, m22]]))
    return -inverse @ n, inverse


def _arm_law(x, lam, t, f_hat, b_hat, sc):
    """v of the law written here (Eq. 14 per joint, n_i = 2, sat switching), solved by
    numpy: w_i = -c_i1 e_i' + y_d_i'' + (A_i^2)[0, :] lambda_i - f_hat_i - eta_i sat(s_i /
    phi_i) - k_i s_i, with lambda_i1' = -m_i1 lambda_i1 + lambda_i2 (Eq. 11)."""
    y_d = [(0.5 * np.sin(t), 0.5 * np.cos(t), -0.5 * np.sin(t)),
           (0.5 * np.cos(t), -0.5 * np.sin(t), -0.5 * np.cos(t))]
    w = np.empty(2)
    for i in range(2):
        m1, m2 = sc.m[i]
        a = np.array([[-m1, 1.0], [0.0, -m2]])
        li = lam[2 * i:2 * i + 2]
        e = x[2 * i] - y_d[i][0] - li[0]
        de = x[2 * i + 1] - y_d[i][1] - (a @ li)[0]
        s = sc.c[i][0] * e + de
        w[i] = (-sc.c[i][0] * de + y_d[i][2] + (a @ a @ li)[0] - f_hat[i]
                - sc.eta[i] * np.clip(s / sc.boundary_layer[i], -1, 1) - sc.k[i] * s)
    return np.linalg.solve(b_hat, w)


def test_the_arm_model_and_the_law_against_the_mass_matrix_written_here(library):
    lib, cases, _ = library
    problem, run = cases["arm"]
    c = Controller(lib, "arm", problem)
    sc = run.scenario
    hat = {**sc.params, **sc.controller_params}
    assert hat["m2"] == 1.0 and sc.params["m2"] == 1.3
    for k in range(0, len(run.t), 37):
        f, b = _arm_model(run.x[k], hat)
        np.testing.assert_allclose(c.model("f_hat", run.x[k], 2), f, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.model("b_hat", run.x[k], 4).reshape(2, 2), b,
                                   rtol=1e-12)
        v = _arm_law(run.x[k], run.lambda_[k], run.t[k], f, b, sc)
        np.testing.assert_allclose(run.v[k], v, rtol=1e-9, atol=1e-9)


def test_a_singular_b_hat_is_a_fault_that_holds_u_never_a_nan(library):
    lib, cases, _ = library
    problem, _ = cases["singular"]
    c = Controller(lib, "singular", problem)
    py = smcde.DiscreteController(problem)
    x = np.zeros(3)
    first, fault = c.step(0, x)
    assert fault == 0
    lam = list(c.state.lambda_)
    x[0] = 0.5  # b_hat_22 = 0: singular
    held, fault = c.step(1, x)
    assert fault == 1 and c.state.faults == 1 and c.state.rcond < 1e-10
    np.testing.assert_array_equal(held, first)
    assert list(c.state.lambda_) == lam
    assert np.all(np.isnan(c.state.last_v[:]))
    x[0] = 0.1
    after, fault = c.step(2, x)
    assert fault == 0 and np.all(np.isfinite(after)) and c.state.faults == 1
    for k, xk in enumerate(([0.0] * 3, [0.5, 0.0, 0.0], [0.1, 0.0, 0.0])):  # the same as
        u = py.step(k * problem.sample_time, xk)                           # the Python one
        np.testing.assert_array_equal(u, (first, held, after)[k])
    assert py.faults == 1


def test_a_singular_b_hat_at_the_first_sample_returns_sat_of_zero(library):
    lib, cases, _ = library
    c = Controller(lib, "singular", cases["singular"][0])
    u, fault = c.step(0, [0.5, 0.0, 0.0])
    assert fault == 1
    np.testing.assert_array_equal(u, [0.0, 0.0])


def test_bad_readings_are_faults_handled_as_the_stepping_controller(library):
    """NaN, inf and 1e300 readings (also before any good one): the C and
    DiscreteController return the same u bit for bit, and count the same faults."""
    lib, cases, _ = library
    problem, run = cases["three"]
    c, py = Controller(lib, "three", problem), smcde.DiscreteController(problem)
    rng = np.random.default_rng(5)
    for k, x in enumerate(run.x[:200]):
        bad = x.copy()
        if k == 0:
            bad[[1, 4]] = np.nan, np.inf
        elif k % 17 == 3:
            bad[rng.integers(0, 6, size=2)] = rng.choice([np.nan, np.inf, -np.inf, 1e300])
        u_c, _ = c.step(k, bad)
        u_py = py.step(k * problem.sample_time, bad)
        np.testing.assert_array_equal(u_c, u_py)
        np.testing.assert_array_equal(np.array(c.state.lambda_[:]), py.state.lambda_)
        assert np.all(np.isfinite(u_c))
    assert c.state.faults == py.faults > 10


_READING = st.one_of(st.floats(-3.0, 3.0), st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([1e300, -1e300, np.nan, np.inf]))


@settings(max_examples=40, deadline=None)
@given(readings=st.lists(st.lists(_READING, min_size=6, max_size=6), min_size=1, max_size=6))
def test_property_any_readings_give_finite_u_within_the_limits(library, readings):
    """Whatever is read (NaN, inf, huge, far from the reference), the C returns a finite u
    within [u_min_j, u_max_j], the stepping controller's bit for bit, with its faults."""
    lib, cases, _ = library
    problem = cases["three"][0]
    c, py = Controller(lib, "three", problem), smcde.DiscreteController(problem)
    lo, hi = np.array(problem.scenario.u_min), np.array(problem.scenario.u_max)
    for k, x in enumerate(readings):
        u, _ = c.step(k, x)
        np.testing.assert_array_equal(u, py.step(k * problem.sample_time, x))
        assert np.all(np.isfinite(u)) and np.all((u >= lo) & (u <= hi))
    assert c.state.faults == py.faults


def test_the_header_names_the_inputs_and_outputs(library):
    _, cases, texts = library
    header, source = texts["three"]
    defines = dict(re.findall(r"#define (\w+) (\S+)", header))
    assert defines["THREE_INPUTS"] == defines["THREE_OUTPUTS"] == "3"
    assert defines["THREE_ORDER"] == defines["THREE_MEASURED"] == "6"
    assert (defines["THREE_U_MIN_2"], defines["THREE_U_MAX_2"]) == ("0.05", "2.0")
    assert defines["THREE_RCOND_MIN"] == "1e-10"
    assert re.search(r"int\s+three_step\(three_state \*s, double t, const double "
                     r"x\[THREE_MEASURED\],\s+double u\[THREE_INPUTS\]\);", header)
    for text in (header, source):  # no allocation, no mutable file-scope variables
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        assert not re.search(r"\b(malloc|calloc|realloc|free)\b", code)
        assert not re.search(r"^(?!static const |#|\s|\}).*=", code, re.M)
    assert re.search(r"^static const double three_u_min\[THREE_INPUTS\] = "
                     r"\{-1\.0, 0\.05, -2\.0\};", source, re.M)


def test_the_export_command_writes_and_replays_the_arm(tmp_path, capsys):
    arm = tmp_path / "arm.toml"
    data = _arm_data(0.3)
    arm.write_text(tomli_w.dumps(data))
    assert main(["export", "c", str(arm), "--out", str(tmp_path / "c"),
                 "--check-samples", "300"]) == 0
    out = capsys.readouterr().out
    assert "m = 2 inputs, orders 2, 2 (N = 4 states)" in out
    assert ("fed the first 300 of 301 samples of the simulated run (x_1..x_N), it returned "
            "the simulation's u_1..u_2 bit for bit at all 300") in out
    header, source = c_source(smcde.load_scenario(arm))
    assert (tmp_path / "c" / "smcde_controller.h").read_text() == header
    assert (tmp_path / "c" / "smcde_controller.c").read_text() == source


def test_single_input_export_is_unchanged_by_the_dispatch():
    """A single-input scenario still gets the single-input text (its step returns u)."""
    header, _ = c_source(smcde.load_scenario("liu-motor"))
    assert "double smcde_step(smcde_state *s, double t, const double x[SMCDE_ORDER]);" \
        in header
    assert "SMCDE_INPUTS" not in header


@pytest.mark.parametrize("table", ["sensor", "actuator"])
def test_the_export_command_refuses_a_sensor_in_one_line(tmp_path, capsys, table):
    """Full-state measurement only: [sensor] (and [actuator]) stay refused for m > 1."""
    arm = tmp_path / "arm.toml"
    data = _arm_data(0.3)
    data[table] = {"measured": "y"} if table == "sensor" else {"time_constant": 0.01}
    arm.write_text(tomli_w.dumps(data))
    assert main(["export", "c", str(arm), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"[{table}] is not built for multi-input scenarios yet" in err
