"""Laws, compensators and the defaults of their gains (smcde.control.laws)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.control.laws import perturbation_rate, used_gains
from smcde.scenario.codes import GAIN_KEYS
from smcde.scenario.controller_schema import COMPENSATIONS, LAWS


def _data(**controller):
    return {"plant": {"order": 2, "b": 4.0, "u_max": 1.0, "disturbance": "0.5*sin(3*t)"},
            "reference": {"y_d": "sin(t)", "mu": 0.02},
            "controller": {"c": [6.0, 1.0], "eta": 0.8, "m": [4.0, 7.0], **controller},
            "simulation": {"t_final": 1.0, "sample_time": 0.002}}


def test_perturbation_rate_of_a_sine():
    t = np.arange(0.0, 3.0, 1e-4)
    assert perturbation_rate(0.5 * np.sin(3 * t), 1e-4) == pytest.approx(1.5, rel=1e-6)
    assert perturbation_rate(np.zeros(1), 1e-3) == 0.0


def test_super_twisting_gains_default_from_the_disturbance_rate(tmp_path):
    # d = 0.5 sin 3t: max |d'| = 1.5 > D = 0.5, so L = 1.5 (Levant: 1.5 sqrt L, 1.1 L)
    p = smcde.resolve(smcde.scenario_from_dict(_data(law="super-twisting")))
    g, src = p.controller.gains, p.controller.gain_sources
    assert g["k1"] == pytest.approx(1.5 * math.sqrt(1.5), rel=1e-5)
    assert g["k2"] == pytest.approx(1.1 * 1.5, rel=1e-5)
    assert g["antiwindup_gain"] == 0.0
    assert src["k1"].startswith("default: 1.5 sqrt(L)")
    # the scenario that ran has them written out, and reloads to the same run
    assert p.scenario.controller.k1 == g["k1"]
    path = tmp_path / "ran.toml"
    path.write_text(p.scenario.to_toml())
    again = smcde.resolve(smcde.load_scenario(path))
    assert again.controller.gains == g
    assert again.controller.gain_sources["k1"] == "controller.k1"


def test_disturbance_free_plant_gets_the_floor_L_1():
    data = _data(law="super-twisting")
    data["plant"]["disturbance"] = "0"
    g = smcde.resolve(smcde.scenario_from_dict(data)).controller.gains
    assert (g["k1"], g["k2"]) == (pytest.approx(1.5), pytest.approx(1.1))


def test_given_gains_win_and_name_their_key():
    p = smcde.resolve(smcde.scenario_from_dict(_data(
        law="super-twisting", compensation="back-calculation", k1=2.0, k2=3.0,
        antiwindup_gain=40.0)))
    assert {k: p.controller.gains[k] for k in ("k1", "k2", "antiwindup_gain")} == \
        {"k1": 2.0, "k2": 3.0, "antiwindup_gain": 40.0}
    assert p.controller.gain_sources["k2"] == "controller.k2"


def test_back_calculation_defaults_to_k2_over_the_input_span():
    # issue 19 point 3: k_aw = 1 / Ts wound w up after large initial errors; the default
    # is k2 / (|b_hat| (u_max - u_min)) (control/laws.py), here 1.1 L / (4 x 2)
    p = smcde.resolve(smcde.scenario_from_dict(_data(law="super-twisting",
                                                     compensation="back-calculation")))
    k2 = p.controller.gains["k2"]
    assert p.controller.gains["antiwindup_gain"] == pytest.approx(k2 / (4.0 * 2.0))
    assert p.controller.gain_sources["antiwindup_gain"] == \
        "default: k2 / (|b_hat| (u_max - u_min))"


def test_deadzone_and_chen_ge_ren_defaults():
    p = smcde.resolve(smcde.scenario_from_dict(_data(compensation="deadzone")))
    assert p.controller.gains["deadzone"] == pytest.approx(0.8 / 4.0)  # eta / |b_hat|
    assert p.scenario.controller.deadzone == pytest.approx(0.2)
    q = smcde.resolve(smcde.scenario_from_dict(_data(compensation="chen-ge-ren")))
    assert q.controller.gains["aux_gain"] == 4.0  # m_1
    assert q.controller.gains["aux_threshold"] == pytest.approx(6.0 * 0.02)  # c_1 mu
    assert q.scenario.controller.deadzone is None  # not used, not written


def test_super_twisting_needs_no_eta_and_smc_does():
    data = _data(law="super-twisting")
    del data["controller"]["eta"]
    assert smcde.scenario_from_dict(data).controller.eta == 0.0
    data["controller"]["law"] = "smc"
    with pytest.raises(smcde.ScenarioError, match="controller.eta: is required"):
        smcde.scenario_from_dict(data)


@pytest.mark.parametrize(("law", "comp"), [(law, comp) for law in LAWS
                                           for comp in COMPENSATIONS[law]])
def test_used_gains_are_written_and_the_run_reloads_bit_for_bit(tmp_path, law, comp):
    first = smcde.simulate(smcde.scenario_from_dict(_data(law=law, compensation=comp)))
    path = tmp_path / "scenario.toml"
    path.write_text(first.scenario.to_toml())
    again = smcde.simulate(smcde.load_scenario(path))
    for name in used_gains(law, comp):
        assert getattr(again.scenario.controller, name) is not None
    assert set(used_gains(law, comp)) <= set(GAIN_KEYS)
    for key in ("x", "u", "w", "xi", "lambda_"):
        np.testing.assert_array_equal(getattr(again, key), getattr(first, key), err_msg=key)
