"""The sliding surface (Eq. 2) and the control law (Eq. 14) at single samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.model.control_law import Controller, switching_function


def test_law_matches_a_hand_computation_for_n_2():
    ctrl = Controller.from_scenario(smcde.load_scenario("paper-motor"), b_hat=23.0)
    x, y_d, lam = [0.1, 0.5], [0.0, 1.0, -0.2], [0.01, 0.03]
    e, s, v = ctrl.control(0.0, x, y_d, lam)
    # Hand: A = [[-5, 1], [0, -5]]; lambda_1' = -5*0.01 + 0.03 = -0.02;
    # lambda_1'' = 25*0.01 - 10*0.03 = -0.05 (first row of A^2 is [25, -10]).
    e0, e1 = 0.1 - 0.0 - 0.01, 0.5 - 1.0 - (-0.02)
    s_hand = 10 * e0 + e1
    m_hand = -10 * e1 + (-0.2) + (-0.05) - 0.0 - 10.5 * math.copysign(1, s_hand)
    assert e == pytest.approx(e0, abs=1e-15)
    assert s == pytest.approx(s_hand, abs=1e-15)
    assert v == pytest.approx(m_hand / 23.0, rel=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3, 4], ids=lambda n: f"n={n}")
def test_with_b_hat_equal_b_the_law_gives_s_dot_equal_d_minus_eta_sw(n):
    """Eq. 13 with Eq. 14 inserted: s' = d - eta sw(s) - k s when b_hat = b, f_hat = f.

    s' is computed here from its definition, sum c_i e^(i), with the plant's x_n'
    and the auxiliary system's lambda_1^(n) = (A^n)[0] lambda + b_hat (u - v), for an
    unsaturated and a saturated u.
    """
    rng = np.random.default_rng(n)
    c = np.poly(np.full(n - 1, -3.0))[::-1] if n > 1 else np.ones(1)
    data = {
        "plant": {"order": n, "b": 2.5, "u_max": 1.0, "f": "-0.5*x1 + sin(t)"},
        "reference": {"y_d": "cos(t)"},
        "controller": {"eta": 0.8, "k": 1.5, "c": list(c), "m": list(rng.uniform(1, 4, n)),
                       "switching": "tanh", "boundary_layer": 0.1},
    }
    sc = smcde.scenario_from_dict(data)
    ctrl = Controller.from_scenario(sc)
    t = 0.3
    x, lam = rng.normal(size=n), rng.normal(size=n) * 0.1
    y_d = [math.cos(t + i * math.pi / 2) for i in range(n + 1)]  # d^i/dt^i cos t
    _, s, v = ctrl.control(t, x, y_d, lam)
    for u in (v, float(np.clip(v, -0.01, 0.01))):
        d = 0.4
        xn_dot = -0.5 * x[0] + math.sin(t) + 2.5 * u + d
        x_dot = np.append(x[1:], xn_dot)
        lam1 = ctrl.rows @ lam
        lam1[n] += 2.5 * (u - v)
        e_dot = x_dot - np.array(y_d[1:]) - lam1[1:]
        s_dot = float(c @ e_dot)
        expected = d - 0.8 * math.tanh(s / 0.1) - 1.5 * s
        assert s_dot == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_switching_functions():
    sign, sat, tanh = (switching_function(k, 0.1) for k in ("sign", "sat", "tanh"))
    assert (sign(2.0), sign(-0.1), sign(0.0)) == (1, -1, 0)
    assert (sat(0.05), sat(1.0), sat(-1.0)) == (0.5, 1.0, -1.0)
    assert tanh(0.1) == pytest.approx(math.tanh(1.0))
    with pytest.raises(ValueError, match="controller.switching"):
        switching_function("smooth", 0.1)
