"""Batches of multi-input runs: every row against a single run of its scenario, threads,
and the one-line refusals."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.engine.channels_batch import CHANNEL_METRICS, ChannelsBatchResult
from smcde.engine.channels_simulate import channels_metrics
from smcde.scenario.channels import ChannelsScenario

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"
#: three payload masses on link 2 (the controller keeps its model of 1 kg: plant.params
#: only), one controller gain changed per channel, and a controller that knows 1.3 kg
VARIANTS = {
    "plant.params.m2": [1.0, 1.3, 1.6, 1.3],
    "controller.eta": [[2.0, 2.0], [2.0, 2.0], [3.0, 2.5], [2.0, 4.0]],
    "controller.params.m2": [1.0, 1.0, 1.0, 1.3],
}


@pytest.fixture(scope="module")
def arm() -> ChannelsScenario:
    return smcde.load_scenario(ARM_FILE).with_values({"simulation.t_final": 4.0})


@pytest.fixture(scope="module")
def batch(arm) -> ChannelsBatchResult:
    return smcde.simulate_batch(arm, VARIANTS, workers=1)


def _single(metrics) -> dict[str, np.ndarray]:
    """A single run's metrics as batch columns (None: NaN)."""
    out = {}
    for name in CHANNEL_METRICS:
        values = [getattr(c, name) for c in metrics.channels]
        out[name] = np.array([np.nan if v is None else v for v in values],
                             dtype=bool if name == "settled" else float)
    return out


def test_each_row_is_the_single_run_of_its_scenario_bit_for_bit(batch, arm):
    assert batch.size == 4
    for i in range(batch.size):
        scenario = batch.scenario_of(i)
        assert scenario.params["m2"] == VARIANTS["plant.params.m2"][i]
        assert scenario.controller_params["m2"] == VARIANTS["controller.params.m2"][i]
        assert list(scenario.eta) == VARIANTS["controller.eta"][i]
        single = channels_metrics(smcde.simulate(scenario))
        want = _single(single)
        for name in CHANNEL_METRICS:
            np.testing.assert_array_equal(batch.metrics[name][i], want[name], err_msg=name)
        worst = single.worst
        assert batch.worst["max_abs_tracking_error"][i] == worst.max_abs_tracking_error
        assert batch.worst["control_total_variation"][i] == worst.control_total_variation
        assert batch.worst["settled"][i] == worst.settled
        tta = batch.worst["time_to_accuracy"][i]
        assert (np.isnan(tta) and worst.time_to_accuracy is None) or \
            tta == worst.time_to_accuracy
        mu = np.array(scenario.mu)
        assert batch.worst["success"][i] == bool(np.all(
            want["max_abs_tracking_error_second_half"] <= mu))
    assert not batch.worst["diverged"].any() and not batch.worst["singular"].any()
    # the payload matters: the unknown 1.6 kg tracks worse than the known 1 kg
    assert batch.worst["max_abs_tracking_error"][2] > batch.worst["max_abs_tracking_error"][0]
    # the variants differ (the test would pass on a batch that ran the nominal row only)
    assert len({float(v) for v in batch.metrics["control_total_variation"][:, 0]}) == 4


def test_two_threads_give_the_same_bits(arm, batch):
    calls = []
    two = smcde.simulate_batch(arm, VARIANTS, workers=2, chunk_size=3,
                               progress=lambda done, total: calls.append((done, total)))
    assert calls == [(3, 4), (4, 4)]
    for name in CHANNEL_METRICS:
        np.testing.assert_array_equal(two.metrics[name], batch.metrics[name], err_msg=name)
    for name, values in batch.worst.items():
        np.testing.assert_array_equal(two.worst[name], values, err_msg=name)


def test_gains_per_state_limits_and_x0(arm):
    """controller.c and controller.m as N values channel by channel, the limits per
    input (u_min follows a symmetric u_max), and x0."""
    variants = {"controller.c": [[10.0, 1.0, 8.0, 1.0], [12.0, 1.0, 10.0, 1.0]],
                "controller.m": [[5.0, 5.0, 4.0, 6.0], [3.0, 3.0, 5.0, 5.0]],
                "plant.u_max": [[25.0, 10.0], [30.0, 12.0]],
                "plant.x0": [[0.0, 0.0, 0.3, 0.0], [0.1, 0.0, 0.5, 0.0]]}
    short = arm.with_values({"simulation.t_final": 1.0})
    batch = smcde.simulate_batch(short, variants, workers=2)
    one = batch.scenario_of(1)
    assert one.c == ((12.0, 1.0), (10.0, 1.0)) and one.m == ((3.0, 3.0), (5.0, 5.0))
    assert one.u_min == (-30.0, -12.0) and one.x0 == (0.1, 0.0, 0.5, 0.0)
    for i in range(2):
        want = _single(channels_metrics(smcde.simulate(batch.scenario_of(i))))
        for name in CHANNEL_METRICS:
            np.testing.assert_array_equal(batch.metrics[name][i], want[name], err_msg=name)
    columns = batch.columns()
    assert columns["controller.c_3"].tolist() == [8.0, 10.0]
    assert columns["rms_tracking_error_2"].tolist() == batch.metrics["rms_tracking_error"][
        :, 1].tolist()


@pytest.mark.parametrize("variants, message", [
    ({"controller.gain": [1.0]}, r"^variants\['controller.gain'\]: not a batch key of this "
     r"multi-input scenario"),
    ({"plant.params.mass2": [1.0]}, r"^variants\['plant.params.mass2'\]: not a batch key.*"
     r"did you mean 'plant.params.m2'"),
    ({"controller.eta": [2.0, 3.0]}, r"^variants\['controller.eta'\]: shape \(2,\), expected "
     r"\(B, 2\): one value per channel, m = 2$"),
    ({"controller.c": [[10.0, 1.0]]}, r"^variants\['controller.c'\]: shape \(1, 2\), expected "
     r"\(B, 4\): N = 4 values, channel by channel$"),
    ({"plant.params.m2": [1.0, 1.2], "controller.params.m2": [1.0]},
     r"^variants\['controller.params.m2'\]: 1 rows, expected 2 like the other keys$"),
    ({"plant.params.m2": [1.0, np.nan]}, r"non-finite values at rows \[1\]$"),
    ({"controller.eta": [[2.0, 2.0], [2.0, -1.0]]},
     r"^variants \(controller.eta\): row 1 is invalid: controller.eta\[1\]: = -1.0 is "
     r"invalid: expected a number >= 0$"),
    ({"controller.c": [[10.0, 1.0, 10.0, 1.0], [10.0, 2.0, 10.0, 1.0]]},
     r"^variants \(controller.c\): row 1 is invalid: controller.c\[0\]"),
], ids=["unknown key", "misspelt parameter", "eta shape", "c width", "rows disagree",
        "nan", "negative eta", "c_n not 1"])
def test_bad_variants_are_refused_in_one_line(arm, variants, message):
    with pytest.raises(smcde.ScenarioError, match=message) as info:
        smcde.simulate_batch(arm, variants)
    assert "\n" not in str(info.value)


def test_a_variant_too_stiff_for_the_batch_step_is_refused(arm):
    """Every row integrates with the nominal RK4 step: a plant whose fastest mode makes
    h rho > 1 there is refused as a given simulation.substeps would be; rho is that of
    the variant resolved alone (g = 3e6 m/s^2: it then takes several RK4 steps per
    sample, the nominal arm one)."""
    from smcde.model.channels import resolve_channels

    alone = resolve_channels(arm.with_values({"plant.params.g": 3e6}))
    assert alone.substeps > 1 == resolve_channels(arm).substeps
    rho = f"{alone.stiffness.spectral_radius:.4g}"
    with pytest.raises(smcde.ScenarioError, match=r"^variants \(plant.params.g\): row 1 is "
                       r"invalid: simulation.substeps: = 1 is too small: the plant is stiff: "
                       rf"its Jacobian has a spectral radius rho = {rho} 1/s"):
        smcde.simulate_batch(arm, {"plant.params.g": [9.81, 3e6]})


def test_options_not_built_for_many_inputs_are_refused(arm):
    with pytest.raises(smcde.ScenarioError, match=r"^plant.outputs: = 2: smcde.simulate_batch "
                       r"with streams= does not take multi-input scenarios yet"):
        smcde.simulate_batch(arm, {"plant.params.m2": [1.0]}, streams=[0])


def test_a_problem_is_taken_and_substeps_pinned(arm):
    from smcde.model.channels import resolve_channels

    problem = resolve_channels(arm.with_values({"simulation.t_final": 0.5}))
    batch = smcde.simulate_batch(problem, {"plant.params.m2": [1.0]})
    assert arm.simulation.substeps == "auto"
    assert batch.scenario.simulation.substeps == problem.substeps
    assert "1 variants of plant.params.m2, 2 channels" in repr(batch)
    with pytest.raises(smcde.ScenarioError, match=r"^index = 1: expected an integer from 0 "
                       r"to 0"):
        batch.scenario_of(1)


def test_a_diverging_or_singular_variant_is_marked_where_simulate_stops():
    """Row 1 diverges (x1' = 50 x1 + u with |u| <= 1 from x1 = 0.5), row 2's B_hat is
    singular from the start; the batch marks them with the time and rcond that
    smcde.simulate of their scenarios stops with, and row 0 runs on."""
    from smcde.errors import SimulationError
    from smcde.scenario.channels import channels_from_dict

    toy = channels_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "f": ["p*x1", "0"],
                  "b": [["1", "a"], ["a", "1"]], "u_max": [1.0, 1.0], "x0": [0.5, -0.5],
                  "params": {"p": 0.0, "a": 0.0}},
        "reference": {"y_d": ["0", "0"]},
        "controller": {"eta": [1.0, 1.0], "switching": "sat"},
        "simulation": {"t_final": 3.0}})
    batch = smcde.simulate_batch(toy, {"plant.params.p": [0.0, 50.0, 0.0],
                                       "controller.params.a": [0.0, 0.0, 1.0]})
    worst = batch.worst
    assert worst["diverged"].tolist() == [False, True, True]
    assert worst["singular"].tolist() == [False, False, True]
    assert worst["success"].tolist() == [True, False, False]
    assert np.isnan(worst["rcond"][:2]).all() and worst["rcond"][2] == 0.0
    with pytest.raises(SimulationError, match=r"the run diverged at t = (\S+) s") as info:
        smcde.simulate(batch.scenario_of(1))
    assert f"{worst['diverged_at'][1]:.6g}" == re.search(r"diverged at t = (\S+) s",
                                                         str(info.value)).group(1)
    with pytest.raises(SimulationError, match=r"singular or ill-conditioned at t = 0 s .*"
                       r"rcond_1 = 0 <"):
        smcde.simulate(batch.scenario_of(2))
    assert worst["diverged_at"][2] == 0.0 and np.isnan(worst["diverged_at"][0])
    want = _single(channels_metrics(smcde.simulate(batch.scenario_of(0))))
    for name in CHANNEL_METRICS:
        np.testing.assert_array_equal(batch.metrics[name][0], want[name], err_msg=name)
