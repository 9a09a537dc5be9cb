"""Estimation for multi-input plants: DE and PSO on J of the stacked channels.

The references are written here: the two-link arm's dynamics from the textbook mass
matrix (solved with numpy.linalg.solve, not the scenario's written-out inverse), J from
those equations, and the single-input estimation path for m = 1.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import smcde
from smcde.cli import main
from smcde.estimation.channels import (
    ChannelsEstimationResult,
    build_channels_criterion,
    with_estimates,
)
from smcde.estimation.channels_data import (
    ChannelsModel,
    read_channels_log,
    run_channels_experiment,
)
from smcde.estimation.identification import run_experiment
from smcde.estimation.optimizers import streams
from smcde.model.channels import resolve_channels

ARM = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"
TRUE_M2, MODEL_M2 = 1.5, 1.0


@pytest.fixture(scope="module")
def arm():
    """The arm with a payload the controller does not know (link 2 of 1.5 kg against a
    model of 1 kg), a short run (0.8 s: joint 1 saturates throughout, joint 2 in 19 % of
    the samples) and a small DE (NP 6, G 10)."""
    return smcde.load_scenario(ARM).with_values({
        "plant.params.m2": TRUE_M2, "controller.params": {"m2": MODEL_M2},
        "simulation.t_final": 0.8, "estimation.parameters": {"m2": [0.5, 3.0]},
        "estimation.population": 6, "estimation.generations": 10,
        "estimation.samples": 100})


@pytest.fixture(scope="module")
def arm_log(arm, tmp_path_factory):
    """A closed-loop run of the arm written by ``to_csv`` (the trajectory.csv of
    ``smcde simulate``)."""
    run = smcde.simulate(arm)
    path = tmp_path_factory.mktemp("arm") / "trajectory.csv"
    run.to_csv(path)
    return run, path


def arm_acceleration(x, tau, m2):
    """q'' of the planar two-link arm in a vertical plane (Spong's M(q) q'' + C q' + g =
    tau), x = (q1, q1', q2, q2') per row, tau (N, 2)."""
    m1, l1, lc1, lc2, i1, i2, g = 1.0, 1.0, 0.5, 0.5, 0.083, 0.083, 9.81
    q1, dq1, q2, dq2 = x.T
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(q2)) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * np.cos(q2)) + i2
    m22 = m2 * lc2**2 + i2 + 0 * q2
    h = m2 * l1 * lc2 * np.sin(q2)
    coriolis = np.column_stack([-h * (2 * dq1 * dq2 + dq2**2), h * dq1**2])
    gravity = np.column_stack([(m1 * lc1 + m2 * l1) * g * np.cos(q1)
                               + m2 * lc2 * g * np.cos(q1 + q2), m2 * lc2 * g * np.cos(q1 + q2)])
    mass = np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)
    return np.linalg.solve(mass, (tau - coriolis - gravity)[..., None])[..., 0]


def independent_j(data, m2):
    """J (Eq. 10) of the stacked channels, each divided by its data's std, from the arm's
    equations above."""
    r = (data.target - arm_acceleration(data.x, data.u, m2)) / np.std(data.target, axis=0)
    return 0.5 * float(np.sum(r * r))


# --- logged closed-loop run (output error) --------------------------------------------

def test_replaying_the_log_at_the_plant_parameters_reproduces_it_bit_for_bit(arm, arm_log):
    run, path = arm_log
    data = read_channels_log(path, arm)
    np.testing.assert_array_equal(data.u, run.u)  # trajectory.csv holds the exact doubles
    model = ChannelsModel(resolve_channels(arm))
    replay = model.simulate(model.problem.p_true[None], data.t, data.u, data.x0,
                            substeps=model.problem.substeps, sample_time=arm.simulation.sample_time)
    np.testing.assert_array_equal(replay[0], run.x)
    crit = build_channels_criterion(arm, data, model)
    assert crit.evaluate(np.array([[TRUE_M2]]))[0] == 0.0
    assert crit.evaluate(np.array([[MODEL_M2]]))[0] > 1e3  # the model's payload is far off


@pytest.mark.parametrize("method", ["de", "pso"])
def test_the_payload_from_a_logged_closed_loop_arm_run(arm, arm_log, method):
    run, path = arm_log
    assert np.mean(np.abs(run.delta_u) > 0, axis=0).min() > 0  # both torques saturate
    res = smcde.estimate(arm, data=path, method=method)
    assert isinstance(res, ChannelsEstimationResult)
    assert res.form == "output-error" and res.true_values == {}
    # Tolerance: the log is noise-free and replays bit for bit at m2 = 1.5 (above), so the
    # only error is the optimiser's. Measured with this budget: DE's (PSO's) best is 6.5e-6
    # (4.8e-3) kg off, the least-squares refinement from it ends within 1e-15 kg. 1e-6 kg
    # (7e-5 % of m2) holds the refined estimate with room; it would fail for the
    # optimisers' best alone.
    assert res.x["m2"] == pytest.approx(TRUE_M2, abs=1e-6)
    assert res.diagnostics["refined"]
    assert abs(res.diagnostics["optimizer_x"]["m2"] - TRUE_M2) < 0.05
    assert res.fun < 1e-10 and res.determined
    assert res.fixed["m1"]["value"] == 1.0 and "m2" not in res.fixed
    assert res.nfev == 6 * (10 + 1)
    assert len(res.history) == 11 and np.all(np.diff(res.history) <= 0)
    lo, hi = res.uncertainty["m2"]["ci95"]
    assert lo <= res.x["m2"] <= hi
    assert [f["r2"] for f in res.fit] == pytest.approx([1.0, 1.0], abs=1e-9)


def test_a_log_without_the_states_starts_from_the_outputs_and_says_so(arm, arm_log,
                                                                      tmp_path):
    _, path = arm_log
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, h in enumerate(header) if h in ("t", "y_1", "y_2", "u_1", "u_2")]
    short = tmp_path / "short.csv"
    short.write_text("\n".join(",".join(row.split(",")[i] for i in keep)
                               for row in lines) + "\n")
    data = read_channels_log(short, arm)
    assert data.assumed_zero == ("x_2", "x_4")
    assert "initial x_2, x_4 not logged, taken as 0" in data.description
    bad = tmp_path / "bad.csv"
    bad.write_text("t,y_1,u_1\n0,0,0\n0.1,0,0\n")
    with pytest.raises(smcde.DataError, match=r"missing column\(s\) y_2, u_2: a multi-input "
                       "log needs t, y_1..y_2, u_1..u_2"):
        read_channels_log(bad, arm)


# --- identification experiment (equation error) ----------------------------------------

def test_the_experiment_gives_the_payload_and_its_data_are_the_arms(arm):
    data = run_channels_experiment(arm, streams(arm.estimation.seed)[0])
    # independent phases per input: the two torques are not collinear
    assert abs(np.corrcoef(data.u.T)[0, 1]) < 0.5
    assert np.all(np.abs(data.u) <= np.array(arm.u_max))
    # the target is q'' of the true arm at the recorded states and inputs
    np.testing.assert_allclose(data.target, arm_acceleration(data.x, data.u, TRUE_M2),
                               rtol=1e-12, atol=1e-10)
    # the recorded states follow the arm under the held torques: DOP853 at rtol 1e-12
    # against the experiment with 8 RK4 steps per sample (one step, the "auto" rule's
    # choice here, is 2.4e-6 off at k = 0 and converges at 4th order: 9.3e-9 with 4)
    fine = run_channels_experiment(arm.with_values({"simulation.substeps": 8}),
                                   streams(arm.estimation.seed)[0])
    np.testing.assert_array_equal(fine.u, data.u)
    for k in (0, 37, 73):
        def rate(t, x, k=k):
            q_dd = arm_acceleration(x[None], fine.u[k][None], TRUE_M2)[0]
            return np.array([x[1], q_dd[0], x[3], q_dd[1]])
        ref = solve_ivp(rate, (fine.t[k], fine.t[k + 1]), fine.x[k], method="DOP853",
                        rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(fine.x[k + 1], ref.y[:, -1], rtol=0, atol=1e-8)
    res = smcde.estimate(arm)
    assert res.form == "equation-error" and res.true_values == {"m2": TRUE_M2}
    assert res.x["m2"] == pytest.approx(TRUE_M2, rel=1e-9)
    assert res.diagnostics["optimizer_x"]["m2"] == pytest.approx(TRUE_M2, abs=1e-2)
    assert res.data == data.description


def test_j_at_the_true_parameters_is_zero_on_clean_data_and_matches_the_equations(arm):
    data = run_channels_experiment(arm, streams(arm.estimation.seed)[0])
    crit = build_channels_criterion(arm, data)
    values = np.array([0.7, 1.0, 1.3, TRUE_M2, 2.4])
    got = crit.evaluate(values[:, None])
    expected = np.array([independent_j(data, v) for v in values])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-18)
    assert got[3] < 1e-20 and expected[3] < 1e-20
    assert np.all(np.delete(got, 3) > 0.1)
    np.testing.assert_allclose(crit.scales, np.std(data.target, axis=0), rtol=0)


def test_entries_of_b_as_named_parameters_are_estimated():
    sc = smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 2], "f": ["-a*x1", "-2*x3"],
                  "b": [["g11", "g12"], ["g21", "g22"]], "u_max": [1.0, 2.0],
                  "params": {"a": 3.0, "g11": 2.0, "g12": 0.5, "g21": -0.4, "g22": 1.5}},
        "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]},
        "simulation": {"t_final": 1.0},
        "estimation": {"parameters": {"g11": [0.5, 4.0], "g12": [-1.0, 1.0],
                                      "g21": [-1.0, 1.0], "g22": [0.5, 4.0]},
                       "population": 12, "generations": 40, "samples": 80}})
    res = smcde.estimate(sc)
    assert res.x == pytest.approx({"g11": 2.0, "g12": 0.5, "g21": -0.4, "g22": 1.5}, rel=1e-9)
    assert res.fixed["a"]["value"] == 3.0
    # the same inputs on both channels could not tell the columns of B apart
    same = sc.with_values({"plant.u_max": [1.0, 1.0]})
    data = run_channels_experiment(same)
    collinear = type(data)(t=data.t, u=np.column_stack([data.u[:, 0]] * 2), x=data.x,
                           target=data.target, description=data.description)
    crit = build_channels_criterion(same, collinear)
    a, b = crit.evaluate(np.array([[2.0, 0.5, -0.4, 1.5], [2.3, 0.2, -0.1, 1.2]]))
    assert a == pytest.approx(b, rel=1e-12, abs=1e-20)  # only g11 + g12 is seen


# --- m = 1 in the multi-input form against the single-input path ------------------------

ESTIMATION = {"parameters": {"a": [1.0, 50.0], "kb": [5.0, 60.0]}, "population": 10,
              "generations": 12, "samples": 150}


def _pair():
    common = {"reference": {"y_d": "sin(t)"}, "simulation": {"t_final": 1.0, "substeps": 2},
              "estimation": ESTIMATION}
    single = smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-a*x2", "b": "kb", "u_max": 1.0,
                  "params": {"a": 25.0, "kb": 23.0}},
        "controller": {"eta": 0.5}, **common})
    multi = smcde.scenario_from_dict({
        "plant": {"outputs": 1, "order": [2], "f": ["-a*x2"], "b": [["kb"]], "u_max": [1.0],
                  "params": {"a": 25.0, "kb": 23.0}},
        "controller": {"eta": [0.5]}, **common,
        "reference": {"y_d": ["sin(t)"]}})
    return single, multi


def test_one_channel_gives_the_single_input_data_bit_for_bit():
    single, multi = _pair()
    one = run_experiment(single, streams(1)[0])
    many = run_channels_experiment(multi, streams(1)[0])
    np.testing.assert_array_equal(many.u[:, 0], one.u)
    np.testing.assert_array_equal(many.x, one.x)
    np.testing.assert_array_equal(many.target[:, 0], one.target)


@pytest.mark.parametrize("method", ["de", "pso"])
def test_one_channel_gives_the_single_input_estimate(method):
    # J of m = 1 is the single-input J divided by sigma^2: the same comparisons, so the
    # same seed gives the optimiser's same best; both then refine to the same minimum
    single, multi = _pair()
    one = smcde.estimate(single, method=method)
    many = smcde.estimate(multi, method=method)
    assert many.diagnostics["optimizer_x"] == one.diagnostics["optimizer_x"]
    assert many.diagnostics["optimizer_fun"] * many.scales[0] ** 2 == pytest.approx(
        one.diagnostics["optimizer_fun"], rel=1e-12)
    assert many.x == pytest.approx(one.x, rel=1e-9)
    np.testing.assert_allclose(many.history * many.scales[0] ** 2, one.history, rtol=1e-12)
    assert many.nfev == one.nfev and many.nit == one.nit


# --- the controller with the estimates, the command line, refusals ------------------------

def test_with_estimates_gives_the_controller_the_estimated_payload(arm):
    res = smcde.estimate(arm)
    known = with_estimates(arm, res)
    assert known.controller_params["m2"] == res.x["m2"] and known.params["m2"] == TRUE_M2
    # the controller's parameters (f_hat, B_hat) are now the plant's, to the estimate
    problem = resolve_channels(known)
    np.testing.assert_allclose(problem.p_hat, problem.p_true, rtol=1e-9)
    assert not np.allclose(resolve_channels(arm).p_hat, problem.p_true, rtol=1e-3)


def test_the_command_line_estimates_a_multi_input_scenario(arm, tmp_path, capsys):
    path = tmp_path / "arm.toml"
    path.write_text(arm.to_toml())
    assert main(["estimate", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    saved = json.loads((tmp_path / "out" / "estimation.json").read_text())
    assert saved["x"]["m2"] == pytest.approx(TRUE_M2, rel=1e-9)
    assert saved["true_values"] == {"m2": TRUE_M2}
    assert f"m2       {saved['x']['m2']:.12g}" in out and "(true 1.5)" in out
    assert "fit y_2" in out
    assert "profile intervals" in saved["not_computed"]
    history = (tmp_path / "out" / "history.csv").read_text().splitlines()
    assert len(history) == 1 + 11 and history[0] == "generation,best_J"
    again = smcde.estimate(arm)  # the same seed: the same run
    assert [float(row.split(",")[1]) for row in history[1:]] == again.history.tolist()
    assert again.x == saved["x"]


def test_the_command_line_refuses_a_log_without_the_input_columns(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("t,y_1,y_2,u_1\n0,0,0,0\n0.001,0,0,0\n")
    status = main(["estimate", str(ARM), "--data", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1
    assert "missing column(s) u_2" in err


@pytest.mark.parametrize(("changes", "method", "message"), [
    ({}, "lstsq", r"method = 'lstsq' is not built for multi-input scenarios"),
    ({"estimation.formulation": "multiple-shooting"}, None,
     r"'multiple-shooting' is not built for multi-input scenarios"),
    ({"estimation.excitation": "sin(t)"}, None,
     r"estimation.excitation = 'sin\(t\)': one expression would drive every input alike"),
    ({"estimation.parameters": {}}, None, r"estimation.parameters: no parameter to estimate"),
], ids=["lstsq", "multiple-shooting", "expression", "no-parameter"])
def test_what_is_not_built_is_refused_in_one_line(arm, changes, method, message):
    sc = arm.with_values(changes) if changes else arm
    with pytest.raises(smcde.ScenarioError, match=message) as caught:
        smcde.estimate(sc, method=method)
    assert "\n" not in str(caught.value)


def test_b_is_not_a_parameter_of_a_multi_input_scenario(arm):
    with pytest.raises(smcde.ScenarioError, match=r"estimation.parameters.b: is not a "
                       r"parameter of \[plant.params\] \(estimable: m1, m2,.*plant.b is a "
                       "matrix for many inputs"):
        arm.with_values({"estimation.parameters": {"b": [1.0, 2.0]}})


def _linear(**estimation):
    return smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "f": ["-x1", "0"],
                  "b": [["g", "0.5"], ["0", "2"]], "u_max": [1.0, 1.0],
                  "disturbance": ["0.3*sin(5*t)", "0"], "params": {"g": 3.0}},
        "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]},
        "estimation": {"parameters": {"g": [0.5, 5.0]}, "population": 6,
                       "generations": 10, "samples": 200, **estimation}})


def test_a_disturbance_is_in_the_data_and_in_the_model_when_known():
    sc = _linear(disturbance=True)
    data = run_channels_experiment(sc, streams(1)[0])
    d = 0.3 * np.sin(5 * data.t)
    # x1' = -x1 + g u1 + 0.5 u2 + d(t), x2' = 2 u2: the target at the recorded states
    np.testing.assert_allclose(data.target[:, 0],
                               -data.x[:, 0] + 3.0 * data.u[:, 0] + 0.5 * data.u[:, 1] + d,
                               rtol=1e-13, atol=1e-13)
    unknown = build_channels_criterion(sc, data)
    assert unknown.evaluate(np.array([[3.0]]))[0] > 1e-3  # d is left in the residual
    known = sc.with_values({"estimation.known_disturbance": True})
    assert build_channels_criterion(known, data).evaluate(np.array([[3.0]]))[0] < 1e-25
    assert smcde.estimate(known).x["g"] == pytest.approx(3.0, rel=1e-9)


def test_noise_on_every_channel_gives_an_interval_that_holds_the_truth():
    res = smcde.estimate(_linear(noise=0.05))
    lo, hi = res.uncertainty["g"]["ci95"]
    assert lo < 3.0 < hi and hi - lo < 0.2
    assert "noise std 0.05 on each channel" in res.data
    # each channel's residual is the noise: rmse ~ 0.05 in the channel's own units
    assert [f["rmse"] for f in res.fit] == pytest.approx([0.05, 0.05], rel=0.25)


def test_b_hat_estimate_is_refused_for_many_inputs_with_the_way_to_do_it(arm):
    with pytest.raises(smcde.ScenarioError, match=r"controller.b_hat: = 'estimate' is invalid"
                       r".*not built for many inputs: estimate with smcde.estimate, then "
                       "smcde.estimation.channels.with_estimates"):
        arm.with_values({"controller.b_hat": "estimate"})


@functools.lru_cache(maxsize=1)
def _coupled_model() -> ChannelsModel:
    return ChannelsModel(resolve_channels(_coupled()))


@settings(max_examples=25, deadline=None)
@given(g=st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
       seed=st.integers(0, 2**32 - 1))
def test_the_model_is_f_plus_b_u_at_any_parameters(g, seed):
    # y_1' = -x1 + g11 u1 + g12 u2 and y_2'' = -2 x3 + g21 u1 + g22 u2, written out here
    model = _coupled_model()
    rng = np.random.default_rng(seed)
    x, u, t = rng.normal(size=(20, 3)), rng.uniform(-1, 1, (20, 2)), np.arange(20) * 0.1
    values = dict(zip(("g11", "g12", "g21", "g22"), g), a=1.0)
    p = np.array([[values[k] for k in model.parameters]])
    got = model.rates(p, x, t, u)[0]
    expected = np.column_stack([-x[:, 0] + g[0] * u[:, 0] + g[1] * u[:, 1],
                                -2 * x[:, 2] + g[2] * u[:, 0] + g[3] * u[:, 1]])
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14)


def _coupled(**estimation):
    return smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 2], "f": ["-a*x1", "-2*x3"],
                  "b": [["g11", "g12"], ["g21", "g22"]], "u_max": [1.0, 2.0],
                  "params": {"a": 1.0, "g11": 2.0, "g12": 0.5, "g21": -0.4, "g22": 1.5}},
        "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]},
        "simulation": {"t_final": 1.0},
        "estimation": {"parameters": {"g11": [0.5, 4.0]}, "population": 6,
                       "generations": 5, "samples": 50, **estimation}})


def test_an_estimate_at_a_bound_is_not_determined_and_the_command_exits_4(tmp_path, capsys):
    sc = _coupled(parameters={"g11": [2.5, 4.0]})  # the true 2.0 lies outside
    res = smcde.estimate(sc)
    assert not res.determined and res.at_bound == ("g11",)
    assert res.x["g11"] == pytest.approx(2.5, abs=1e-6)
    path = tmp_path / "c.toml"
    path.write_text(sc.to_toml())
    assert main(["estimate", str(path), "--out", str(tmp_path / "o")]) == 4
    captured = capsys.readouterr()
    assert "NOT DETERMINED" in captured.out
    assert "g11 = 2.5 in [2.5, 4]: at a bound of estimation.parameters" in captured.err
