"""The compensation study of a multi-input scenario: every variant's metrics per channel
against a single run of its scenario, the ranking by the worst channel, sampled plants,
the command, and what is not built refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.engine.channels_simulate import channels_metrics

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


@pytest.fixture(scope="module")
def arm():
    # 1.5 s: both torques saturate at the start, so Eq. 11 acts
    return smcde.load_scenario(ARM_FILE).with_values({"simulation.t_final": 1.5})


@pytest.fixture(scope="module")
def study(arm):
    vary = [smcde.parse_vary("plant.params.m2=uniform(1.0, 1.6)")]
    return smcde.compare_compensation(arm, distributions=vary, samples=2, rng=4, workers=2)


def _runs(arm):
    """Each compensation's single run, and its metrics."""
    out = {}
    for comp in ("none", "paper"):
        run = smcde.simulate(arm.with_values({"controller.compensation": comp}))
        out[comp] = (run, channels_metrics(run))
    return out


def test_every_variant_is_the_single_run_of_its_scenario(arm, study):
    assert [v.compensation for v in study.variants] == ["none", "paper"]
    assert study.not_built == ("deadzone", "chen-ge-ren")
    runs = _runs(arm)
    for v in study.variants:
        run, metrics = runs[v.compensation]
        for i, c in enumerate(metrics.channels):
            got = v.channels[i]
            for name in ("max_abs_tracking_error_second_half", "rms_tracking_error",
                         "control_total_variation", "saturated_fraction",
                         "time_to_accuracy", "max_abs_lambda_1"):
                assert got[name] == getattr(c, name), (v.compensation, i, name)
            # against the logged trajectory: TV(u_j) and the share of v_j beyond its limits
            u, vv = run.u[:, i], run.v[:, i]
            np.testing.assert_allclose(got["control_total_variation"],
                                       np.sum(np.abs(np.diff(u))), rtol=1e-9)
            outside = (vv > arm.u_max[i]) | (vv < arm.u_min[i])
            assert got["saturated_fraction"] == pytest.approx(np.mean(outside), abs=1e-12)
        assert v.worst["max_abs_tracking_error_second_half"] == \
            metrics.worst.max_abs_tracking_error_second_half
    # without Eq. 11 lambda stays 0; with it lambda moves (the torques saturate)
    none, paper = study.variants
    assert all(c["max_abs_lambda_1"] == 0.0 for c in none.channels)
    assert all(c["max_abs_lambda_1"] > 0.0 for c in paper.channels)
    assert all(c["saturated_fraction"] > 0.0 for c in paper.channels)
    # the compensation changes the run
    assert none.channels[0]["rms_tracking_error"] != paper.channels[0]["rms_tracking_error"]


def test_the_ranking_is_by_the_worst_channel(study):
    worst = {v.compensation: max(c["max_abs_tracking_error_second_half"]
                                 for c in v.channels) for v in study.variants}
    best = min(worst, key=lambda k: (worst[k], ["none", "paper"].index(k)))
    assert study.best == {"law": "smc", "compensation": best}
    assert study.ranked()[0].compensation == best


def test_the_sampled_plants_against_single_runs(arm, study):
    m2 = np.random.default_rng(4).uniform(1.0, 1.6, 2)
    for v in study.variants:
        sc = arm.with_values({"controller.compensation": v.compensation})
        worst = []
        success = []
        for value in m2:
            metrics = channels_metrics(smcde.simulate(sc.with_values(
                {"plant.params.m2": float(value)})))
            halves = [c.max_abs_tracking_error_second_half for c in metrics.channels]
            worst.append(max(halves))
            success.append(all(h <= mu for h, mu in zip(halves, arm.mu)))
        assert v.sampled["variants"] == 2 and v.sampled["diverged"] == 0
        assert v.sampled["q50"] == float(np.quantile(worst, 0.5))
        assert v.sampled["success_rate"] == float(np.mean(success))


@pytest.mark.parametrize("options, message", [
    ({"laws": ["super-twisting"]}, r"smcde.compare_compensation with law 'super-twisting' "
     r"does not take multi-input scenarios yet"),
    ({"discretizations": ["implicit"]}, r"with discretization 'implicit' does not take "
     r"multi-input"),
    ({"estimation": object()}, r"with estimation= does not take multi-input"),
    ({"distributions": [smcde.parse_vary("eta=uniform(1, 2)")], "samples": 2},
     r"^distributions: 'controller.eta': a compensation study of a multi-input scenario "
     r"draws plant.params.NAME and controller.params.NAME only"),
], ids=["law", "implicit", "estimation", "vary"])
def test_what_is_not_built_is_refused_in_one_line(arm, options, message):
    with pytest.raises(smcde.ScenarioError, match=message) as info:
        smcde.compare_compensation(arm, **options)
    assert "\n" not in str(info.value)


def test_the_command(arm, study, tmp_path, capsys):
    source = tmp_path / "arm.toml"
    source.write_text(arm.to_toml())
    out = tmp_path / "out"
    assert main(["compensation", str(source), "--out", str(out), "--samples", "2",
                 "--vary", "m2=uniform(1.0, 1.6)", "--seed", "4"]) == 0
    text = capsys.readouterr().out
    written = json.loads((out / "compensation.json").read_text())
    written.pop("versions")
    assert written == json.loads(json.dumps(study.to_dict()))
    assert "deadzone, chen-ge-ren not built for many inputs" in text
    for v in study.variants:
        for i, c in enumerate(v.channels, start=1):
            assert f"| {v.label} | {i} | {c['max_abs_tracking_error_second_half']:.4g} |" in text
    assert main(["compensation", str(source), "--out", str(tmp_path / "st"), "--laws",
                 "super-twisting"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
