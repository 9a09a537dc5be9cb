"""python-control interop of a multi-input scenario (smcde.export.control_channels): the
closed loop of the controller and the sampled plant, run by control.input_output_response
over the problem's grid, gives simulate's x and u bit for bit (the arm with its payload,
three channels of orders (2, 1, 3) with u_min_2 > 0)."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.export.control_channels import ChannelsControlModels

from .test_c_channels import SINGULAR, _arm, _three, _two

control = pytest.importorskip("control")

CASES = {"arm": _arm, "three": _three}


@pytest.mark.parametrize("name", list(CASES))
def test_the_closed_loop_is_simulate_bit_for_bit(name):
    sc = CASES[name]().with_values({"simulation.t_final": 0.3})
    run = smcde.simulate(sc)
    models = smcde.to_control(sc)
    assert isinstance(models, ChannelsControlModels)
    nx, m = sc.states, sc.outputs
    assert models.controller.input_labels == [f"x_{q}" for q in range(1, nx + 1)]
    assert models.controller.output_labels == [f"u_{j}" for j in range(1, m + 1)]
    assert len(models.controller_states) == nx and models.controller.dt == 0.001
    out = control.input_output_response(models.closed_loop, T=models.problem.t, X0=models.x0)
    np.testing.assert_array_equal(out.outputs[:nx].T, run.x)
    np.testing.assert_array_equal(out.outputs[nx:].T, run.u)
    saturated = (run.v > np.array(sc.u_max)) | (run.v < np.array(sc.u_min))
    assert saturated.any()  # the response crosses a saturation


def test_the_controller_alone_replays_the_logged_states():
    sc = _three().with_values({"simulation.t_final": 0.2})
    run = smcde.simulate(sc)
    models = smcde.to_control(run.problem)
    out = control.input_output_response(models.controller, T=run.t, U=run.x.T,
                                        X0=np.zeros(sc.states), return_x=True)
    np.testing.assert_array_equal(out.outputs.T, run.u)
    np.testing.assert_array_equal(out.states.T, run.lambda_)  # lambda before each sample


def test_a_singular_b_hat_stops_the_response_with_simulates_error():
    models = smcde.to_control(_two(**SINGULAR))
    x = np.zeros((3, 5))
    x[0, 2:] = 0.5  # y_1 past 0.3 from the third sample: b_hat_22 = 0
    with pytest.raises(smcde.SimulationError, match=r"controller.b_hat: B_hat\(x\) is "
                       r"singular or ill-conditioned at t = 0.002 s: rcond_1 = 0 < 1e-10"):
        control.input_output_response(models.controller, T=models.problem.t[:5], U=x)


def test_the_controller_refuses_a_sample_past_the_grid():
    models = smcde.to_control(_two())
    t = np.arange(len(models.problem.t) + 1) * 0.001
    with pytest.raises(smcde.ScenarioError, match=r"smcde controller: sample k = 201 \(t = "
                       r"0.201 s\) is past the resolved grid \(t_final = 0.2 s\)"):
        control.input_output_response(models.controller, T=t, U=np.zeros((3, len(t))))
