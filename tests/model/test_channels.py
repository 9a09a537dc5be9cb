"""The resolved multi-input problem: RK4 steps from the stiffness under a held u, the
tables, the programs."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.model.channels import resolve_channels


def _scenario(**plant) -> smcde.scenario.channels.ChannelsScenario:
    data = {"plant": {"outputs": 2, "order": [1, 2], "b": [["1", "0"], ["0", "1"]],
                      "u_max": [1.0, 1.0], **plant},
            "reference": {"y_d": ["0", "sin(t)"]}, "controller": {"eta": [0.5, 0.5]},
            "simulation": {"t_final": 0.1}}
    return smcde.scenario_from_dict(data)


def test_auto_substeps_follow_the_fastest_mode():
    # x1' = -3000 x1: rho = 3000 1/s, h rho <= 0.25 needs 12 steps of Ts = 1 ms
    problem = resolve_channels(_scenario(f=["-3000*x1", "0"]))
    assert problem.stiffness.spectral_radius == pytest.approx(3000.0)
    assert problem.substeps == 12


def test_a_state_dependent_b_counts_with_u_at_the_limits():
    # d/dx1 of b11(x) u1 = 4000 x1 u1 at x1 = x0 = 1, u1 = +-1: rho = 4000
    problem = resolve_channels(_scenario(b=[["1 + 2000*x1**2", "0"], ["0", "1"]],
                                         x0=[1.0, 0.0, 0.0]))
    assert problem.stiffness.spectral_radius == pytest.approx(4000.0)
    assert problem.substeps == 16


def test_too_few_explicit_substeps_are_refused():
    data = _scenario(f=["-3000*x1", "0"]).to_dict()
    data["simulation"]["substeps"] = 2
    with pytest.raises(smcde.ScenarioError, match=r"simulation.substeps: = 2 is too small"):
        resolve_channels(smcde.scenario_from_dict(data))


def test_tables_and_programs():
    problem = resolve_channels(_scenario(disturbance=["0.5", "sin(3*t)"]))
    t = problem.t
    np.testing.assert_array_equal(problem.yd[1, :, 0], np.sin(t))
    np.testing.assert_allclose(problem.yd[1, :, 2], -np.sin(t), rtol=0, atol=1e-15)
    assert np.all(problem.yd[0, :, 1:] == 0.0)  # y_d_1 = 0 and the padding past n_1 = 1
    np.testing.assert_allclose(problem.disturbance[:, 1], np.sin(3 * t), rtol=0, atol=1e-15)
    assert problem.disturbance.shape == (len(t), 2)
    # f_1, f_2, then B and B_hat: 2 + 4 + 4 programs
    assert len(problem.config.starts) == 2 + 4 + 4 + 1 and problem.config.definitions == 0


def test_controller_rows_kept_by_poles_are_the_rows_computed_anew():
    from smcde.model.channels import controller_row
    sc = _scenario()
    other = sc.with_values({"controller.m": [[3.0], list(sc.m[1])]})  # channel 1's poles
    tables: dict = {}
    p_hat = np.empty(0)
    for scenario in (sc, other, sc):
        kept, anew = controller_row(scenario, p_hat, tables), controller_row(scenario, p_hat)
        for a, b in zip(kept, anew):
            assert np.array_equal(a, b)
    assert len(tables) == 3  # channel 1 twice (two poles), channel 2 once
