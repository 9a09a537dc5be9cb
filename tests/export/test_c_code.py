"""The generated C controller (smcde.export.c_code) against simulate.

Every variant is exported with its own prefix and all of them are compiled once per
session, as one translation unit, into one shared library (``cc -std=c99 -Wall
-Wextra -Werror -O2``), driven through ctypes: a replay of each logged run and a
closed loop with the simulation's own RK4 step (smcde.engine.integrate.rk4_hold).
"""

from __future__ import annotations

import argparse
import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest

import smcde
from smcde.engine.inputs import loop_inputs
from smcde.engine.integrate import rk4_hold
from smcde.export.c_code import HEADER_NAME, SOURCE_NAME, c_source, export_c
from smcde.scenario.controller_schema import COMPENSATIONS, SWITCHING
from smcde.scenario.program import CONST

BUILTIN = ("paper-motor", "paper-motor-feasible", "liu-motor", "third-order")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-pedantic"]  # the issue's, + ISO C
CC = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH: "
                                                 "the generated C cannot be compiled here")

#: A scenario beyond the built-ins: parameters in f, rationals, powers, min, abs, pi, e.
EXPRESSIONS = {
    "name": "expressions",
    "plant": {"order": 2, "b": 3.0, "u_max": 2.0, "x0": [0.3, 0.0],
              "f": "-a*x2 - k2*sin(x1)**2 + min(x2, 1)/4 + sqrt(1 + x1**2) - 1 "
                   "+ 0.1*x1*abs(x1)**1.5 + exp(-x1**2)/3 + atan2(x2, 2) - pi*x1/7",
              "params": {"a": 2.5, "k2": 0.7}, "disturbance": "0.2*cos(3*t)"},
    "reference": {"y_d": "0.5*sin(2*pi*t/3) + exp(-t)/3 + t**2/10 + cos(t)**3 - e"},
    "controller": {"eta": 0.5, "c": [3.0, 1.0], "m": [2.0, 2.0], "params": {"a": 2.4},
                   "switching": "tanh", "boundary_layer": 0.05},
    "simulation": {"t_final": 0.5},
}
FIRST_ORDER = {"name": "first-order", "plant": {"order": 1, "b": 2.0, "u_max": 0.6},
               "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5},
               "simulation": {"t_final": 0.5}}
#: Issue 19's case: a 4th-order chain, 10 001 samples, super-twisting with clamping
#: (saturated 8.6 % of the samples). With y_d^(2..4) printed from other doubles than the
#: simulation's table (15-digit coefficients, NumPy's functions), u differed in 9089 of
#: 10 001 samples (measured before the fix).
CHAIN4 = {"name": "chain4", "plant": {"order": 4, "f": "0", "b": 1.0, "u_max": 50.0,
                                      "x0": [0.2, 0.0, 0.0, 0.0]},
          "reference": {"y_d": "0.5*sin(1.3*t)"}, "controller": {"eta": 1.0},
          "simulation": {"t_final": 10.0}}


def _scenario(name, law, comp, switching, discretization="explicit", estimate="none",
              gain="1"):
    custom = {"expressions": EXPRESSIONS, "first-order": FIRST_ORDER, "chain4": CHAIN4}
    sc = smcde.scenario_from_dict(custom[name]) if name in custom else smcde.load_scenario(name)
    changes = {"simulation.t_final": 10.0 if name == "chain4" else 0.5, "controller.law": law,
               "controller.compensation": comp, "controller.switching": switching,
               "controller.discretization": discretization}
    if estimate != "none":  # the implicit law's disturbance estimate (and its alpha)
        changes.update({"controller.disturbance_estimate": estimate,
                        "controller.disturbance_estimate_gain": float(gain)})
    if sc.controller.b_hat == "estimate":
        changes["controller.b_hat"] = float(sc.plant.b) * 0.97
    return sc.with_values(changes)


def _variants():
    """Every built-in scenario x both laws x every compensation; the switching of Eq. 14
    rotates so that each scenario and each compensation meets sign, sat and tanh."""
    out = []
    for si, name in enumerate(BUILTIN):
        for ci, comp in enumerate(COMPENSATIONS["smc"]):
            out.append((name, "smc", comp, SWITCHING[(si + ci) % len(SWITCHING)]))
        out += [(name, "super-twisting", comp, "sign") for comp in COMPENSATIONS["super-twisting"]]
    out += [("expressions", "smc", "paper", "tanh"), ("expressions", "super-twisting",
                                                      "clamping", "sign"),
            ("first-order", "smc", "deadzone", "sat"), ("first-order", "super-twisting",
                                                        "back-calculation", "sign"),
            ("chain4", "super-twisting", "clamping", "sign")]
    # the implicit law (docs/implicit-law.md): every branch of its C, saturated
    out += [("paper-motor", "smc", "paper", "sign", "implicit"),
            ("paper-motor", "smc", "deadzone", "sat", "implicit"),
            ("liu-motor", "smc", "chen-ge-ren", "sign", "implicit"),
            ("paper-motor", "super-twisting", "clamping", "sign", "implicit"),
            ("first-order", "super-twisting", "back-calculation", "sign", "implicit"),
            ("expressions", "super-twisting", "chen-ge-ren", "sign", "implicit")]
    # with its one-sample disturbance estimate: every drive of its prediction, saturated
    out += [("paper-motor", "smc", "paper", "sign", "implicit", "one-sample"),
            ("paper-motor", "smc", "deadzone", "sat", "implicit", "one-sample", "0.5"),
            ("liu-motor", "smc", "none", "sign", "implicit", "one-sample"),
            ("expressions", "super-twisting", "clamping", "sign", "implicit", "one-sample",
             "0.3")]
    return out


VARIANTS = _variants()
IDS = ["-".join(v) for v in VARIANTS]


def _state_type(n, estimate=False):
    class State(ctypes.Structure):  # struct smcde_state of the header: plain doubles
        _fields_ = [("lambda_", ctypes.c_double * n), ("w", ctypes.c_double),
                    ("xi", ctypes.c_double), ("k", ctypes.c_double),
                    *[(f"last_{k}", ctypes.c_double) for k in ("u", "v", "s", "e", "delta_u")],
                    ("good", ctypes.c_double * n), ("good_u", ctypes.c_double),
                    ("faults", ctypes.c_double),
                    # controller.disturbance_estimate: d_k, s^_(k+1), primed
                    *([("est_d", ctypes.c_double), ("est_s", ctypes.c_double),
                       ("est_primed", ctypes.c_double)] if estimate else []),
                    # the last good reference of smcde_step_reference, its fault count
                    ("given", ctypes.c_double * (n + 1)), ("given_faults", ctypes.c_double)]
    return State


class CController:
    """One exported controller in the shared library."""

    def __init__(self, lib, prefix, n, estimate=False):
        self.n, self.state = n, _state_type(n, estimate)()
        self._step = getattr(lib, f"{prefix}_step")
        self._step.restype = ctypes.c_double
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        self._init = getattr(lib, f"{prefix}_init")
        self._reference = getattr(lib, f"{prefix}_reference")
        self.accessors = {}
        for name in ("last_v", "last_s", "last_u", "last_e", "last_delta_u", "w", "xi"):
            fn = getattr(lib, f"{prefix}_{name}")
            fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_void_p]
            self.accessors[name] = fn
        try:  # with controller.disturbance_estimate only
            self.estimate = getattr(lib, f"{prefix}_disturbance_estimate")
            self.estimate.restype, self.estimate.argtypes = ctypes.c_double, [ctypes.c_void_p]
        except AttributeError:
            self.estimate = None
        self._lambda = getattr(lib, f"{prefix}_lambda")
        self._lambda.restype = ctypes.c_double
        self._lambda.argtypes = [ctypes.c_void_p, ctypes.c_int]
        self._x = (ctypes.c_double * n)()
        self.reset()

    def reset(self):
        self._init(ctypes.byref(self.state))

    def step(self, t, x):
        self._x[:] = [float(v) for v in x]
        return self._step(ctypes.byref(self.state), float(t), self._x)

    def reference(self, t):
        out = (ctypes.c_double * (self.n + 1))()
        self._reference(ctypes.c_double(float(t)), out)
        return np.array(out[:])


def _compile(command):
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"{' '.join(command)} failed:\n{done.stderr}")


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """{variant: (simulate result, CController)}, every variant in one library."""
    if CC is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    root = tmp_path_factory.mktemp("c_export")
    results, lines = {}, []
    for i, variant in enumerate(VARIANTS):
        result = smcde.simulate(_scenario(*variant))
        export_c(result.problem, root / f"v{i}", prefix=f"v{i}")
        results[variant] = result
        lines.append(f'#include "v{i}/{SOURCE_NAME}"\n')
    (root / "all.c").write_text("".join(lines))
    lib = root / "libsmcde_variants.so"
    _compile([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), str(root / "all.c"), "-lm"])
    handle = ctypes.CDLL(str(lib))
    return {v: (results[v], CController(
        handle, f"v{i}", results[v].problem.order,
        results[v].problem.scenario.controller.disturbance_estimate != "none"))
        for i, v in enumerate(VARIANTS)}


def _replay(result, ctrl):
    ctrl.reset()
    out = {k: [] for k in ("u", "v", "s", "w", "xi", "lam", "yd")}
    for t, x in zip(result.t, result.x):
        st = ctrl.state
        out["lam"].append(list(st.lambda_))
        out["w"].append(st.w)
        out["xi"].append(st.xi)
        out["u"].append(ctrl.step(t, x))
        out["v"].append(ctrl.state.last_v)
        out["s"].append(ctrl.state.last_s)
        out["yd"].append(ctrl.reference(t))
    return {k: np.array(v) for k, v in out.items()}


@needs_cc
@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_replay_reproduces_every_sample(built, variant):
    """Fed the logged states, the C controller computes the simulation's doubles: y_d^(i)
    are the table's, and u, v, s and every state are equal at every sample."""
    result, ctrl = built[variant]
    got = _replay(result, ctrl)
    np.testing.assert_array_equal(got["yd"], result.problem.yd, err_msg="y_d^(0..n)")
    for key, logged in (("u", result.u), ("v", result.v), ("s", result.s), ("w", result.w),
                        ("xi", result.xi), ("lam", result.lambda_)):
        np.testing.assert_array_equal(got[key], logged, err_msg=key)


def test_the_variants_saturate_and_the_chain_is_the_issues():
    result = smcde.simulate(_scenario("chain4", "super-twisting", "clamping", "sign"))
    assert len(result.t) == 10001 and result.problem.order == 4
    assert 0.05 < np.mean(result.delta_u != 0) < 0.5


@needs_cc
def test_accessors_report_the_state(built):
    result, ctrl = built[("paper-motor", "super-twisting", "chen-ge-ren", "sign")]
    ctrl.reset()
    assert np.isnan(ctrl.accessors["last_v"](ctypes.byref(ctrl.state)))
    for t, x in zip(result.t[:50], result.x[:50]):
        u = ctrl.step(t, x)
    ref = ctrl.state
    get = {k: fn(ctypes.byref(ref)) for k, fn in ctrl.accessors.items()}
    assert get["last_u"] == u == ref.last_u and get["last_v"] == ref.last_v
    assert get["last_s"] == ref.last_s == result.s[49] and get["last_e"] == result.e[49]
    assert get["last_delta_u"] == result.delta_u[49]
    assert get["w"] == result.w[50] and get["xi"] == result.xi[50] and ref.k == 50.0
    assert ctrl._lambda(ctypes.byref(ref), 1) == ref.lambda_[1]


@needs_cc
def test_the_disturbance_estimate_accessor_is_the_stepping_controllers(built):
    """d_k through smcde_disturbance_estimate is the stepping controller's, bit for bit."""
    variant = ("paper-motor", "smc", "deadzone", "sat", "implicit", "one-sample", "0.5")
    result, ctrl = built[variant]
    stepper = smcde.DiscreteController(result.problem)
    ctrl.reset()
    got, want = [], []
    for t, x in zip(result.t[:200], result.x[:200]):
        ctrl.step(t, x)
        stepper.step(t, x)
        got.append(ctrl.estimate(ctypes.byref(ctrl.state)))
        assert got[-1] == ctrl.state.est_d and ctrl.state.est_primed == 1.0
        want.append(stepper.state.disturbance_estimate)
    np.testing.assert_array_equal(got, want)
    assert np.ptp(got) > 0  # it moved
    assert built[VARIANTS[0]][1].estimate is None  # only where the scenario has it
    assert smcde.DiscreteController(built[VARIANTS[0]][0].problem).state \
        .disturbance_estimate is None


def _closed_loop(problem, ctrl):
    """The C controller at each t_k and the simulation's RK4 step with d at the stage times."""
    sh, va = loop_inputs(problem)
    n, steps, ts = problem.order, sh.substeps, sh.ts
    h = ts / steps
    is_const = sh.code.shape[0] == 1 and sh.code[0, 0] == CONST
    f_const = sh.consts[sh.code[0, 1]] if is_const else 0.0
    stack = np.empty(sh.code.shape[0] + 1)
    scratch = [np.empty(n) for _ in range(5)]
    x = va.x0[0].copy()
    xs, us = [], []
    ctrl.reset()
    for k in range(len(problem.t)):
        xs.append(x.copy())
        u = ctrl.step(k * ts, x)
        us.append(u)
        if k < len(problem.t) - 1:
            rk4_hold(x, va.b[0] * u, sh.d_fine, 2 * k * steps, va.d_scale[0], steps, h, k * ts,
                     sh.code, sh.consts, va.p_true[0], is_const, f_const, stack, *scratch)
    return np.array(xs), np.array(us)


@needs_cc
@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_closed_loop_reproduces_the_simulation(built, variant):
    """The C controller in a loop with the simulation's RK4 step: the same trajectory,
    bit for bit (the same doubles at every sample, so no switching decision flips)."""
    result, ctrl = built[variant]
    x, u = _closed_loop(result.problem, ctrl)
    np.testing.assert_array_equal(u, result.u)
    np.testing.assert_array_equal(x, result.x)


# -- the source itself ---------------------------------------------------------------
def _file_scope(text):
    """(kind, text) of every declaration and function definition outside functions."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    text = re.sub(r"^[ \t]*#[^\n]*", " ", text, flags=re.M)
    found, current, depth, body = [], "", 0, None
    for ch in text:
        if body is not None:  # inside a function body
            body += ch
            depth += {"{": 1, "}": -1}.get(ch, 0)
            if depth == 0:
                found.append(("function", current.strip() + body))
                current, body = "", None
            continue
        if ch == "{" and depth == 0 and current.rstrip().endswith(")") and "=" not in current:
            body, depth = "{", 1
            continue
        current += ch
        depth += {"{": 1, "}": -1}.get(ch, 0)
        if ch == ";" and depth == 0:
            found.append(("declaration", " ".join(current.split())[:-1]))
            current = ""
    assert not current.strip(), f"unparsed text at file scope: {current!r}"
    return found


def _bad_globals(text):
    bad = []
    for kind, decl in _file_scope(text):
        if kind == "function":
            name = decl.split("(", 1)[0].split()[-1]
            bad += [f"static variable in {name}()" for _ in
                    re.finditer(r"\bstatic\b(?!\s+const\b)", decl.split("{", 1)[1])]
        elif not (decl.startswith(("static const ", "typedef "))
                  or re.fullmatch(r"struct \w+ \{.*\}", decl)
                  or (re.fullmatch(r"[A-Za-z_][\w *]*\(.*\)", decl) and "=" not in decl)):
            bad.append(decl)
    return bad


def test_the_global_checker_finds_non_const_globals():
    assert _bad_globals("static double hidden = 0.0;\nint counter;\nconst double ok = 1;\n"
                        "double f(double a) { static double keep; return a; }\n") == \
        ["static double hidden = 0.0", "int counter", "const double ok = 1",
         "static variable in f()"]


@pytest.mark.parametrize("variant", [v for v in VARIANTS if v[0] in ("expressions",
                                                                      "third-order")],
                         ids=lambda v: "-".join(v))
def test_source_has_no_allocation_and_no_mutable_globals(variant):
    problem = smcde.resolve(_scenario(*variant))
    header, source = c_source(problem)
    for name, text in ((HEADER_NAME, header), (SOURCE_NAME, source)):
        code = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
        assert not re.search(r"\b(malloc|calloc|realloc|free)\b", code), name
        assert re.findall(r"#include\s*(\S+)", code) == (
            [] if name == HEADER_NAME else ["<math.h>", f'"{HEADER_NAME}"'])
        assert _bad_globals(text) == [], name
    assert f"#define SMCDE_ORDER {problem.order} " in header
    assert "#define SMCDE_SAMPLE_TIME 0.001 " in header
    assert "typedef struct smcde_state smcde_state;" in header
    for line in ("void   smcde_init(smcde_state *s);",
                 "double smcde_step(smcde_state *s, double t, const double x[SMCDE_ORDER]);",
                 "double smcde_last_v(const smcde_state *s);",
                 "double smcde_last_s(const smcde_state *s);"):
        assert line in header


def test_b_hat_and_the_numbers_are_baked_in_exactly():
    sc = _scenario("paper-motor", "smc", "paper", "sign").with_values(
        {"controller.b_hat": 0.1 + 0.2})
    _, source = c_source(sc)
    assert "static const double smcde_b_hat = 0.30000000000000004;" in source
    assert "static const double smcde_eta = 10.5;" in source


def test_expressions_that_cannot_be_generated_are_refused():
    sc = smcde.scenario_from_dict({"plant": {"order": 1, "b": 2.0, "u_max": 1.0},
                                   "reference": {"y_d": "max(t, 0.2)"},
                                   "controller": {"eta": 0.5}})
    with pytest.raises(smcde.ScenarioError, match=r"reference.y_d \(its derivative 1\) = "
                                                  r"Heaviside\(t - 0.2\): Heaviside cannot be "
                                                  r"generated as C99.*must be smooth"):
        c_source(sc)
    with pytest.raises(smcde.ScenarioError, match="prefix = 'Bad-name': expected a lower-case"):
        c_source(_scenario("liu-motor", "smc", "paper", "sign"), prefix="Bad-name")


# -- the command line ----------------------------------------------------------------
def _cli(argv):
    from smcde.cli.export import add_export_parser, export_command
    parser = argparse.ArgumentParser(prog="smcde")
    add_export_parser(parser.add_subparsers(dest="command"))
    return export_command(parser.parse_args(argv))


@needs_cc
def test_cli_writes_both_files_that_compile_standalone(tmp_path, capsys):
    out = tmp_path / "motor"
    assert _cli(["export", "c", "liu-motor", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        sorted([HEADER_NAME, SOURCE_NAME])
    printed = capsys.readouterr().out
    assert f"wrote {out}/ ({HEADER_NAME}, {SOURCE_NAME})" in printed
    assert (out / HEADER_NAME).read_text() == c_source(smcde.load_scenario("liu-motor"))[0]
    _compile([CC, *FLAGS, "-c", "-o", str(tmp_path / "c.o"), str(out / SOURCE_NAME)])
    with pytest.raises(smcde.SmcdeError, match="folder is not empty"):
        _cli(["export", "c", "liu-motor", "--out", str(out)])
    assert _cli(["export", "c", "liu-motor", "--out", str(out), "--force"]) == 0


@needs_cc
def test_text_in_comments_cannot_break_the_c(tmp_path):
    # a trigraph (??/ is a backslash to C99: a -Wtrigraphs error under -Werror), a comment
    # end, a trailing backslash and control characters, in every text printed into comments
    hostile = "motor ??/ */ /* ??= \x1b[2J \\"
    data = _scenario("liu-motor", "smc", "paper", "sign").to_dict()
    sc = smcde.scenario_from_dict({**data, "name": hostile, "description": "ends ??/"})
    header, source = c_source(sc)
    for text in (header, source):
        comments = re.findall(r"/\*.*?\*/", text, flags=re.S)
        assert all("??" not in c and "\x1b" not in c for c in comments)
        assert all(c.count("/*") == 1 for c in comments)
    (tmp_path / HEADER_NAME).write_text(header)
    (tmp_path / SOURCE_NAME).write_text(source)
    _compile([CC, *FLAGS, "-Wtrigraphs", "-c", "-o", str(tmp_path / "c.o"),
              str(tmp_path / SOURCE_NAME)])
