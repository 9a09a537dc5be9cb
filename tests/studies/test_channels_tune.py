"""Tuning a multi-input scenario: the cost per channel against single runs computed here,
what tune reports against re-simulating tuned.toml, the no-worse guard per channel,
determinism, the coordinates of mixed orders, and the one-line refusals."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcde
from smcde.cli import main
from smcde.engine.channels_simulate import channels_metrics
from smcde.errors import ResumeError
from smcde.runtime.checkpoint import Checkpoint
from smcde.scenario.channels import channels_from_dict
from smcde.studies.channels_tune import (
    _as_gains,
    _initial_theta,
    _worst_ratio,
    channels_tuning_variables,
)
from smcde.studies.tune import tune, tune_cost

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"
#: the arm over 1 s (both torques saturate at the start), 5 members, 2 generations
TUNE = {"simulation.t_final": 1.0, "tune.population": 5, "tune.generations": 2,
        "tune.seed": 3, "tune.bounds": {"eta": [0.5, 5.0], "c": [3.0, 20.0]}}


@pytest.fixture(scope="module")
def arm():
    return smcde.load_scenario(ARM_FILE).with_values(TUNE)


@pytest.fixture(scope="module")
def result(arm):
    return tune(arm, workers=2)


def _terms(scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ISE_i, TV(u_i) and the second-half max |y_i - y_d_i| of one run, from its logged
    trajectory (not the kernel's accumulators)."""
    run = smcde.simulate(scenario)
    err = run.tracking_error
    ts = scenario.simulation.sample_time
    ise = np.sum(err ** 2, axis=0) * ts
    tv = np.sum(np.abs(np.diff(run.u, axis=0)), axis=0)
    half = run.t >= 0.5 * run.t[-1]
    return ise, tv, np.max(np.abs(err[half]), axis=0)


def test_the_reported_cost_and_errors_are_those_of_single_runs_of_the_scenarios(
        arm, result, tmp_path):
    assert not result.kept_untuned and result.fun < result.initial_cost
    path = tmp_path / "tuned.toml"
    path.write_text(result.scenario.to_toml())
    tuned = smcde.load_scenario(path)  # what a user re-runs: lists per channel
    assert list(tuned.eta) == result.x["eta"] and [list(c) for c in tuned.c] == result.x["c"]
    assert list(tuned.tune.ise_scale) == list(result.scales.ise)
    ise0, tv0, half0 = _terms(arm)
    ise1, tv1, half1 = _terms(tuned)
    # the untuned gains cost 1 + 1 per channel; the tuned ones on the untuned scales
    assert result.initial_cost == pytest.approx(2 * arm.outputs, rel=1e-12)
    want = np.sum(ise1 / ise0 + tv1 / tv0)
    np.testing.assert_allclose(result.fun, want, rtol=1e-9)
    np.testing.assert_allclose(result.scales.ise, ise0, rtol=1e-9)
    np.testing.assert_allclose(result.scales.tv, tv0, rtol=1e-9)
    np.testing.assert_allclose(result.second_half[0], half1, rtol=1e-9)
    np.testing.assert_allclose(result.initial_second_half[0], half0, rtol=1e-9)
    # and tune_cost of the two scenarios (the batch, as tune runs it) to the bit
    again, before = tune_cost(tuned), tune_cost(arm)
    assert again.fun == result.fun and before.fun == result.initial_cost
    np.testing.assert_array_equal(again.second_half, result.second_half)
    np.testing.assert_array_equal(before.second_half, result.initial_second_half)
    np.testing.assert_array_equal(again.channel_costs, result.channel_costs)
    # the metrics of a single run say the same
    metrics = channels_metrics(smcde.simulate(tuned))
    assert [c.max_abs_tracking_error_second_half for c in metrics.channels] == \
        result.second_half[0].tolist()


def test_the_numbers_docs_many_inputs_states(result):
    page = " ".join((ARM_FILE.parents[2] / "docs" / "many-inputs.md").read_text().split())
    found = re.search(r"the cost goes from (\S+) to (\S+) and the second-half errors from "
                      r"(\S+) to (\S+) and (\S+) to (\S+) rad", page)
    assert found, "docs/many-inputs.md no longer states the tuned arm's numbers"
    stated = [float(v) for v in found.groups()]
    computed = [result.initial_cost, result.fun, result.initial_second_half[0, 0],
                result.second_half[0, 0], result.initial_second_half[0, 1],
                result.second_half[0, 1]]
    for text, value in zip(stated, computed):
        assert float(f"{value:.4g}") == pytest.approx(text, rel=1e-12), (text, value)


def test_no_channel_s_second_half_gets_worse(result):
    assert np.all(result.second_half <= result.initial_second_half)


def test_the_guard_compares_every_channel_of_every_plant():
    initial = np.array([[1.0, 2.0], [4.0, np.inf]])      # plants x channels
    half = np.array([[[0.5, 2.2], [1.0, 9.0]],           # channel 2 of plant 1: 1.1
                     [[0.9, 1.0], [4.4, 1.0]],           # channel 1 of plant 2: 1.1
                     [[0.0, 0.0], [0.0, 99.0]]])         # untuned diverged there: 1
    # (a ratio of 1 is no penalty: the guard bites above 1)
    np.testing.assert_allclose(_worst_ratio(half, initial[None]), [1.1, 1.1, 1.0])
    zero = np.array([[0.0, 1.0]])
    assert _worst_ratio(np.array([[[1e-9, 1.0]]]), zero[None])[0] == np.inf
    assert _worst_ratio(np.array([[[0.0, 0.5]]]), zero[None])[0] == 1.0


def test_the_worst_over_channels_and_written_weights(arm):
    worst = arm.with_values({"tune.over_channels": "worst"})
    ise, tv, _ = _terms(arm)
    assert tune_cost(worst).fun == pytest.approx(2.0, rel=1e-12)  # max of 1 + 1 and 1 + 1
    weighed = arm.with_values({"tune.weight_ise": 3.0, "tune.weight_tv": 0.01})
    cost = tune_cost(weighed)
    assert cost.scales.source == "weights"
    np.testing.assert_allclose(cost.fun, np.sum(3.0 * ise + 0.01 * tv), rtol=1e-9)
    np.testing.assert_allclose(cost.channel_costs[0], 3.0 * ise + 0.01 * tv, rtol=1e-9)
    worst_weighed = weighed.with_values({"tune.over_channels": "worst"})
    np.testing.assert_allclose(tune_cost(worst_weighed).fun, np.max(3.0 * ise + 0.01 * tv),
                               rtol=1e-9)


MIXED = {
    "plant": {"outputs": 3, "order": [2, 1, 3], "b": [["2", "0.3", "0"], ["0", "1", "0.2"],
                                                       ["0.1", "0", "1.5"]],
              "f": ["-x2", "0", "-x4 - x5"], "u_max": [5.0, 3.0, 8.0]},
    "reference": {"y_d": ["0.5*sin(t)", "0.2", "0.3*sin(2*t)"]},
    "controller": {"eta": [1.0, 1.0, 1.0], "c": [[5.0, 1.0], [1.0], [6.0, 5.0, 1.0]],
                   "switching": "sat"},
    "simulation": {"t_final": 1.0, "sample_time": 0.002},
}


def test_the_coordinates_of_mixed_orders_and_their_tuned_values():
    sc = channels_from_dict(MIXED).with_values({"tune.bounds": {
        "c": [[2.0, 9.0], [], [[3.0, 12.0], [2.0, 9.0]]], "m": [1.0, 8.0],
        "k": [[0.0, 1.0], [0.0, 2.0], [0.5, 3.0]]},
        "tune.population": 5, "tune.generations": 1})
    names, lower, upper = channels_tuning_variables(sc)
    assert names == ["c_1_1", "c_3_1", "c_3_2", "m_1_1", "m_1_2", "m_2_1", "m_3_1", "m_3_2",
                     "m_3_3", "k_1", "k_2", "k_3"]
    np.testing.assert_array_equal(lower, [2, 3, 2, 1, 1, 1, 1, 1, 1, 0, 0, 0.5])
    np.testing.assert_array_equal(upper, [9, 12, 9, 8, 8, 8, 8, 8, 8, 1, 2, 3])
    with pytest.raises(smcde.ScenarioError, match=r"tune.bounds.c\[1\]: = \[1.0, 2.0\] is "
                       r"invalid: expected \[\] \(channel 2 is of order 1"):
        sc.with_values({"tune.bounds": {"c": [[2.0, 9.0], [1.0, 2.0], [2.0, 9.0]]}})
    res = tune(sc, workers=1)
    assert [len(c) for c in res.x["c"]] == [2, 1, 3] and res.x["c"][1] == [1.0]
    assert [c[-1] for c in res.x["c"]] == [1.0, 1.0, 1.0]
    assert [len(m) for m in res.x["m"]] == [2, 1, 3] and len(res.x["k"]) == 3
    tuned = res.scenario
    assert tuned.k == tuple(res.x["k"]) and tuned.m == tuple(tuple(v) for v in res.x["m"])
    assert tune_cost(tuned).fun == res.fun


def test_tuning_over_sampled_plants(arm):
    sc = arm.with_values({"tune.plants": 2, "tune.vary": {"m2": "uniform(1.0, 1.6)"},
                          "tune.generations": 1})
    res = tune(sc, workers=2)
    assert res.second_half.shape == res.initial_second_half.shape == (2, 2)
    assert res.runs == 2 * (2 + res.nfev) - (2 if res.kept_untuned else 0)
    assert tune_cost(res.scenario).fun == res.fun
    assert np.all(res.second_half <= res.initial_second_half)


@pytest.mark.parametrize("values, message", [
    ({"tune.bounds": {}}, r"^tune.bounds: no gain to tune"),
    ({"tune.bounds": {"k1": [0.0, 1.0]}}, r"tune.bounds.k1: not a tunable gain of a "
     r"multi-input scenario; did you mean 'k'\?"),
    ({"tune.bounds": {"eta": [[1.0, 2.0]]}}, r"tune.bounds.eta: = \[\[1.0, 2.0\]\] is "
     r"invalid: expected one \[lower, upper\] pair \(shared\) or 2 pairs, one per channel"),
    ({"tune.noise_seeds": 4}, r"tune.noise_seeds: is not built for multi-input scenarios"),
    ({"tune.over_channels": "max"}, r"tune.over_channels: = 'max' is invalid: expected "
     r"\"sum\" \| \"worst\""),
    ({"tune.ise_scale": [1.0]}, r"tune.ise_scale: = \[1.0\] is invalid: expected a list of "
     r"m = 2 positive finite numbers"),
    ({"tune.vary": {"eta": "uniform(1, 2)"}, "tune.plants": 2},
     r"tune.vary 'eta=uniform\(1, 2\)': 'eta': a study of a multi-input scenario draws "
     r"plant.params.NAME and controller.params.NAME only"),
], ids=["no-bounds", "unknown-gain", "pairs", "noise", "over", "scale", "vary"])
def test_bad_settings_are_refused_in_one_line(arm, values, message):
    with pytest.raises(smcde.ScenarioError, match=message) as info:
        tune(arm.with_values(values))
    assert "\n" not in str(info.value)


def test_a_scheduler_is_refused(arm):
    with pytest.raises(smcde.ScenarioError, match=r"smcde.tune with scheduler= does not take "
                       "multi-input"):
        tune(arm, scheduler=object())


def test_the_command_writes_tuned_toml_and_reports_per_channel(arm, result, tmp_path, capsys):
    source = tmp_path / "arm.toml"
    source.write_text(arm.to_toml())
    out = tmp_path / "out"
    assert main(["tune", str(source), "--out", str(out), "--threads", "2"]) == 0
    text = capsys.readouterr().out
    report = json.loads((out / "tune.json").read_text())
    assert report["fun"] == result.fun and report["x"] == result.x
    assert report["second_half_error"] == result.second_half.tolist()
    tuned = smcde.load_scenario(out / "tuned.toml")
    assert tune_cost(tuned).fun == result.fun
    assert f"cost {result.initial_cost:.6g} -> {result.fun:.6g}" in text
    for i in range(2):
        assert (f"channel {i + 1}: {result.initial_second_half[0, i]:.4g} -> "
                f"{result.second_half[0, i]:.4g}") in text
    assert (out / "before_after.png").is_file() and "before_after.png" in text
    history = (out / "tune_history.csv").read_text().splitlines()
    assert len(history) == 1 + len(result.history)
    assert main(["tune", str(source), "--out", str(tmp_path / "dask"), "--workers", "1"]) == 2
    assert "smcde tune --workers does not take multi-input" in capsys.readouterr().err


def _stop_after(generations: int):
    def progress(done: int, total: int) -> None:
        if done == generations:
            raise KeyboardInterrupt
    return progress


def test_the_same_seed_gives_the_same_result_resumed_and_on_one_thread(arm, result, tmp_path):
    with pytest.raises(KeyboardInterrupt):
        tune(arm, workers=2, checkpoint_dir=tmp_path / "p", progress=_stop_after(1))
    resumed = tune(arm, workers=1, checkpoint_dir=tmp_path / "p", resume=True)
    np.testing.assert_array_equal(resumed.history, result.history)
    assert resumed.x == result.x and resumed.fun == result.fun
    assert resumed.nfev == result.nfev
    assert resumed.runs == result.runs == 2 + result.nfev  # untuned, DE's, the result again


def test_a_saved_state_outside_the_bounds_names_the_gain(arm, tmp_path):
    with pytest.raises(KeyboardInterrupt):
        tune(arm, workers=1, checkpoint_dir=tmp_path / "p", progress=_stop_after(1))
    # rewritten through the checkpoint (identity and digest kept valid)
    cp = Checkpoint(tmp_path / "p", {"kind": "tune", "scenario": arm.to_dict()}, resume=True)
    state = cp.load("de_state")
    state["population"][0, 2] = 1.5  # c_1_1 = 11.5 + (1.5 - 0.5) * 17, beyond 20
    cp.save("de_state", state)
    with pytest.raises(ResumeError, match=r"member 0 of the saved DE state has c_1_1 = "
                       r"28.5 outside tune.bounds.c = \[3, 20\]"):
        tune(arm, workers=1, checkpoint_dir=tmp_path / "p", resume=True)


@settings(max_examples=30, deadline=None)
@given(order=st.lists(st.integers(1, 3), min_size=1, max_size=3),
       data=st.data())
def test_the_coordinates_map_the_scenario_s_own_gains_onto_themselves(order, data):
    """Property: the untuned coordinate vector written back as gains is the scenario's
    own gains, whatever the orders (c_in = 1 and the c of an order-1 channel untouched)."""
    m = len(order)
    positive = st.floats(0.5, 20.0, allow_nan=False)
    poles = [data.draw(st.lists(positive, min_size=n, max_size=n)) for n in order]
    eta = data.draw(st.lists(st.floats(0.0, 5.0), min_size=m, max_size=m))
    sc = channels_from_dict({
        "plant": {"outputs": m, "order": order,
                  "b": [["1" if i == j else "0" for j in range(m)] for i in range(m)],
                  "u_max": [1.0] * m},
        "reference": {"y_d": ["0"] * m},
        "controller": {"eta": eta, "m": poles},
        "tune": {"bounds": {"eta": [0.0, 5.0], "m": [0.5, 20.0],
                            **({"c": [1.0, 30.0]} if max(order) > 1 else {})}}})
    names, lower, upper = channels_tuning_variables(sc)
    theta = _initial_theta(sc, names)
    assert len(names) == m + sum(order) + sum(n - 1 for n in order)
    gains = _as_gains(sc, names, theta)
    assert gains["eta"] == list(sc.eta)
    assert gains["m"] == [list(p) for p in sc.m]
    if "c" in gains:
        assert gains["c"] == [list(c) for c in sc.c]
    assert sc.with_values({f"controller.{k}": v for k, v in gains.items()}) == sc
