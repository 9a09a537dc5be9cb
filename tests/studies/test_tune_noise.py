"""Tuning that noise cannot fool (issue 28, point 4): every candidate runs on the same
noise streams (common random numbers), ``tune.noise_seeds`` averages several, and what
tune reports (cost, second-half error, before and after) is what the tuned and the
untuned scenarios give when simulated again, here, one run at a time."""

from __future__ import annotations

import importlib
import json
import os
import signal

import numpy as np
import pytest

import smcde
from smcde.studies.tune import noise_streams, tune, tune_cost

from ..conftest import short

tune_module = importlib.import_module("smcde.studies.tune_cost")  # where tune runs batches

BOUNDS = {"eta": [5.0, 40.0]}


def _noisy(**values):
    """liu-motor measuring y through a noisy sensor (an EKF estimates x2)."""
    values = {"sensor__measured": "y", "sensor__noise_std": 2e-3, "tune__bounds": BOUNDS,
              "tune__population": 6, "tune__generations": 3, "tune__weight_ise": 1.0,
              "tune__weight_tv": 1e-4, **values}  # written weights: the unscaled cost
    return short("liu-motor", 0.5, **values)


def _own(scenario, stream=None):
    """(cost, second-half error) of one run of ``scenario``, computed here from its
    trajectory: weight_ise * sum (y - y_d)^2 Ts + weight_tv * sum |u_k+1 - u_k|, and
    max |y - y_d| over the samples t >= t_final / 2."""
    if stream is not None:
        scenario = scenario.with_values({"sensor.stream": stream})
    run = smcde.simulate(scenario)
    ts, spec = scenario.simulation.sample_time, scenario.tune
    error = run.x[:, 0] - run.reference[:, 0]
    cost = spec.weight_ise * float(np.sum(error ** 2) * ts) + \
        spec.weight_tv * float(np.sum(np.abs(np.diff(run.u))))
    half = run.t >= scenario.simulation.t_final / 2
    return cost, float(np.max(np.abs(error[half])))


def test_identical_gains_in_a_noisy_batch_give_identical_costs():
    sc = _noisy()
    nominal = smcde.resolve(sc)
    gains = {"controller.eta": np.full(4, 17.0)}
    j, half = tune_module._costs(nominal, sc.tune, gains, {}, noise_streams(sc))
    assert np.unique(j).size == 1 and np.unique(half).size == 1
    # without common streams the same gains cost differently: the noise tune used to rank
    free = smcde.simulate_batch(sc, gains)
    assert np.unique(free.metrics["integral_squared_error"]).size == 4
    same = smcde.simulate_batch(sc, gains, streams=[5, 5, 5, 5])
    assert np.unique(same.metrics["integral_squared_error"]).size == 1
    # a variant's scenario repeats its stream
    assert same.scenario_of(2).sensor.stream == 5


def test_every_candidate_runs_on_the_same_streams(monkeypatch):
    seen = []
    real = tune_module.run_variants

    def spy(problem, variants, **kwargs):
        seen.append(np.asarray(kwargs["streams"]))
        return real(problem, variants, **kwargs)

    monkeypatch.setattr(tune_module, "run_variants", spy)
    tune(_noisy(tune__noise_seeds=3, sensor__stream=7))
    assert seen and all(set(s.tolist()) == {7, 8, 9} for s in seen)
    for s in seen:  # streams innermost: every candidate on 7, 8, 9 in turn
        np.testing.assert_array_equal(s, np.tile([7, 8, 9], len(s) // 3))


def test_the_tuned_and_untuned_scenarios_cost_what_tune_reported():
    sc = _noisy()
    result = tune(sc)
    after, after_half = _own(result.scenario)
    before, before_half = _own(sc)
    assert after == pytest.approx(result.fun, rel=1e-9, abs=0)
    assert before == pytest.approx(result.initial_cost, rel=1e-9, abs=0)
    assert after_half == pytest.approx(result.second_half[0], rel=1e-9, abs=0)
    assert before_half == pytest.approx(result.initial_second_half[0], rel=1e-9, abs=0)
    # so the reported improvement holds on re-simulation, and DE's best is the result
    assert after <= before
    if not result.kept_untuned:
        assert result.fun == result.history[-1]
    assert tune_cost(result.scenario).fun == pytest.approx(result.fun, rel=1e-12)


@pytest.mark.parametrize("quantile", [None, 0.75], ids=["mean", "q75"])
def test_several_noise_seeds_cost_their_mean_or_quantile(quantile):
    values = {"tune.noise_seeds": 3}
    if quantile is not None:
        values["tune.noise_quantile"] = quantile
    sc = _noisy().with_values(values)
    result = tune(sc)
    assert result.runs == 3 * (1 + result.nfev + (0 if result.kept_untuned else 1))
    for scenario, cost, half in ((result.scenario, result.fun, result.second_half),
                                 (sc, result.initial_cost, result.initial_second_half)):
        own = [_own(scenario, stream) for stream in (0, 1, 2)]
        costs, halves = np.array(own).T
        stat = np.mean if quantile is None else (lambda v: np.quantile(v, quantile))
        assert cost == pytest.approx(stat(costs), rel=1e-9, abs=0)
        assert half[0] == pytest.approx(stat(halves), rel=1e-9, abs=0)
    assert tune_cost(result.scenario).streams == (0, 1, 2)


def test_a_noiseless_tune_is_unchanged_by_the_streams():
    """Without noise the stream of a row is never read: the same gains, costs and history
    as the batch's own streams give (the default stays bit-identical)."""
    sc = short("liu-motor", 0.5, tune__bounds=BOUNDS, tune__population=5,
               tune__generations=2, tune__weight_ise=1.0, tune__weight_tv=1e-4)
    result = tune(sc)
    nominal = smcde.resolve(sc)
    free = smcde.simulate_batch(nominal, {"controller.eta": [result.x["eta"]]})
    m = free.metrics
    assert result.fun == sc.tune.weight_ise * m["integral_squared_error"][0] + \
        sc.tune.weight_tv * m["control_total_variation"][0]


@pytest.mark.parametrize("values, message", [
    ({"tune.noise_seeds": 0},
     r"tune.noise_seeds: = 0 is invalid: expected an integer from 1 to 10000"),
    ({"tune.noise_seeds": 2.5}, r"tune.noise_seeds: = 2.5 is invalid: expected an integer"),
    ({"tune.noise_seeds": 4, "tune.noise_quantile": 1.5},
     r"tune.noise_quantile: = 1.5 is invalid: expected a quantile in \[0, 1\]"),
    ({"tune.noise_quantile": 0.9}, r"tune.noise_quantile: = 0.9 needs tune.noise_seeds >= 2"),
], ids=["zero", "fraction", "quantile-range", "quantile-of-one"])
def test_bad_noise_keys_are_one_line_errors(values, message):
    with pytest.raises(smcde.ScenarioError, match=message) as caught:
        _noisy().with_values(values)
    assert "\n" not in str(caught.value)


def test_noise_seeds_without_noise_are_refused_before_any_run():
    sc = short("liu-motor", 0.5, tune__bounds=BOUNDS, tune__noise_seeds=4)
    with pytest.raises(smcde.ScenarioError, match=r"tune.noise_seeds = 4: the sensor adds no "
                                                  r"noise"):
        tune(sc)


def test_the_default_noise_keys_are_left_out_of_the_scenario_text():
    text = _noisy().to_toml()
    assert "noise_seeds" not in text and "noise_quantile" not in text
    again = _noisy(tune__noise_seeds=4, tune__noise_quantile=0.5)
    loaded = smcde.scenario_from_dict(again.to_dict())
    assert (loaded.tune.noise_seeds, loaded.tune.noise_quantile) == (4, 0.5)


@pytest.mark.parametrize("streams, message", [
    ([1, -1], r"streams: rows \[1\]"), ([0.5, 1], r"streams: rows \[0\]"),
    ([1], r"streams: 1 stream indices, expected 2"), ([[1, 2]], r"streams: shape \(1, 2\)"),
], ids=["negative", "fraction", "count", "shape"])
def test_bad_stream_indices_are_one_line_errors(streams, message):
    with pytest.raises(smcde.ScenarioError, match=message):
        smcde.simulate_batch(short("liu-motor", 0.1), {"plant.b": [120.0, 130.0]},
                             streams=streams)


# -- issue 31, point 6: the run count of a resumed tune -------------------------------

def test_a_resumed_tune_writes_the_uninterrupted_tune_json(tmp_path, monkeypatch, capsys):
    """SIGTERM right after the DE state of generation 2 is saved, then --resume: tune.json
    (runs included) is the uninterrupted run's, whole."""
    from smcde.cli import main
    from smcde.runtime.checkpoint import Checkpoint

    path = tmp_path / "s.toml"
    path.write_text(_noisy(tune__generations=4, tune__plants=2,
                           tune__vary={"b": "uniform(120, 150)"}).to_toml())
    save, saved = Checkpoint.save, []

    def save_then_terminate(self, name, data):
        save(self, name, data)
        saved.append(name)
        if len(saved) == 2:
            os.kill(os.getpid(), signal.SIGTERM)

    out, whole = tmp_path / "t", tmp_path / "whole"
    monkeypatch.setattr(Checkpoint, "save", save_then_terminate)
    assert main(["tune", str(path), "--out", str(out)]) == 130
    monkeypatch.setattr(Checkpoint, "save", save)
    assert main(["tune", str(path), "--out", str(out), "--resume"]) == 0
    assert main(["tune", str(path), "--out", str(whole)]) == 0
    capsys.readouterr()
    resumed = json.loads((out / "tune.json").read_text())
    full = json.loads((whole / "tune.json").read_text())
    assert resumed == full
    assert full["runs"] == 2 * (1 + full["nfev"] + (0 if full["kept_untuned"] else 1))
    assert (out / "tuned.toml").read_text() == (whole / "tuned.toml").read_text()


def test_a_saved_state_without_its_run_count_is_refused(tmp_path):
    from smcde.errors import ResumeError
    from smcde.runtime.checkpoint import Checkpoint

    sc = _noisy()
    partial = tmp_path / "p"

    class Stop(Exception):
        pass

    def stop(done, total):
        raise Stop

    with pytest.raises(Stop):
        tune(sc, checkpoint_dir=partial, progress=stop)
    cp = Checkpoint(partial, {"kind": "tune", "scenario": sc.to_dict()}, resume=True)
    state = dict(cp.load("de_state"))
    del state["runs"]
    cp.save("de_state", state)
    with pytest.raises(ResumeError, match=r"the saved run count None is not possible"):
        tune(sc, checkpoint_dir=partial, resume=True)
