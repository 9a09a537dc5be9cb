"""The multi-input loop: one channel against today's loop, and m > 1 against an
implementation written here (the law from the logged x and lambda, u = clip(v), one
hold of the plant and of every lambda_i by SciPy's DOP853)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import smcde
from smcde.engine.channels_simulate import (
    channels_columns,
    channels_metrics,
    run_channels_problem,
)
from smcde.errors import SimulationError
from smcde.model.channels import resolve_channels
from smcde.scenario.channels import ChannelsScenario

# --- m = 1 in the multi-input form against today's single-input loop ---------------------

SINGLE = {
    "f of x, t and a parameter, sat law, saturating": {
        "plant": {"order": 2, "f": "-a*x2 - 0.5*sin(x1) + 0.2*cos(3*t)", "b": 4.0,
                  "u_max": 1.5, "disturbance": "0.3*sin(5*t)", "x0": [1.0, 0.0],
                  "params": {"a": 2.0}},
        "reference": {"y_d": "sin(2*t)", "mu": 0.05},
        "controller": {"eta": 2.5, "c": [5.0, 1.0], "switching": "sat", "k": 0.5,
                       "boundary_layer": 0.05, "params": {"a": 1.5}, "b_hat": 3.5},
        "simulation": {"t_final": 1.0, "substeps": 3}},
    "third order, sign law, asymmetric limits": {
        "plant": {"order": 3, "f": "-x2 - 2*x3", "b": 2.0, "u_max": 3.0, "u_min": -1.0,
                  "disturbance": "0.5*sin(t)", "x0": [0.3, 0.0, 0.0]},
        "reference": {"y_d": "0.5*sin(t)"},
        "controller": {"eta": 1.0, "c": [25.0, 10.0, 1.0], "m": [3.0, 4.0, 5.0],
                       "b_hat": 2.2},
        "simulation": {"t_final": 1.0}},
    "first order, no compensation, tanh": {
        "plant": {"order": 1, "f": "-x1", "b": -3.0, "u_max": 0.5, "x0": [1.0]},
        "reference": {"y_d": "cos(t)"},
        "controller": {"eta": 0.3, "switching": "tanh", "compensation": "none"},
        "simulation": {"t_final": 1.0, "sample_time": 0.002}},
}


def _one_channel(data: dict) -> dict:
    """The same scenario in the multi-input form: lists of one, b as [[b]]."""
    p, r, c = data["plant"], data["reference"], data["controller"]
    plant = {"outputs": 1, "order": [p["order"]], "f": [p.get("f", "0")],
             "b": [[repr(float(p["b"]))]], "u_max": [p["u_max"]],
             "disturbance": [p.get("disturbance", "0")], "x0": p.get("x0", [0.0])}
    if "u_min" in p:
        plant["u_min"] = [p["u_min"]]
    if "params" in p:
        plant["params"] = p["params"]
    controller = {key: [c[key]] for key in ("eta", "k", "boundary_layer", "c", "m") if key in c}
    for key in ("switching", "compensation", "params"):
        if key in c:
            controller[key] = c[key]
    if "b_hat" in c:
        controller["b_hat"] = [[c["b_hat"]]]
    reference = {"y_d": [r["y_d"]], **({"mu": [r["mu"]]} if "mu" in r else {})}
    return {"plant": plant, "reference": reference, "controller": controller,
            "simulation": data["simulation"]}


@pytest.mark.parametrize("data", list(SINGLE.values()), ids=list(SINGLE))
def test_one_channel_is_todays_loop_bit_for_bit(data):
    today = smcde.simulate(smcde.scenario_from_dict(data))
    sc = smcde.scenario_from_dict(_one_channel(data))
    assert isinstance(sc, ChannelsScenario)
    many = run_channels_problem(resolve_channels(sc))
    assert many.problem.substeps == today.problem.substeps
    for name in ("x", "lambda_"):
        np.testing.assert_array_equal(getattr(many, name), getattr(today, name), err_msg=name)
    for name in ("e", "s", "v", "u", "delta_u"):
        np.testing.assert_array_equal(getattr(many, name)[:, 0], getattr(today, name),
                                      err_msg=name)
    np.testing.assert_array_equal(many.y_d[:, 0], today.y_d)
    np.testing.assert_array_equal(many.accumulators[0], today.accumulators)
    single = smcde.compute_metrics(today)
    channel = channels_metrics(many).channels[0]
    for key, value in vars(channel).items():
        assert getattr(single, key) == value, key


# --- m > 1 against an implementation written here ----------------------------------------

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"
#: the arm's published parameters (m = 1 kg, l = 1 m, l_c = 0.5 m, I = 0.083 kg m^2 per link)
ARM = dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=0.083, I2=0.083, g=9.81)


def _arm_matrices(x, p):
    """M(q) and n(q, q') = C(q, q') q' + g(q) of the planar two-link arm (x = q1, q1', q2,
    q2'), written from the textbook form (Spong, Robot Modeling and Control, 7.4)."""
    q1, dq1, q2, dq2 = x
    m1, m2, l1, lc1, lc2, i1, i2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1",
                                                       "I2", "g"))
    mass = np.array([
        [m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * np.cos(q2)) + i1 + i2,
         m2 * (lc2 ** 2 + l1 * lc2 * np.cos(q2)) + i2],
        [m2 * (lc2 ** 2 + l1 * lc2 * np.cos(q2)) + i2, m2 * lc2 ** 2 + i2]])
    h = -m2 * l1 * lc2 * np.sin(q2)
    coriolis = np.array([h * dq2 * dq1 + h * (dq1 + dq2) * dq2, -h * dq1 * dq1])
    gravity = np.array([(m1 * lc1 + m2 * l1) * g * np.cos(q1) + m2 * lc2 * g * np.cos(q1 + q2),
                        m2 * lc2 * g * np.cos(q1 + q2)])
    return mass, coriolis + gravity


def _arm_model(p):
    """(f(x, t), B(x)) of the arm: q'' = M^-1 (tau - n) = f + B tau."""
    def f(x, t):
        mass, n = _arm_matrices(x, p)
        return -np.linalg.solve(mass, n)

    def b(x):
        return np.linalg.inv(_arm_matrices(x, p)[0])
    return f, b


def _arm_scenario(**changes) -> ChannelsScenario:
    data = tomllib.loads(ARM_FILE.read_text())
    data["simulation"]["t_final"] = 1.0
    for dotted, value in changes.items():
        section, _, key = dotted.partition(".")
        *parents, leaf = key.split(".")
        table = data[section]
        for parent in parents:
            table = table.setdefault(parent, {})
        table[leaf] = value
    return smcde.scenario_from_dict(data)


def _switch(code: str, s: float, phi: float) -> float:
    if code == "sign":
        return float(np.sign(s))
    if code == "sat":
        return float(np.clip(s / phi, -1.0, 1.0))
    return float(np.tanh(s / phi))


def _check_against_oracle(result, *, f, b, f_hat, b_hat, d, y_d, samples):
    """The law, u = clip(v), and one hold of the plant and of each lambda_i, at ``samples``.

    ``f(x, t)``, ``f_hat(x, t)`` -> (m,); ``b(x)``, ``b_hat(x)`` -> (m, m); ``d(t)`` -> (m,);
    ``y_d[i](t)`` -> y_d_i^(0..n_i).
    """
    sc = result.scenario
    ts = result.problem.sample_time
    order, offsets, m = sc.order, sc.offsets, sc.outputs
    lo, hi = np.array(sc.u_min), np.array(sc.u_max)
    for k in samples:
        t, x, lam = result.t[k], result.x[k], result.lambda_[k]
        w = np.empty(m)
        for i, (n, o) in enumerate(zip(order, offsets)):
            a = np.diag(-np.array(sc.m[i])) + np.diag(np.ones(n - 1), 1)
            lam_i = lam[o:o + n]
            l1 = [(np.linalg.matrix_power(a, j) @ lam_i)[0] for j in range(n + 1)]
            ref = y_d[i](t)
            e = [x[o + j] - ref[j] - l1[j] for j in range(n)]
            c = np.array(sc.c[i])
            s = float(c @ e)
            np.testing.assert_allclose(result.e[k, i], e[0], rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(result.s[k, i], s, rtol=1e-10, atol=1e-12)
            w[i] = (-sum(c[j - 1] * e[j] for j in range(1, n)) + ref[n] + l1[n]
                    - f_hat(x, t)[i]
                    - sc.eta[i] * _switch(sc.switching, s, sc.boundary_layer[i])
                    - sc.k[i] * s)
        v = np.linalg.solve(b_hat(x), w)
        np.testing.assert_allclose(result.v[k], v, rtol=1e-9, atol=1e-9 * np.abs(v).max())
        u = np.clip(result.v[k], lo, hi)  # the clip of the logged v: exact
        np.testing.assert_array_equal(result.u[k], u)
        du = u - result.v[k]
        if k + 1 == len(result.t):
            continue
        plant = solve_ivp(lambda tt, xx, u=u: _plant_rate(xx, tt, u, f, b, d, order, offsets),
                          (t, t + ts), x, method="DOP853", rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(result.x[k + 1], plant.y[:, -1], rtol=0, atol=1e-9)
        drive = b_hat(x) @ du
        for i, (n, o) in enumerate(zip(order, offsets)):
            a = np.diag(-np.array(sc.m[i])) + np.diag(np.ones(n - 1), 1)
            gain = np.zeros(n)
            gain[-1] = drive[i] if sc.compensation == "paper" else 0.0
            aux = solve_ivp(lambda tt, ll, a=a, gain=gain: a @ ll + gain, (t, t + ts),
                            lam[o:o + n], method="DOP853", rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(result.lambda_[k + 1, o:o + n], aux.y[:, -1],
                                       rtol=1e-9, atol=1e-12)


def _plant_rate(x, t, u, f, b, d, order, offsets):
    out = np.empty_like(x)
    top = f(x, t) + b(x) @ u + d(t)
    for i, (n, o) in enumerate(zip(order, offsets)):
        out[o:o + n - 1] = x[o + 1:o + n]
        out[o + n - 1] = top[i]
    return out


def _samples(result, count: int = 12) -> np.ndarray:
    """Samples to check: the first saturated ones of every input, and others spread out."""
    sc = result.scenario
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    picks = [np.flatnonzero(saturated[:, j])[:4] for j in range(sc.outputs)]
    spread = np.linspace(0, len(result.t) - 1, count).astype(int)
    return np.unique(np.concatenate([*picks, spread, [len(result.t) - 2]]))


def test_arm_against_an_implementation_written_here():
    # an unknown payload: the plant's link 2 is 1.3 kg, the controller's model 1 kg
    sc = _arm_scenario(**{"plant.params.m2": 1.3, "controller.params": {"m2": 1.0}})
    result = smcde.simulate(sc)
    true, model = dict(ARM, m2=1.3), dict(ARM)
    f, b = _arm_model(true)
    f_hat, b_hat = _arm_model(model)
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated[:, 0].any() and saturated[:, 1].any()  # both torques saturate
    assert not saturated[result.t > 0.8].any()  # in the transient only (until 0.635 s)
    _check_against_oracle(
        result, f=f, b=b, f_hat=f_hat, b_hat=b_hat, d=lambda t: np.zeros(2),
        y_d=[lambda t: [0.5 * np.sin(t), 0.5 * np.cos(t), -0.5 * np.sin(t)],
             lambda t: [0.5 * np.cos(t), -0.5 * np.sin(t), -0.5 * np.cos(t)]],
        samples=_samples(result))


THREE = {
    "plant": {"outputs": 3, "order": [2, 1, 3],
              "f": ["-x2 - sin(x1) + 0.3*x3*x5", "-2*x3 + 0.5*cos(x4)",
                    "-x4 - 3*x5 - 3*x6 + 0.2*x1*x3"],
              "b": [["a*(2 + 0.3*cos(x1))", "0.4", "0.1*x3"], ["0.2", "1.5", "0.1"],
                    ["0.3*sin(x4)", "-0.2", "1 + 0.1*x5**2"]],
              "u_max": [1.5, 1.0, 2.0], "u_min": [-1.0, -1.0, -2.0],
              "disturbance": ["0.3*sin(2*t)", "0.2*cos(t)", "0.1*sin(3*t)"],
              "x0": [0.5, 0.0, 0.3, 0.2, 0.0, 0.0], "params": {"a": 1.0}},
    "reference": {"y_d": ["sin(t)", "0.5*cos(2*t)", "0.3*sin(t)"]},
    "controller": {"c": [[8.0, 1.0], [1.0], [20.0, 9.0, 1.0]],
                   "m": [[4.0, 6.0], [3.0], [2.0, 3.0, 4.0]],
                   "eta": [1.0, 0.5, 0.8], "k": [1.0, 0.0, 2.0],
                   "boundary_layer": [0.05, 0.02, 0.1], "switching": "tanh",
                   "params": {"a": 0.9}},
    "simulation": {"t_final": 1.0, "substeps": 2},
}


def _three_model(a):
    def f(x, t):
        return np.array([-x[1] - np.sin(x[0]) + 0.3 * x[2] * x[4],
                         -2 * x[2] + 0.5 * np.cos(x[3]),
                         -x[3] - 3 * x[4] - 3 * x[5] + 0.2 * x[0] * x[2]])

    def b(x):
        return np.array([[a * (2 + 0.3 * np.cos(x[0])), 0.4, 0.1 * x[2]], [0.2, 1.5, 0.1],
                         [0.3 * np.sin(x[3]), -0.2, 1 + 0.1 * x[4] ** 2]])
    return f, b


def test_three_channels_of_mixed_orders_against_an_implementation_written_here():
    result = smcde.simulate(smcde.scenario_from_dict(copy.deepcopy(THREE)))
    f, b = _three_model(1.0)
    _, b_hat = _three_model(0.9)
    sc = result.scenario
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated.any(axis=0).all()  # every input saturates
    _check_against_oracle(
        result, f=f, b=b, f_hat=f, b_hat=b_hat,
        d=lambda t: np.array([0.3 * np.sin(2 * t), 0.2 * np.cos(t), 0.1 * np.sin(3 * t)]),
        y_d=[lambda t: [np.sin(t), np.cos(t), -np.sin(t)],
             lambda t: [0.5 * np.cos(2 * t), -np.sin(2 * t)],
             lambda t: [0.3 * np.sin(t), 0.3 * np.cos(t), -0.3 * np.sin(t), -0.3 * np.cos(t)]],
        samples=_samples(result))
    assert list(result.table().shape) == [len(result.t), len(channels_columns(sc.order))]


# --- invariants ----------------------------------------------------------------------------

def _first_saturation(result) -> int:
    sc = result.scenario
    saturated = ((result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))).any(axis=1)
    return int(np.argmax(saturated)) if saturated.any() else len(result.t)


def test_inputs_within_limits_and_lambda_zero_until_a_saturation():
    # on the reference at t = 0; y_d_2' = 8 t outgrows the limits from about t = 0.12 s
    data = _two(switching="sat")
    data["reference"]["y_d"] = ["0", "4*t**2"]
    result = smcde.simulate(smcde.scenario_from_dict(data))
    sc = result.scenario
    assert np.all(result.u <= np.array(sc.u_max)) and np.all(result.u >= np.array(sc.u_min))
    first = _first_saturation(result)
    assert 0 < first < len(result.t)
    # logged before the sample: lambda is 0 up to the first saturated sample, then driven
    assert np.all(result.lambda_[:first + 1] == 0.0)
    assert np.any(result.lambda_[first + 1] != 0.0)


def test_lambda_of_a_channel_stays_zero_when_its_row_of_b_hat_sees_no_saturation():
    """lambda_i is driven by (B_hat delta_u)_i: with row 2 of B_hat coupled only to input 2,
    which never saturates (limits far away), lambda_2 stays 0 while the others move."""
    data = copy.deepcopy(THREE)
    data["plant"]["b"][1] = ["0", "1.5", "0"]
    data["plant"]["u_max"][1], data["plant"]["u_min"][1] = 100.0, -100.0
    result = smcde.simulate(smcde.scenario_from_dict(data))
    sc = result.scenario
    assert not np.any(np.abs(result.delta_u[:, 1]) > 0)
    o = sc.offsets[1]
    assert np.all(result.lambda_[:, o] == 0.0)
    assert np.any(result.lambda_[:, sc.offsets[0]] != 0.0)
    assert np.any(result.lambda_[:, sc.offsets[2]] != 0.0)


def test_no_compensation_keeps_every_lambda_zero():
    data = copy.deepcopy(THREE)
    data["controller"]["compensation"] = "none"
    result = smcde.simulate(smcde.scenario_from_dict(data))
    assert np.any(result.delta_u != 0.0)
    assert np.all(result.lambda_ == 0.0)


def _two(**controller) -> dict:
    return {"plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.2"], ["0.1", "1"]],
                      "u_max": [1.0, 1.0], "x0": [0.0, 0.0]},
            "reference": {"y_d": ["1", "sin(t)"]},
            "controller": {"eta": [0.5, 0.5], **controller},
            "simulation": {"t_final": 0.5}}


@pytest.mark.parametrize(("b_hat", "when"), [
    ([["1", "1"], ["1", "1"]], "t = 0 s"),
    ([["1", "1"], ["1", "1 + 1e-13"]], "t = 0 s"),
    ([["1", "0"], ["0", "0.3 - min(x1, 0.3)"]], r"t = 0\.[1-9]\d* s"),
    ([["1", "0"], ["0", "sqrt(x1 - 0.2)"]], "t = 0 s"),
], ids=["singular", "ill-conditioned", "singular along the run", "not finite"])
def test_a_singular_b_hat_stops_the_run_with_a_clear_error(b_hat, when):
    sc = smcde.scenario_from_dict(_two(b_hat=b_hat))
    with pytest.raises(SimulationError, match=r"B_hat\(x\) is singular or ill-conditioned "
                       rf"at {when}.*rcond_1 = .* < 1e-10") as caught:
        smcde.simulate(sc)
    assert "\n" not in str(caught.value)


@settings(max_examples=12, deadline=None)
@given(eta=st.floats(0.0, 2.0), limit=st.floats(0.05, 1.0), coupling=st.floats(-0.5, 0.5),
       x0=st.floats(-1.0, 1.0))
def test_property_limits_and_lambda_until_saturation(eta, limit, coupling, x0):
    data = _two()
    data["plant"]["b"] = [["1", repr(coupling)], [repr(-coupling), "2"]]
    data["plant"]["u_max"] = [limit, 2 * limit]
    data["plant"]["x0"] = [x0, -x0]
    data["controller"]["eta"] = [eta, eta]
    data["controller"]["switching"] = "sat"
    data["simulation"]["t_final"] = 0.2
    result = smcde.simulate(smcde.scenario_from_dict(data))
    sc = result.scenario
    assert np.all(np.abs(result.u) <= np.array(sc.u_max))
    first = _first_saturation(result)
    assert np.all(result.lambda_[:first + 1] == 0.0)
    again = smcde.simulate(smcde.scenario_from_dict(data))
    np.testing.assert_array_equal(again.x, result.x)


def test_the_arm_numbers_of_the_docs_page():
    """docs/many-inputs.md quotes these numbers of benchmarks/mimo/arm.toml (10 s)."""
    result = smcde.simulate(smcde.load_scenario(ARM_FILE))
    first, second = channels_metrics(result).channels
    assert (round(100 * first.saturated_fraction, 1), round(100 * second.saturated_fraction, 1)) \
        == (2.3, 0.9)
    assert f"{first.max_abs_tracking_error_second_half:.2g}" == "4.8e-06"
    assert f"{second.max_abs_tracking_error_second_half:.2g}" == "1.5e-05"
    assert (first.time_to_accuracy, second.time_to_accuracy) == (1.349, 1.544)
    sc = result.scenario
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated[0].all()  # both torques saturate at the start


def test_the_payload_run_of_the_docs_page_saturates_until_0_64_s():
    result = smcde.simulate(_arm_scenario(**{"plant.params.m2": 1.3,
                                             "controller.params": {"m2": 1.0}}))
    sc = result.scenario
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    last = max(result.t[np.flatnonzero(saturated[:, j])[-1]] for j in range(2))
    assert f"{last:.2f}" == "0.64"


def test_a_diverging_run_stops_with_the_time_and_the_state():
    data = _two()
    data["plant"]["f"] = ["50*x1", "0"]
    data["plant"]["x0"] = [1.0, 0.0]
    data["plant"]["u_max"] = [0.1, 0.1]
    with pytest.raises(SimulationError, match=r"^the run diverged at t = 0\.2\d* s: state "
                       r"\[.*\] is above simulation.state_limit = 1e\+06") as caught:
        smcde.simulate(smcde.scenario_from_dict(data))
    assert "\n" not in str(caught.value)


@settings(max_examples=10, deadline=None)
@given(order=st.integers(1, 3), b=st.floats(0.5, 5.0), ratio=st.floats(0.7, 1.3),
       limit=st.floats(0.2, 2.0), eta=st.floats(0.1, 3.0), k=st.floats(0.0, 2.0),
       switching=st.sampled_from(["sat", "tanh"]), paper=st.booleans(),
       x0=st.floats(-1.0, 1.0))
def test_property_one_channel_is_todays_loop_bit_for_bit(order, b, ratio, limit, eta, k,
                                                         switching, paper, x0):
    c = {1: [1.0], 2: [6.0, 1.0], 3: [12.0, 7.0, 1.0]}[order]
    data = {"plant": {"order": order, "f": "-0.5*x1 + 0.1*sin(t)", "b": b, "u_max": limit,
                      "disturbance": "0.2*cos(2*t)", "x0": [x0] + [0.0] * (order - 1)},
            "reference": {"y_d": "sin(t)"},
            "controller": {"eta": eta, "k": k, "c": c, "switching": switching,
                           "b_hat": b * ratio, "compensation": "paper" if paper else "none"},
            "simulation": {"t_final": 0.2}}
    today = smcde.simulate(smcde.scenario_from_dict(data))
    many = smcde.simulate(smcde.scenario_from_dict(_one_channel(data)))
    np.testing.assert_array_equal(many.x, today.x)
    np.testing.assert_array_equal(many.lambda_, today.lambda_)
    np.testing.assert_array_equal(many.v[:, 0], today.v)
    np.testing.assert_array_equal(many.accumulators[0], today.accumulators)
