"""The controller's arithmetic along a trajectory (smcde.control.arithmetic), against the
compiled controller sample (bit for bit) and the independent controller of
tests/reference_controller.py, and the sliding recursion against one written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.control.arithmetic import RUNAWAY, law_along, sliding_recursion
from smcde.control.controller import controller_sample, scratch_size, state_size
from smcde.model.controller_inputs import controller_config, nominal_row
from smcde.scenario.controller_schema import COMPENSATIONS, LAWS

from ..reference_controller import ReferenceController

CASES = [(law, comp, kind) for law in LAWS for comp in COMPENSATIONS[law]
         for kind in ("sign", "sat", "tanh")]


def _problem(law, comp, kind):
    return smcde.resolve(smcde.scenario_from_dict({
        "plant": {"order": 3, "b": 2.0, "u_max": 4.0, "u_min": -3.0,
                  "f": "-a*x3 + 0.3*sin(x1)", "params": {"a": 1.5}},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": [9.0, 6.0, 1.0], "eta": 0.6, "k": 0.4, "m": [2.0, 3.0, 4.0],
                       "b_hat": 1.7, "params": {"a": 1.2}, "law": law, "compensation": comp,
                       "switching": kind, "boundary_layer": 0.2, "aux_threshold": 0.05},
        "simulation": {"t_final": 1.0, "sample_time": 0.002}}))


def _rows(problem, seed=3):
    rng = np.random.default_rng(seed)
    ks = np.arange(0, 400, 9)
    x = rng.normal(scale=0.6, size=(ks.size, 3))
    x[::5] = problem.yd[ks[::5], :3]  # on the reference: s = 0 exactly
    return (ks, ks * problem.sample_time, np.ascontiguousarray(problem.yd[ks]), x,
            rng.normal(scale=0.3, size=ks.size), rng.normal(scale=0.3, size=ks.size))


@pytest.mark.parametrize(("law", "comp", "kind"), CASES, ids=["-".join(c) for c in CASES])
def test_law_along_is_the_controller_sample(law, comp, kind):
    """Same states, lambda = 0: e, s, v equal the compiled sample's bit for bit and the
    reference controller's to rounding; without the reaching terms, the reference with
    eta = k1 = w = 0."""
    problem = _problem(law, comp, kind)
    config, row, n = controller_config(problem), nominal_row(problem), 3
    ks, t, yd, x, w, xi = _rows(problem)
    e, s, v = law_along(config, row, t, yd, x, w, xi, True)
    _, _, v_eq = law_along(config, row, t, yd, x, w, xi, False)
    ref, stack = ReferenceController(problem), np.empty(config.code.shape[0] + 1)
    for i, k in enumerate(ks):
        z = np.zeros(state_size(n))
        z[n], z[n + 1] = w[i], xi[i]
        got = controller_sample(config, row, t[i], problem.yd, int(k), x[i].copy(), z,
                                np.empty(n), np.empty(scratch_size(n, n)), stack)
        assert (e[i], s[i], v[i]) == got[:3]
        ref.lam, ref.w, ref.xi = np.zeros(n), w[i], xi[i]
        expected = ref.step(int(k), x[i])
        for name, value in (("e", e[i]), ("s", s[i]), ("v", v[i])):
            assert value == pytest.approx(expected[name], rel=1e-12, abs=1e-13), name
        ref.lam, ref.w, ref.xi, ref.eta = np.zeros(n), 0.0, xi[i], 0.0
        ref.gains["k1"] = 0.0
        assert v_eq[i] == pytest.approx(ref.step(int(k), x[i])["v"], rel=1e-12, abs=1e-13)
        ref.eta, ref.gains["k1"] = problem.scenario.controller.eta, row.k1


def _written_out(law, s0, pert, ts, eta, k, k1, k2, sw):
    s, w, sk, wk = [], [], s0, 0.0
    for p in pert:
        s.append(sk)
        w.append(wk)
        sg = 1.0 if sk > 0 else (-1.0 if sk < 0 else 0.0)
        if law == "smc":
            ds = -eta * sw(sk) - k * sk + p
        else:
            ds = -k1 * math.sqrt(abs(sk)) * sg + wk - k * sk + p
            wk -= ts * k2 * sg
        sk += ts * ds
        if not abs(sk) < RUNAWAY:
            sk = math.copysign(RUNAWAY, sk)
    return np.array(s), np.array(w)


@pytest.mark.parametrize(("law", "kind"), [("super-twisting", "sign"), ("smc", "sign"),
                                            ("smc", "tanh")])
def test_sliding_recursion_is_the_loop_written_out(law, kind):
    problem = _problem(law, COMPENSATIONS[law][0], kind)
    config, row = controller_config(problem), nominal_row(problem)
    pert = 0.5 * np.sin(np.arange(800) * 0.01)
    sw = {"sign": lambda r: float(np.sign(r)), "tanh": lambda r: math.tanh(r / 0.2)}[kind]
    for s0 in (0.7, -0.3, 0.0):
        s, w = sliding_recursion(config, row, s0, pert)
        s_ref, w_ref = _written_out(law, s0, pert, problem.sample_time, row.eta, row.k,
                                    row.k1, row.k2, sw)
        np.testing.assert_allclose(s, s_ref, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(w, w_ref, rtol=1e-13, atol=1e-15)
        if s0:  # s comes down towards 0: the recursion is the loop, not a copy of s0
            assert abs(s[-1]) < 0.25 * abs(s0)
    if law == "smc":
        assert not np.any(w)
