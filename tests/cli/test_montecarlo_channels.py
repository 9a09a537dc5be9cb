"""``smcde montecarlo`` of a multi-input scenario: variants.csv per channel against single
runs of the variants, booleans as true/false, summary.json, the figure, and what is not
built refused in one line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.engine.channels_batch import CHANNEL_METRICS
from smcde.engine.channels_simulate import channels_metrics
from smcde.studies.montecarlo import read_variants_csv

ARM_FILE = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"


@pytest.fixture(scope="module")
def arm_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("arm") / "arm.toml"
    path.write_text(smcde.load_scenario(ARM_FILE).with_values(
        {"simulation.t_final": 1.5}).to_toml())
    return path


@pytest.fixture(scope="module")
def run(arm_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "out"
    status = main(["montecarlo", str(arm_file), "--samples", "4", "--vary",
                   "m2=uniform(1.0, 1.6)", "--vary", "controller.params.m2=normal(1.0, 0.05)",
                   "--seed", "3", "--out", str(out), "--threads", "2"])
    return status, out


def test_variants_csv_holds_every_channel_of_every_variant(arm_file, run):
    status, out = run
    assert status == 0
    data = read_variants_csv(out / "variants.csv")
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(data["plant.params.m2"], rng.uniform(1.0, 1.6, 4))
    np.testing.assert_array_equal(data["controller.params.m2"], rng.normal(1.0, 0.05, 4))
    arm = smcde.load_scenario(arm_file)
    for r in range(4):
        sc = arm.with_values({"plant.params.m2": float(data["plant.params.m2"][r]),
                              "controller.params.m2": float(data["controller.params.m2"][r])})
        metrics = channels_metrics(smcde.simulate(sc))
        for i, c in enumerate(metrics.channels, start=1):
            for name in CHANNEL_METRICS:
                want = getattr(c, name)
                got = data[f"{name}_{i}"][r]
                if want is None:
                    assert np.isnan(got), (r, name, i)
                else:
                    assert got == want, (r, name, i)
        assert data["worst_max_abs_tracking_error_second_half"][r] == \
            metrics.worst.max_abs_tracking_error_second_half
        within = all(c.max_abs_tracking_error_second_half <= c.mu for c in metrics.channels)
        assert data["worst_success"][r] == within
    # flags are words, not 0.0 / 1.0
    header, first = (out / "variants.csv").read_text().splitlines()[:2]
    cells = dict(zip(header.split(","), first.split(",")))
    for name in ("settled_1", "settled_2", "worst_success", "worst_diverged", "worst_singular"):
        assert cells[name] in ("true", "false"), name
        assert data[name].dtype == bool


def test_summary_json_and_the_printed_lines(arm_file, run, capsys):
    status, out = run
    summary = json.loads((out / "summary.json").read_text())
    summary.pop("versions")
    arm = smcde.load_scenario(arm_file)
    again = smcde.montecarlo(arm, [smcde.parse_vary("plant.params.m2=uniform(1.0, 1.6)"),
                                   smcde.parse_vary("controller.params.m2=normal(1.0, 0.05)")],
                             4, rng=3, workers=1)
    assert summary == json.loads(json.dumps(again.summary()))
    assert (out / "histograms.png").stat().st_size > 0
    assert smcde.load_scenario(out / "scenario.toml").to_dict() == \
        again.batch.scenario.to_dict()


def test_the_printed_quantiles(arm_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["montecarlo", str(arm_file), "--samples", "3", "--vary",
                 "m2=uniform(1.0, 1.2)", "--out", str(out), "--threads", "1"]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert f"{100 * summary['success_rate']:.1f} %" in text
    q = summary["quantiles"]["channels"][1]["max_abs_tracking_error_second_half"]
    assert f"channel 2  3 of 3: q05 {q['q05']:.4g}" in text


@pytest.mark.parametrize("extra, message", [
    (["--vary", "eta=uniform(1, 2)"], r"'eta': a study of a multi-input scenario draws "
     r"plant.params.NAME and controller.params.NAME only"),
    (["--vary", "m2=uniform(1, 2)", "--resume"], r"smcde montecarlo --resume does not take "
     r"multi-input"),
    (["--vary", "m2=uniform(1, 2)", "--workers", "1"], r"smcde montecarlo --workers does not "
     r"take multi-input"),
    ([], r"--vary: give at least one"),
], ids=["gain", "resume", "dask", "none"])
def test_what_is_not_built_is_refused_in_one_line(arm_file, tmp_path, capsys, extra, message):
    status = main(["montecarlo", str(arm_file), "--samples", "2", "--out",
                   str(tmp_path / "x"), *extra])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1
    assert re.search(message, err), err
