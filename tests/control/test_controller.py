"""The controller sample (Eqs. 2, 11, 14 and the laws' rules), against references here.

References: a hand computation of Eq. 14, the sliding dynamics s' = d - eta sw(s) - k s
that Eq. 14 is designed to give, and the independent controller of
tests/reference_controller.py for every law x compensation x switching function.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.control.controller import (
    controller_sample,
    scratch_size,
    switching,
    switching_array,
)
from smcde.model.controller_inputs import controller_config, first_sample, nominal_row
from smcde.scenario.codes import Switching
from smcde.scenario.controller_schema import COMPENSATIONS, LAWS

from ..reference_controller import ReferenceController


def sample(problem, k, x, z, yd=None):
    """controller_sample at sample k; returns (e, s, v, u, du) and the new states."""
    cfg = controller_config(problem)
    z = np.array(z, dtype=float)
    table = problem.yd if yd is None else np.array([yd], dtype=float)
    table.setflags(write=False)
    out = controller_sample(cfg, nominal_row(problem), k * problem.sample_time, table,
                            k if yd is None else 0, np.asarray(x, dtype=float), z,
                            np.empty(problem.order),
                            np.empty(scratch_size(problem.order, problem.order)),
                            np.empty(cfg.code.shape[0] + 1))
    return out, z


def test_eq14_matches_a_hand_computation_for_n_2():
    problem = smcde.resolve(smcde.load_scenario("paper-motor").with_values(
        {"controller.b_hat": 23.0}))
    x, y_d, lam = [0.1, 0.5], [0.0, 1.0, -0.2], [0.01, 0.03]
    (e, s, v, u, du), _ = sample(problem, 0, x, [*lam, 0.0, 0.0], yd=y_d)
    # Hand: A = [[-5, 1], [0, -5]]; lambda_1' = -5*0.01 + 0.03 = -0.02;
    # lambda_1'' = 25*0.01 - 10*0.03 = -0.05 (first row of A^2 is [25, -10]).
    e0, e1 = 0.1 - 0.0 - 0.01, 0.5 - 1.0 - (-0.02)
    s_hand = 10 * e0 + e1
    m_hand = -10 * e1 + (-0.2) + (-0.05) - 0.0 - 10.5 * math.copysign(1, s_hand)
    assert e == pytest.approx(e0, abs=1e-15)
    assert s == pytest.approx(s_hand, abs=1e-15)
    assert v == pytest.approx(m_hand / 23.0, rel=1e-14)
    assert (u, du) == (pytest.approx(max(min(v, 0.43), -0.43)), pytest.approx(u - v))


@pytest.mark.parametrize("n", [1, 2, 3, 4], ids=lambda n: f"n={n}")
def test_with_b_hat_equal_b_the_law_gives_s_dot_equal_d_minus_eta_sw(n):
    """Eq. 13 with Eq. 14 inserted: s' = d - eta sw(s) - k s when b_hat = b, f_hat = f.

    s' is computed here from its definition, sum c_i e^(i), with the plant's x_n'
    and the auxiliary system's lambda_1^(n) = (A^n)[0] lambda + b_hat (u - v), for an
    unsaturated and a saturated u.
    """
    rng = np.random.default_rng(n)
    c = np.poly(np.full(n - 1, -3.0))[::-1] if n > 1 else np.ones(1)
    m = rng.uniform(1, 4, n)
    problem = smcde.resolve(smcde.scenario_from_dict({
        "plant": {"order": n, "b": 2.5, "u_max": 1.0, "f": "-0.5*x1 + sin(t)"},
        "reference": {"y_d": "cos(t)"},
        "controller": {"eta": 0.8, "k": 1.5, "c": list(c), "m": list(m),
                       "switching": "tanh", "boundary_layer": 0.1},
        "simulation": {"t_final": 1.0}}))
    k = 300
    t = k * problem.sample_time
    x, lam = rng.normal(size=n), rng.normal(size=n) * 0.1
    y_d = [math.cos(t + i * math.pi / 2) for i in range(n + 1)]  # d^i/dt^i cos t
    (_, s, v, _, _), _ = sample(problem, k, x, [*lam, 0.0, 0.0], yd=y_d)
    a = np.diag(-m) + np.diag(np.ones(n - 1), 1)
    rows = np.array([np.linalg.matrix_power(a, i)[0] for i in range(n + 1)])
    for u in (v, float(np.clip(v, -0.01, 0.01))):
        d = 0.4
        xn_dot = -0.5 * x[0] + math.sin(t) + 2.5 * u + d
        x_dot = np.append(x[1:], xn_dot)
        lam1 = rows @ lam
        lam1[n] += 2.5 * (u - v)
        e_dot = x_dot - np.array(y_d[1:]) - lam1[1:]
        s_dot = float(c @ e_dot)
        expected = d - 0.8 * math.tanh(s / 0.1) - 1.5 * s
        assert s_dot == pytest.approx(expected, rel=1e-9, abs=1e-12)


CASES = [(law, comp, kind) for law in LAWS for comp in COMPENSATIONS[law]
         for kind in ("sign", "sat", "tanh")]


@pytest.mark.parametrize(("law", "comp", "kind"), CASES, ids=["-".join(c) for c in CASES])
def test_every_law_compensation_and_switching_follows_the_update_rules(law, comp, kind):
    """Random states and measurements, saturated and not: the compiled sample against
    the reference controller, output and every state after the sample."""
    problem = smcde.resolve(smcde.scenario_from_dict({
        "plant": {"order": 3, "b": 2.0, "u_max": 4.0, "u_min": -3.0,
                  "f": "-a*x3 + 0.3*sin(x1)", "params": {"a": 1.5}},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": [9.0, 6.0, 1.0], "eta": 0.6, "k": 0.4, "m": [2.0, 3.0, 4.0],
                       "b_hat": 1.7, "params": {"a": 1.2}, "law": law, "compensation": comp,
                       "switching": kind, "boundary_layer": 0.2, "aux_threshold": 0.05},
        "simulation": {"t_final": 1.0, "sample_time": 0.002}}))
    rng = np.random.default_rng(7)
    ref = ReferenceController(problem)
    saturated = 0
    for k in range(0, 400, 7):
        x = rng.normal(scale=0.6, size=3)
        z = np.concatenate([rng.normal(scale=0.05, size=3), rng.normal(scale=0.3, size=2)])
        ref.lam, ref.w, ref.xi = z[:3].copy(), z[3], z[4]
        expected = ref.step(k, x)
        (e, s, v, u, du), after = sample(problem, k, x, z)
        got = {"e": e, "s": s, "v": v, "u": u, "delta_u": du}
        for key, value in got.items():
            assert value == pytest.approx(expected[key], rel=1e-12, abs=1e-13), key
        np.testing.assert_allclose(after, ref.states, rtol=1e-12, atol=1e-13)
        saturated += du != 0
    assert 5 < saturated < 53  # both regimes are exercised (58 samples)


def test_first_sample_is_the_reference_at_x0():
    for name in ("third-order", "liu-motor"):
        problem = smcde.resolve(smcde.load_scenario(name))
        expected = ReferenceController(problem).step(0, problem.plant.x0)
        got = first_sample(problem)
        for key, value in zip(("e", "s", "v", "u", "delta_u"), got):
            assert value == pytest.approx(expected[key], rel=1e-12, abs=1e-14), (name, key)


def test_switching_functions():
    sign, sat, tanh = (int(k) for k in (Switching.SIGN, Switching.SAT, Switching.TANH))
    assert (switching(sign, 2.0, 0.1), switching(sign, -0.1, 0.1),
            switching(sign, 0.0, 0.1)) == (1.0, -1.0, 0.0)
    assert (switching(sat, 0.05, 0.1), switching(sat, 1.0, 0.1),
            switching(sat, -1.0, 0.1)) == (0.5, 1.0, -1.0)
    assert switching(tanh, 0.1, 0.1) == pytest.approx(math.tanh(1.0), rel=1e-15)
    s = np.linspace(-0.3, 0.3, 61)
    for kind in (sign, sat, tanh):  # the array form is the scalar one, entry by entry
        np.testing.assert_array_equal(switching_array(kind, s, 0.1),
                                      [switching(kind, v, 0.1) for v in s])
