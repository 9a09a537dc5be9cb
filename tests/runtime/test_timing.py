"""Run time predicted before a run starts, stated when long, refused above --max-time
(issue 20, point 4)."""

from __future__ import annotations

import pytest

import smcde
from smcde.engine.calibration import predict_problem_runs as predict_runs
from smcde.errors import ScenarioError
from smcde.runtime import timing
from smcde.runtime.timing import (
    PREDICT_ABOVE,
    TimePrediction,
    check_time,
    format_seconds,
    time_limit,
)

from ..conftest import short


def test_a_prediction_above_the_limit_is_refused_naming_what_shortens_it():
    long = TimePrediction(300.0, "a test run", ("--samples", "simulation.t_final"))
    with time_limit(60.0), pytest.raises(ScenarioError, match=r"time: this run is predicted "
                                                                r"to take about 5 min \(a test "
                                                                r"run\), above the limit of 60 s "
                                                                r"\(--max-time\); to make it "
                                                                r"shorter change --samples or "
                                                                r"simulation.t_final"):
        check_time(long)
    check_time(long)  # no limit in force: nothing refused


def test_a_long_prediction_is_stated_before_the_run_and_a_short_one_is_not():
    said = []
    with time_limit(None, announce=said.append):
        check_time(TimePrediction(30.0, "short", ("x",)))
        check_time(TimePrediction(90.0, "long", ("x",)))
    assert said == ["this run is predicted to take about 90 s (long); --max-time SECONDS "
                    "refuses longer runs"]


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, "60"])
def test_a_bad_limit_is_refused(bad):
    with pytest.raises(ScenarioError, match=r"time limit \(--max-time\) = "), time_limit(bad):
        pass


def test_short_runs_are_not_predicted_and_long_ones_are_calibrated():
    problem = smcde.resolve(short("paper-motor", 2.0))
    samples = problem.yd.shape[0]
    assert predict_runs(problem, 10) is None  # 10 x 2001 steps: nothing to say
    runs = PREDICT_ABOVE // samples + 1
    got = predict_runs(problem, runs, threads=1)
    assert got is not None and got.seconds > 0
    assert f"{runs} runs x {samples} samples" in got.what and "on 1 thread," in got.what
    assert "calibration run of 4 x 2001 samples" in got.what  # the run is shorter than 20000


def test_the_cli_refuses_a_run_over_max_time_before_it_starts(tmp_path, capsys, monkeypatch):
    from smcde.cli import main

    monkeypatch.setattr(timing, "PREDICT_ABOVE", 0)  # predict even this small study
    out = tmp_path / "mc"
    assert main(["montecarlo", "paper-motor", "--samples", "20", "--vary", "b=uniform(15,30)",
                 "--out", str(out), "--max-time", "1e-9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: time: this run is predicted to take about" in err
    assert "above the limit of" in err and not (out / "partial").exists()


def test_the_cli_states_a_long_run_before_it_starts(tmp_path, capsys, monkeypatch):
    from smcde.cli import main

    monkeypatch.setattr(timing, "PREDICT_ABOVE", 0)
    monkeypatch.setattr(timing, "ANNOUNCE_AFTER", 0.0)
    assert main(["montecarlo", "paper-motor-feasible", "--samples", "20", "--vary",
                 "b=uniform(15,30)", "--out", str(tmp_path / "mc"), "--threads", "1"]) == 0
    err = capsys.readouterr().err
    assert "note: this run is predicted to take about" in err and "20 runs x" in err, err


def test_format_seconds_units():
    assert [format_seconds(s) for s in (0.5, 59.0, 600.0, 36000.0)] == \
        ["0.5 s", "59 s", "10 min", "10 h"]
