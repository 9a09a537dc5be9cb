"""python-control interop (smcde.export.control_interop) against simulate.

python-control simulates discrete nonlinear systems in Python (about 0.1 ms per
sample for the controller alone, 0.5 ms in closed loop), so the runs are cut to
0.5 s (501 samples).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.export.control_interop import plant_from_control, to_control
from smcde.scenario.expressions import parse_expression, state_symbols

control = pytest.importorskip("control")


def _short(name, t_final=0.5, **values):
    sc = smcde.load_scenario(name)
    changes = {"simulation.t_final": t_final}
    if sc.controller.b_hat == "estimate":  # numeric, so no estimation runs here
        changes["controller.b_hat"] = float(sc.plant.b) * 0.97
    changes.update(values)
    return sc.with_values(changes)


REPLAY = [("paper-motor-feasible", "smc", "paper", "sign"),
          ("paper-motor-feasible", "smc", "chen-ge-ren", "tanh"),
          ("third-order", "smc", "paper", "sat"),
          ("liu-motor", "super-twisting", "none", "sign")]


@pytest.mark.parametrize(("name", "law", "comp", "switching"), REPLAY,
                         ids=["-".join(o) for o in REPLAY])
def test_replay_of_a_simulate_log_reproduces_u_and_the_states(name, law, comp, switching):
    r = smcde.simulate(_short(name, **{"controller.law": law, "controller.compensation": comp,
                                       "controller.switching": switching}))
    m = to_control(r.problem)
    n = r.problem.order
    out = control.input_output_response(m.controller, T=r.t, U=r.x.T, X0=np.zeros(n + 2),
                                        return_x=True)
    # sign(0) may flip on a last-ulp difference: those samples are counted, not hidden
    near_zero = np.abs(r.s) < 1e-12 if switching == "sign" else np.zeros(len(r.s), bool)
    assert near_zero.sum() <= 3
    ok = ~near_zero
    u = np.asarray(out.outputs).reshape(-1)
    np.testing.assert_allclose(u[ok], r.u[ok], rtol=1e-12, atol=1e-300)
    # the state before sample k is what simulate logged at k
    z = np.asarray(out.states)
    for got, logged in ((z[:n].T, r.lambda_), (z[n], r.w), (z[n + 1], r.xi)):
        np.testing.assert_allclose(got[ok], logged[ok], rtol=1e-12, atol=1e-300)


CLOSED = [(name, sw, 1) for name in ("paper-motor-feasible", "third-order", "liu-motor")
          for sw in ("tanh", "sat")] + [("liu-motor", "tanh", 3)]


@pytest.mark.parametrize(("name", "switching", "substeps"), CLOSED,
                         ids=[f"{name}-{sw}-S{s}" for name, sw, s in CLOSED])
def test_closed_loop_with_smooth_switching_reproduces_simulate(name, switching, substeps):
    r = smcde.simulate(_short(name, **{"controller.switching": switching,
                                       "simulation.substeps": substeps}))
    m = to_control(r.problem)
    out = control.input_output_response(m.closed_loop, T=m.problem.t, X0=m.x0)
    n = r.problem.order
    y = np.asarray(out.outputs)
    np.testing.assert_allclose(y[:n].T, r.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(y[n], r.u, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("law", ["smc", "super-twisting"])
def test_closed_loop_with_sign_matches_the_metrics(law):
    r = smcde.simulate(_short("paper-motor-feasible", 1.0, **{"controller.law": law}))
    m = to_control(r.problem)
    out = control.input_output_response(m.closed_loop, T=m.problem.t, X0=m.x0)
    # bit-identical on this machine (measured); a flipped sign(0) elsewhere would move
    # the trajectory at the chattering scale, so the metrics are what is compared
    x = np.asarray(out.outputs)[:r.problem.order].T
    ref = smcde.compute_metrics(r)
    err = x[:, 0] - r.problem.yd[:, 0]
    half = r.t >= r.t[-1] / 2
    assert np.sqrt(np.mean(err**2)) == pytest.approx(ref.rms_tracking_error, rel=1e-6)
    assert np.max(np.abs(err[half])) == pytest.approx(
        ref.max_abs_tracking_error_second_half, rel=1e-6, abs=1e-9)


def test_closed_loop_runs_on_beyond_the_resolved_grid():
    # d and y_d past t_final are evaluated at the stage and sample times as resolve does
    longer = smcde.simulate(_short("third-order", 0.55, **{"controller.switching": "tanh"}))
    m = to_control(_short("third-order", 0.5, **{"controller.switching": "tanh"}))
    out = control.input_output_response(m.closed_loop, T=longer.t, X0=m.x0)
    np.testing.assert_allclose(np.asarray(out.outputs)[:3].T, longer.x, rtol=1e-9, atol=1e-9)


def test_systems_have_the_documented_names_and_sample_time():
    m = to_control(_short("third-order", 0.01))
    assert m.controller.dt == m.plant.dt == 0.001
    assert m.controller.input_labels == ["x_1", "x_2", "x_3"]
    assert m.controller.output_labels == ["u"]
    assert m.controller.state_labels == ["lambda_1", "lambda_2", "lambda_3", "w", "xi"]
    assert m.plant.input_labels == ["u"] and m.plant.output_labels == ["x_1", "x_2", "x_3"]
    assert m.closed_loop.ninputs == 0
    assert m.closed_loop.output_labels == ["x_1", "x_2", "x_3", "u"]


def test_times_off_the_sample_grid_are_refused():
    m = to_control(_short("paper-motor-feasible", 0.01))
    with pytest.raises(smcde.ScenarioError, match=r"smcde controller: t = 0.0005 is not a "
                                                  r"sample time t_k = k Ts \(Ts = 0.001"):
        control.input_output_response(m.controller, T=m.problem.t + 0.0005, U=0.0,
                                      X0=np.zeros(4))


def test_motor_transfer_function_becomes_a_scenario_plant():
    # the paper's reference motor, 133 / (s^2 + 25 s)
    plant = plant_from_control(control.tf([133], [1, 25, 0]), u_max=0.43, x0=[0.0, 0.0])
    d = {"plant": plant, "reference": {"y_d": "sin(t)"}, "controller": {"eta": 1.0},
         "simulation": {"t_final": 0.2}}
    assert plant["order"] == 2 and plant["b"] == 133.0 and "u_min" not in plant
    x1, x2 = state_symbols(2)
    f = parse_expression(plant["f"], key="plant.f", order=2).expr
    assert sp.simplify(f - (-25 * x2)) == 0 and x1 not in f.free_symbols
    r = smcde.simulate(smcde.scenario_from_dict(d))
    assert r.problem.plant.b == 133.0 and np.all(np.isfinite(r.x))


def test_leading_coefficient_is_normalised_and_state_space_is_converted():
    d = {"plant": plant_from_control(control.tf([6.0], [2.0, 3.0, 4.0, 1.0]), u_max=1.0,
                                     u_min=-2.0)}
    x1, x2, x3 = state_symbols(3)
    f = parse_expression(d["plant"]["f"], key="plant.f", order=3).expr
    assert sp.simplify(f - (-(0.5 * x1 + 2 * x2 + 1.5 * x3))) == 0
    assert (d["plant"]["b"], d["plant"]["u_min"]) == (3.0, -2.0)
    # x1' = x2, x2' = -25 x2 + 133 u as state space: the same plant
    ss = control.ss([[0, 1], [0, -25]], [[0], [133]], [[1, 0]], 0)
    assert plant_from_control(ss, u_max=1.0)["b"] == 133.0


@pytest.mark.parametrize(("sys", "match"), [
    (lambda: control.tf([1, 2], [1, 25, 0]), r"finite zeros at s = -2 \(numerator "
                                             r"\[1.0, 2.0\] of degree 1\)"),
    (lambda: control.tf([[[1]], [[2]]], [[[1, 1]], [[1, 3]]]), "has 1 inputs and 2 outputs; "
                                                               "expected a SISO system"),
    (lambda: control.tf([1], [1, -0.5], 0.01), r"discrete-time \(dt = 0.01\)"),
    (lambda: control.tf([1, 0, 0], [1, 1]), "improper"),
    (lambda: control.tf([0], [1, 1]), "zero numerator"),
    (lambda: control.tf([3], [1]), "static gain"),
    (lambda: control.nlsys(lambda t, x, u, p: -x, states=1, inputs=1, outputs=1),
     "sys is a NonlinearIOSystem; expected a control.TransferFunction"),
    # before: a LinAlgError from the conversion, or b = nan in the plant table
    (lambda: control.tf([float("nan")], [1, 1, 0]), r"sys numerator = array\(\[nan\]\) "
                                                     r"\(ndarray\): expected finite real"),
    (lambda: control.tf([1], [1, float("inf"), 0]), "sys denominator = .*: expected finite"),
    (lambda: control.ss([[0, 1], [0, float("nan")]], [[0], [1]], [[1, 0]], 0),
     r"sys.A = .*: expected finite real numbers \(no NaN or inf\)"),
], ids=["zero", "mimo", "discrete", "improper", "zero-numerator", "static", "nonlinear",
        "nan-numerator", "inf-denominator", "nan-state-space"])
def test_systems_that_are_not_eq_1_are_refused_with_the_reason(sys, match):
    with pytest.raises(smcde.ScenarioError, match=match):
        plant_from_control(sys(), u_max=1.0)


def test_plant_keys_derived_from_sys_cannot_be_overridden():
    with pytest.raises(smcde.ScenarioError, match="b come from sys"):
        plant_from_control(control.tf([1], [1, 1]), u_max=1.0, b=2.0)


def test_missing_python_control_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control now fails
    with pytest.raises(smcde.SmcdeError, match=r'pip install "smcde\[control\]"'):
        to_control(_short("paper-motor-feasible", 0.01))


def test_the_models_unpack_as_controller_plant_closed_loop():
    import smcde

    models = smcde.to_control(smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 0.01}))
    controller, plant, loop = models
    assert (controller, plant, loop) == (models.controller, models.plant, models.closed_loop)


SENSED = [("extended-kalman", {"noise_std": 2e-3, "quantization": 1e-3, "delay": 2}),
          ("finite-difference", {"quantization": 2 * np.pi / 2048}),
          ("high-gain", {"noise_std": 1e-3, "bias": 0.01}),
          ("levant", {"noise_std": 5e-4})]


@pytest.mark.parametrize(("observer", "sensor"), SENSED, ids=[o for o, _ in SENSED])
def test_with_a_sensor_the_closed_loop_is_simulate_bit_for_bit(observer, sensor):
    sc = _short("liu-motor", 0.3, **{"sensor.measured": "y", "controller.observer": observer,
                                     "controller.switching": "tanh",
                                     **{f"sensor.{k}": v for k, v in sensor.items()}})
    r = smcde.simulate(sc)
    m = to_control(r.problem)
    out = control.input_output_response(m.closed_loop, T=m.problem.t, X0=m.x0)
    y = np.asarray(out.outputs)
    np.testing.assert_array_equal(y[:2].T, r.x)
    np.testing.assert_array_equal(y[2], r.u)
    # the sensor alone, fed the true states, delivers what simulate measured
    meas = control.input_output_response(m.sensor, T=r.t, U=r.x.T,
                                         X0=np.zeros(m.sensor.nstates)).outputs
    np.testing.assert_array_equal(np.asarray(meas).reshape(-1), r.measurement[:, 0])


def test_with_a_sensor_the_systems_have_the_documented_names():
    m = to_control(_short("third-order", 0.01, **{"sensor.measured": [1, 2],
                                                  "sensor.delay": 1,
                                                  "controller.observer": "high-gain"}))
    assert m.measurement_names == ("meas_1", "meas_2")
    assert m.sensor.input_labels == ["x_1", "x_2", "x_3"]
    assert m.sensor.output_labels == ["meas_1", "meas_2"]
    assert m.sensor.state_labels == ["delay_0_1", "delay_0_2", "delay_1_1", "delay_1_2"]
    assert m.controller.input_labels == ["meas_1", "meas_2"]
    assert m.controller.state_labels == ["lambda_1", "lambda_2", "lambda_3", "w", "xi",
                                         "u_prev", "samples", "observer_1", "observer_2",
                                         "observer_3"]
    assert m.x0.shape == (3 + 4 + 10,) and not m.x0[3:].any()
    assert to_control(_short("third-order", 0.01)).sensor is None


def test_a_non_ideal_actuator_is_refused_with_what_runs_it():
    sc = _short("liu-motor", 0.01, **{"actuator.time_constant": 0.01})
    with pytest.raises(smcde.ScenarioError, match=r"actuator: to_control's plant has the ideal "
                                                  r"actuator .*time_constant 0.01"):
        to_control(sc)


@pytest.mark.parametrize(("law", "estimate"), [("smc", "none"), ("super-twisting", "none"),
                                               ("smc", "one-sample")])
def test_the_implicit_law_with_an_observer_is_simulate_bit_for_bit(law, estimate):
    """controller.discretization = "implicit" goes through the same controller sample:
    with a noisy sensor and Levant's differentiator the closed loop is simulate's (with
    the disturbance estimate too, its three states named after the observer's)."""
    sc = _short("liu-motor", 0.3, **{"sensor.measured": "y", "sensor.noise_std": 5e-4,
                                     "controller.observer": "levant",
                                     "controller.law": law,
                                     "controller.discretization": "implicit",
                                     "controller.disturbance_estimate": estimate})
    r = smcde.simulate(sc)
    m = to_control(r.problem)
    if estimate != "none":
        assert m.controller_states[-3:] == ("disturbance_estimate", "predicted_s",
                                            "estimate_primed")
    out = control.input_output_response(m.closed_loop, T=m.problem.t, X0=m.x0)
    y = np.asarray(out.outputs)
    np.testing.assert_array_equal(y[:2].T, r.x)
    np.testing.assert_array_equal(y[2], r.u)
