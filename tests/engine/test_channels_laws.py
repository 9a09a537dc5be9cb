"""Super-twisting and the compensations per channel (docs/many-inputs.md, "Super-twisting
per channel"): m = 1 against today's single-input loop bit for bit, m > 1 against an
implementation written here (the law from the logged x and lambda, the integral w_i and
the state xi_i recomputed here from the logged s and delta_u, u = clip(v), one hold of the
plant and of every lambda_i by SciPy's DOP853), |u| within limits, and a diagonal B where
every channel is its own single-input loop."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import smcde
from smcde.engine.channels_simulate import channels_metrics, run_channels_problem
from smcde.errors import ScenarioError
from smcde.model.channels import resolve_channels
from smcde.scenario.channels import ChannelsScenario

from .test_channels_kernel import (
    ARM,
    SINGLE,
    THREE,
    _arm_model,
    _arm_scenario,
    _one_channel,
    _plant_rate,
    _samples,
    _switch,
    _three_model,
)

# --- m = 1 in the multi-input form against today's single-input loop ---------------------

#: (law, compensation, the gains as the single-input scenario writes them)
VARIANTS = {
    "super-twisting, clamping": ("super-twisting", "clamping", {"k1": 3.0, "k2": 40.0}),
    "super-twisting, back-calculation": ("super-twisting", "back-calculation",
                                         {"k1": 3.0, "k2": 40.0, "antiwindup_gain": 0.7}),
    "super-twisting, paper": ("super-twisting", "paper", {"k1": 2.0, "k2": 25.0}),
    "super-twisting, none": ("super-twisting", "none", {"k1": 2.0, "k2": 25.0}),
    "super-twisting, chen-ge-ren": ("super-twisting", "chen-ge-ren",
                                    {"k1": 2.0, "k2": 25.0, "aux_gain": 3.0}),
    "smc, deadzone": ("smc", "deadzone", {"deadzone": 0.05}),
    "smc, chen-ge-ren (defaults)": ("smc", "chen-ge-ren", {}),
}


def _with_law(data: dict, law: str, compensation: str, gains: dict) -> tuple[dict, dict]:
    data = copy.deepcopy(data)
    if data["plant"]["order"] == 1:  # start 2 away from y_d: the limit is reached
        data["plant"]["x0"] = [3.0]
    single = copy.deepcopy(data)
    single["controller"].update(law=law, compensation=compensation, **gains)
    many = _one_channel(data)
    many["controller"].update(law=law, compensation=compensation,
                              **{key: [value] for key, value in gains.items()})
    return single, many


@pytest.mark.parametrize("variant", list(VARIANTS.values()), ids=list(VARIANTS))
@pytest.mark.parametrize("data", list(SINGLE.values()), ids=list(SINGLE))
def test_one_channel_is_todays_loop_bit_for_bit(data, variant):
    single, many = _with_law(data, *variant)
    today = smcde.simulate(smcde.scenario_from_dict(single))
    sc = smcde.scenario_from_dict(many)
    assert isinstance(sc, ChannelsScenario)
    result = run_channels_problem(resolve_channels(sc))
    assert np.any(today.delta_u != 0.0)  # the compensation has something to do
    for name in ("x", "lambda_"):
        np.testing.assert_array_equal(getattr(result, name), getattr(today, name),
                                      err_msg=name)
    for name in ("e", "s", "v", "u", "delta_u"):
        np.testing.assert_array_equal(getattr(result, name)[:, 0], getattr(today, name),
                                      err_msg=name)
    np.testing.assert_array_equal(result.accumulators[0], today.accumulators)


# --- m > 1 against an implementation written here ----------------------------------------

def _check(result, *, f, b, f_hat, b_hat, d, y_d, samples):
    """Every sample's law recomputed here; at ``samples`` the plant's and lambda's hold.

    w_i (super-twisting) and xi_i (chen-ge-ren) are recomputed here sample by sample from
    the logged s, v and delta_u, by the rules of docs/many-inputs.md."""
    sc = result.scenario
    ts = result.problem.sample_time
    order, offsets, m = sc.order, sc.offsets, sc.outputs
    lo, hi = np.array(sc.u_min), np.array(sc.u_max)
    twisting = sc.law == "super-twisting"
    comp = sc.compensation
    cgr = comp == "chen-ge-ren"
    k1, k2 = np.array(sc.k1 or [0.0] * m), np.array(sc.k2 or [0.0] * m)
    k_aw = np.array(sc.antiwindup_gain or [0.0] * m)
    kappa = np.array(sc.aux_gain or [0.0] * m)
    threshold = np.array(sc.aux_threshold or [0.0] * m)
    dead = np.array(sc.deadzone or [0.0] * m)
    w_int, xi = np.zeros(m), np.zeros(m)
    clamped = 0
    check = set(int(k) for k in samples)
    for k in range(len(result.t) - 1):
        t, x, lam = result.t[k], result.x[k], result.lambda_[k]
        bh = b_hat(x)
        big_m = np.empty(m)
        s_all = np.empty(m)
        for i, (n, o) in enumerate(zip(order, offsets)):
            a = np.diag(-np.array(sc.m[i])) + np.diag(np.ones(n - 1), 1)
            lam_i = lam[o:o + n]
            l1 = [(np.linalg.matrix_power(a, j) @ lam_i)[0] for j in range(n + 1)]
            ref = y_d[i](t)
            e = [x[o + j] - ref[j] - l1[j] for j in range(n)]
            c = np.array(sc.c[i])
            s = float(c @ e)
            s_all[i] = s
            np.testing.assert_allclose(result.s[k, i], s, rtol=1e-10, atol=1e-11)
            sigma = result.s[k, i] - xi[i]  # the logged s: the signs below are the code's
            if twisting:
                reach = k1[i] * np.sqrt(abs(sigma)) * np.sign(sigma) - w_int[i]
            else:
                reach = sc.eta[i] * _switch(sc.switching, sigma, sc.boundary_layer[i])
            big_m[i] = (-sum(c[j - 1] * e[j] for j in range(1, n)) + ref[n] + l1[n]
                        - f_hat(x, t)[i] - reach - sc.k[i] * sigma - kappa[i] * xi[i] * cgr)
        v = np.linalg.solve(bh, big_m)
        np.testing.assert_allclose(result.v[k], v, rtol=1e-8, atol=1e-8 * np.abs(v).max())
        u = np.clip(result.v[k], lo, hi)  # the clip of the logged v: exact
        np.testing.assert_array_equal(result.u[k], u)
        du = u - result.v[k]
        share = bh @ du
        if comp == "deadzone":
            zone = np.sign(du) * np.maximum(np.abs(du) - dead, 0.0)
            drive = bh @ zone
        else:
            drive = share
        if k in check:
            plant = solve_ivp(lambda tt, xx, u=u: _plant_rate(xx, tt, u, f, b, d, order,
                                                              offsets),
                              (t, t + ts), x, method="DOP853", rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(result.x[k + 1], plant.y[:, -1], rtol=0, atol=1e-9)
            for i, (n, o) in enumerate(zip(order, offsets)):
                a = np.diag(-np.array(sc.m[i])) + np.diag(np.ones(n - 1), 1)
                gain = np.zeros(n)
                gain[-1] = drive[i] if comp in ("paper", "deadzone") else 0.0
                aux = solve_ivp(lambda tt, ll, a=a, gain=gain: a @ ll + gain, (t, t + ts),
                                lam[o:o + n], method="DOP853", rtol=1e-12, atol=1e-14)
                np.testing.assert_allclose(result.lambda_[k + 1, o:o + n], aux.y[:, -1],
                                           rtol=1e-9, atol=1e-12)
        sigma = result.s[k] - xi
        if twisting:
            step = -ts * k2 * np.sign(sigma)
            if comp == "clamping":
                clamped += int(np.sum(step * share < 0))
                step = np.where(step * share < 0, 0.0, step)
            w_int = w_int + step + ts * k_aw * share
        if cgr:
            rho = np.where(np.abs(xi) >= threshold,
                           (np.abs(sigma * share) + 0.5 * share ** 2) / np.where(xi == 0, 1, xi)
                           ** 2, 0.0)
            xi = (xi + ts * share) / (1 + ts * (kappa + rho))
        if comp not in ("paper", "deadzone"):
            assert np.all(result.lambda_[k + 1] == 0.0)
    assert clamped > 0 or comp != "clamping"  # the rule was exercised, not only its default


def _arm_twisting(**changes):
    base = {"plant.params.m2": 1.3, "controller.params": {"m2": 1.0},
            "controller.law": "super-twisting", "controller.k1": [6.0, 6.0],
            "controller.k2": [30.0, 30.0]}
    return _arm_scenario(**{**base, **changes})


ARM_REF = [lambda t: [0.5 * np.sin(t), 0.5 * np.cos(t), -0.5 * np.sin(t)],
           lambda t: [0.5 * np.cos(t), -0.5 * np.sin(t), -0.5 * np.cos(t)]]


@pytest.mark.parametrize("changes", [
    {}, {"controller.compensation": "back-calculation",
         "controller.antiwindup_gain": [0.05, 0.1]},
    {"controller.compensation": "paper"}],
    ids=["clamping", "back-calculation", "paper"])
def test_arm_super_twisting_against_an_implementation_written_here(changes):
    sc = _arm_twisting(**changes)
    result = smcde.simulate(sc)
    f, b = _arm_model(dict(ARM, m2=1.3))
    f_hat, b_hat = _arm_model(dict(ARM))
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated[:, 0].any() and saturated[:, 1].any()  # both torques saturate
    _check(result, f=f, b=b, f_hat=f_hat, b_hat=b_hat, d=lambda t: np.zeros(2), y_d=ARM_REF,
           samples=_samples(result, 6))
    assert np.all(result.u <= np.array(sc.u_max)) and np.all(result.u >= np.array(sc.u_min))


THREE_REF = [lambda t: [np.sin(t), np.cos(t), -np.sin(t)],
             lambda t: [0.5 * np.cos(2 * t), -np.sin(2 * t)],
             lambda t: [0.3 * np.sin(t), 0.3 * np.cos(t), -0.3 * np.sin(t), -0.3 * np.cos(t)]]


@pytest.mark.parametrize("controller", [
    {"law": "super-twisting", "k1": [6.0, 1.5, 12.0], "k2": [40.0, 10.0, 80.0]},
    {"law": "super-twisting", "compensation": "back-calculation", "k1": [2.0, 1.5, 3.0],
     "k2": [20.0, 10.0, 30.0], "antiwindup_gain": [0.2, 0.5, 0.1]},
    {"compensation": "deadzone", "deadzone": [0.05, 0.02, 0.1]},
    {"compensation": "chen-ge-ren"},
    {"law": "super-twisting", "compensation": "chen-ge-ren", "k1": [2.0, 1.5, 3.0],
     "k2": [20.0, 10.0, 30.0], "aux_gain": [2.0, 1.0, 3.0], "aux_threshold": [0.05, 0.01, 0.1]},
], ids=["twisting-clamping", "twisting-back-calculation", "smc-deadzone", "smc-chen-ge-ren",
        "twisting-chen-ge-ren"])
def test_three_channels_of_mixed_orders_against_an_implementation_written_here(controller):
    data = copy.deepcopy(THREE)
    data["controller"].update(controller)
    sc = smcde.scenario_from_dict(data)
    result = smcde.simulate(sc)
    f, b = _three_model(1.0)
    _, b_hat = _three_model(0.9)
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated.any(axis=0).all()  # every input saturates
    _check(result, f=f, b=b, f_hat=f, b_hat=b_hat,
           d=lambda t: np.array([0.3 * np.sin(2 * t), 0.2 * np.cos(t), 0.1 * np.sin(3 * t)]),
           y_d=THREE_REF, samples=_samples(result, 6))
    assert np.all(result.u <= np.array(sc.u_max)) and np.all(result.u >= np.array(sc.u_min))


# --- a diagonal B: every channel is its own single-input loop ---------------------------

DIAGONAL = {
    "plant": {"outputs": 2, "order": [2, 1], "f": ["-x2 - sin(x1)", "-2*x3"],
              "b": [["3", "0"], ["0", "-1.5"]], "u_max": [1.0, 0.8], "u_min": [-1.5, -0.8],
              "disturbance": ["0.4*sin(3*t)", "0.2*cos(t)"], "x0": [0.5, 0.0, 0.3]},
    "reference": {"y_d": ["sin(2*t)", "0.5*cos(t)"]},
    "controller": {"law": "super-twisting", "c": [[6.0, 1.0], [1.0]], "eta": [1.0, 1.0],
                   "k": [1.0, 0.5], "k1": [3.0, 2.0], "k2": [30.0, 15.0],
                   "b_hat": [["2.7", "0"], ["0", "-1.6"]]},
    "simulation": {"t_final": 1.0, "substeps": 2},
}


def _channel_alone(data: dict, i: int) -> dict:
    p, c = data["plant"], data["controller"]
    n = p["order"][i]
    o = sum(p["order"][:i])
    rename = {f"x{o + j + 1}": f"x{j + 1}" for j in range(n)}
    f = p["f"][i]
    for old, new in rename.items():
        f = f.replace(old, new)
    single = {"plant": {"order": n, "f": f, "b": float(p["b"][i][i]), "u_max": p["u_max"][i],
                        "u_min": p["u_min"][i], "disturbance": p["disturbance"][i],
                        "x0": p["x0"][o:o + n]},
              "reference": {"y_d": data["reference"]["y_d"][i]},
              "controller": {key: c[key][i] for key in ("c", "eta", "k", "k1", "k2",
                                                          "antiwindup_gain", "deadzone")
                             if key in c},
              "simulation": data["simulation"]}
    single["controller"].update(law=c.get("law", "smc"),
                                compensation=c.get("compensation", "clamping"),
                                b_hat=float(c["b_hat"][i][i]))
    return single


@pytest.mark.parametrize("compensation", ["clamping", "back-calculation", "paper"])
def test_diagonal_b_each_channel_is_its_single_input_loop(compensation):
    data = copy.deepcopy(DIAGONAL)
    data["controller"]["compensation"] = compensation
    if compensation == "back-calculation":
        data["controller"]["antiwindup_gain"] = [0.3, 0.6]
    result = smcde.simulate(smcde.scenario_from_dict(data))
    assert np.all(np.any(result.delta_u != 0.0, axis=0))  # both inputs saturate
    for i, o in enumerate(result.scenario.offsets):
        n = result.scenario.order[i]
        alone = smcde.simulate(smcde.scenario_from_dict(_channel_alone(data, i)))
        np.testing.assert_array_equal(result.x[:, o:o + n], alone.x)
        np.testing.assert_array_equal(result.lambda_[:, o:o + n], alone.lambda_)
        for name in ("s", "v", "u", "delta_u"):
            np.testing.assert_array_equal(getattr(result, name)[:, i], getattr(alone, name),
                                          err_msg=name)


# --- the keys -----------------------------------------------------------------------------

@pytest.mark.parametrize(("controller", "match"), [
    ({"law": "super-twisting", "k2": [1.0, 1.0]}, r"controller\.k1: is required for "
     r"super-twisting with many inputs: a list of 2 numbers"),
    ({"law": "super-twisting", "k1": [1.0], "k2": [1.0, 1.0]},
     r"controller\.k1: = \[1\.0\] is invalid: expected a list of 2 numbers"),
    ({"law": "super-twisting", "k1": [1.0, -1.0], "k2": [1.0, 1.0]},
     r"controller\.k1\[1\]: = -1"),
    ({"law": "super-twisting", "compensation": "back-calculation", "k1": [1.0, 1.0],
      "k2": [1.0, 1.0]}, r"controller\.antiwindup_gain: is required for compensation = "
     r'"back-calculation"'),
    ({"compensation": "deadzone"}, r"controller\.deadzone: is required for compensation = "
     r'"deadzone"'),
    ({"compensation": "clamping"}, r'controller\.compensation: = .clamping. is invalid: '
     r'expected "none" \| "paper" \| "deadzone" \| "chen-ge-ren" \(for law = "smc"\)'),
])
def test_bad_keys_are_named(controller, match):
    data = {"plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.2"], ["0.1", "1"]],
                      "u_max": [1.0, 1.0]},
            "reference": {"y_d": ["1", "sin(t)"]},
            "controller": {"eta": [0.5, 0.5], **controller}}
    with pytest.raises(ScenarioError, match=match):
        smcde.scenario_from_dict(data)


def test_super_twisting_defaults_to_clamping_and_ignores_other_gains():
    sc = smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0"], ["0", "1"]],
                  "u_max": [1.0, 1.0]},
        "reference": {"y_d": ["0", "0"]},
        "controller": {"eta": [0.5, 0.5], "law": "super-twisting", "k1": [1.0, 2.0],
                       "k2": [3.0, 4.0], "deadzone": [0.1, 0.1]}})
    assert (sc.compensation, sc.k1, sc.k2, sc.antiwindup_gain, sc.deadzone) == \
        ("clamping", (1.0, 2.0), (3.0, 4.0), (0.0, 0.0), ())


# --- what is not printed or analysed for m > 1 is refused ---------------------------------

@pytest.mark.parametrize(("controller", "match"), [
    ({"law": "super-twisting", "k1": [1.0, 1.0], "k2": [2.0, 2.0]},
     r"controller\.law: = 'super-twisting': the C export"),
    ({"compensation": "deadzone", "deadzone": [0.1, 0.1]},
     r"controller\.compensation: = 'deadzone': the C export"),
], ids=["super-twisting", "deadzone"])
def test_c_export_and_feasibility_refuse_what_they_do_not_print(controller, match):
    from smcde.export.c_channels import channels_c_source

    sc = smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.2"], ["0.1", "1"]],
                  "u_max": [1.0, 1.0]},
        "reference": {"y_d": ["1", "sin(t)"]},
        "controller": {"eta": [0.5, 0.5], **controller}, "simulation": {"t_final": 0.1}})
    with pytest.raises(ScenarioError, match=match):
        channels_c_source(sc, prefix="smcde", header_name="smcde_controller.h", version="0")
    with pytest.raises(ScenarioError, match=match.replace("the C export",
                                                          "the multi-input feasibility")):
        smcde.feasibility(sc)


@pytest.mark.parametrize("changes", [
    {}, {"controller.compensation": "back-calculation",
         "controller.antiwindup_gain": [0.05, 0.1]}], ids=["clamping", "back-calculation"])
def test_the_stepping_controller_replays_super_twisting_bit_for_bit(changes):
    sc = _arm_twisting(**changes)
    result = smcde.simulate(sc)
    ctrl = smcde.DiscreteController(sc)
    for k, (t, x) in enumerate(zip(result.t, result.x)):
        np.testing.assert_array_equal(ctrl.step(float(t), x), result.u[k])
        np.testing.assert_array_equal(ctrl.state.v, result.v[k])
    assert ctrl.faults == 0


@settings(max_examples=12, deadline=None)
@given(k1=st.lists(st.floats(0.1, 10.0), min_size=2, max_size=2),
       k2=st.lists(st.floats(0.1, 50.0), min_size=2, max_size=2),
       limit=st.lists(st.floats(0.1, 2.0), min_size=2, max_size=2),
       compensation=st.sampled_from(["clamping", "back-calculation", "paper", "none"]))
def test_super_twisting_inputs_stay_within_their_limits(k1, k2, limit, compensation):
    controller = {"eta": [0.5, 0.5], "law": "super-twisting", "k1": k1, "k2": k2,
                  "compensation": compensation}
    if compensation == "back-calculation":
        controller["antiwindup_gain"] = [0.5, 0.5]
    sc = smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.4"], ["-0.3", "1.2"]],
                  "u_max": limit, "u_min": [-2 * v for v in limit], "x0": [1.0, -1.0]},
        "reference": {"y_d": ["sin(3*t)", "0"]}, "controller": controller,
        "simulation": {"t_final": 0.2}})
    result = smcde.simulate(sc)
    assert np.all(result.u <= np.array(limit)) and np.all(result.u >= -2 * np.array(limit))
    assert np.all(np.isfinite(result.v))
    if compensation != "paper":
        assert np.all(result.lambda_ == 0.0)


def test_the_compensation_study_of_a_super_twisting_scenario_runs_what_it_labels():
    sc = smcde.scenario_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.2"], ["0.1", "1"]],
                  "u_max": [1.0, 1.0], "x0": [0.0, 0.0]},
        "reference": {"y_d": ["1", "sin(t)"]},
        "controller": {"eta": [0.5, 0.5], "law": "super-twisting", "k1": [1.0, 1.0],
                       "k2": [2.0, 2.0]}, "simulation": {"t_final": 0.5}})
    study = smcde.compare_compensation(sc)
    for variant in study.variants:
        assert variant.law == "smc"
        eq14 = smcde.simulate(sc.with_values({"controller.law": "smc",
                                              "controller.compensation": variant.compensation}))
        assert variant.worst["rms_tracking_error"] == \
            channels_metrics(eq14).worst.rms_tracking_error


def test_tuning_a_gain_super_twisting_does_not_read_is_refused():
    with pytest.raises(ScenarioError, match=r"tune\.bounds\.eta: .*super-twisting reads k "
                       r"and c of the tunable gains, not eta"):
        smcde.scenario_from_dict({
            "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0"], ["0", "1"]],
                      "u_max": [1.0, 1.0]},
            "reference": {"y_d": ["0", "0"]},
            "controller": {"eta": [0.5, 0.5], "law": "super-twisting", "k1": [1.0, 1.0],
                           "k2": [1.0, 1.0]},
            "tune": {"bounds": {"eta": [0.5, 5.0], "k": [0.0, 3.0]}}})
