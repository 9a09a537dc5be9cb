"""Memory predicted before a run (smcde.runtime.resources): sizes, the limit, the refusals
of every entry point, and the calibration against tracemalloc. The command line's
``--max-memory`` is tested in tests/cli/test_options.py."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import smcde
from smcde.errors import ArgumentError, ScenarioError
from smcde.runtime.resources import (
    DEFAULT_FRACTION,
    MemoryEstimate,
    batch_bytes,
    check_memory,
    comparison_bytes,
    current_memory_limit,
    default_memory_limit,
    estimation_bytes,
    format_bytes,
    memory_limit,
    parse_size,
    physical_memory,
    simulation_bytes,
    tune_bytes,
)
from smcde.runtime.timing import time_limit
from smcde.studies.tune import tune

from ..conftest import short


@pytest.mark.parametrize(("text", "expected"), [
    ("1000", 1000), ("4G", 4 * 2**30), ("4GB", 4 * 2**30), ("4gib", 4 * 2**30),
    ("512M", 512 * 2**20), ("1.5K", 1536), (" 2T ", 2 * 2**40),
], ids=["bytes", "G", "GB", "gib", "M", "fraction", "spaces"])
def test_parse_size(text, expected):
    assert parse_size(text) == expected


@pytest.mark.parametrize("text", ["", "4X", "-1G", "0", "G", "1e3", "4 G B"],
                         ids=["empty", "unit", "negative", "zero", "no-number", "exp", "gap"])
def test_parse_size_refuses(text):
    with pytest.raises(ValueError, match="expected a size"):
        parse_size(text)


def test_format_bytes():
    assert [format_bytes(v) for v in (800, 2048, 1.5 * 2**30)] == ["800 bytes", "2 KiB",
                                                                   "1.5 GiB"]


def test_default_limit_is_a_fraction_of_physical_memory():
    total = physical_memory()
    assert total is None or default_memory_limit() == int(DEFAULT_FRACTION * total)


def test_memory_limit_is_scoped():
    before = current_memory_limit()
    with memory_limit("1M") as value:
        assert value == current_memory_limit() == 2**20
        with memory_limit(None):
            assert current_memory_limit() == 2**20
    assert current_memory_limit() == before
    with pytest.raises(ScenarioError, match="expected a positive size"):
        with memory_limit(0):
            pass


def test_check_names_estimate_limit_and_keys():
    big = MemoryEstimate(3 * 2**30, "a run of many samples", ("simulation.t_final", "--samples"))
    check_memory(MemoryEstimate(10, "small", ("x",)), limit=100)
    with pytest.raises(ScenarioError, match=r"needs about 3 GiB \(a run of many samples\), "
                       r"above the limit of 1 GiB .*change simulation.t_final or --samples, "
                       r"or raise the limit with --max-memory"):
        check_memory(MemoryEstimate(10, "small", ("x",)), big, limit=2**30)


def test_estimates_grow_with_the_run():
    sc = smcde.load_scenario("paper-motor")
    one, two = simulation_bytes(sc), simulation_bytes(sc.with_values({"simulation.t_final": 40.0}))
    assert two.bytes > 1.9 * one.bytes and "simulation.t_final" in one.keys
    assert simulation_bytes(sc, figures=True).bytes > one.bytes
    assert batch_bytes(sc, 2000).bytes > batch_bytes(sc, 1000).bytes
    assert batch_bytes(sc, {"plant.b": np.ones(7)}).what.startswith("a batch of 7 variants")
    est = estimation_bytes(sc.with_values({"estimation.population": 100}))
    assert est.bytes > estimation_bytes(sc).bytes and "estimation.population" in est.keys
    assert "tune.plants" in tune_bytes(sc).keys


@pytest.mark.parametrize("entry", ["simulate", "batch", "estimate", "tune"])
def test_entry_points_refuse_before_allocating(entry):
    sc = short("paper-motor", 0.5)
    run = {"simulate": lambda: smcde.simulate(sc),
           "batch": lambda: smcde.simulate_batch(sc, {"plant.b": np.linspace(20, 25, 50)}),
           "estimate": lambda: smcde.estimate(sc),
           "tune": lambda: tune(sc.with_values({"tune.bounds": {"eta": [5.0, 20.0]}}))}
    with memory_limit(1000), pytest.raises(ScenarioError, match="memory: this run needs"):
        run[entry]()


@pytest.mark.parametrize(("order", "substeps"), [(2, 1), (6, 4)], ids=["n2", "n6-S4"])
def test_calibration_covers_a_measured_run(order, substeps):
    """tracemalloc's peak of resolve + run + metrics + the trajectory.csv table stays below
    the run's estimate, and above half of it (np.savetxt then streams the table row by row;
    the estimate with figures is larger still)."""
    sc = smcde.scenario_from_dict({
        "plant": {"order": order, "b": 2.0, "u_max": 10.0},
        "reference": {"y_d": "0"}, "controller": {"eta": 0.5},
        "simulation": {"t_final": 20.0, "sample_time": 0.001, "substeps": substeps}})
    smcde.simulate(sc.with_values({"simulation.t_final": 0.01}))  # compile outside the count
    tracemalloc.start()
    try:
        result = smcde.simulate(sc)
        smcde.compute_metrics(result)
        result.table()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    predicted = simulation_bytes(sc).bytes
    assert 0.5 * predicted < peak <= predicted, (peak, predicted)


# -- every retained trajectory is counted (issue 20, point 4) --

def test_auto_substeps_cannot_get_around_the_limit(tmp_path, capsys):
    """``substeps = "auto"`` is 1 before resolving; the command checks the resolved run."""
    from smcde.cli import main

    stiff = {"plant": {"order": 2, "f": "-28000*x2", "b": 28000.0, "u_max": 2.0},
             "reference": {"y_d": "sin(t)"},
             "controller": {"eta": 2.0, "switching": "tanh", "boundary_layer": 0.05},
             "simulation": {"t_final": 20.0, "substeps": "auto"}}
    sc = smcde.scenario_from_dict(stiff)
    problem = smcde.resolve(sc)
    before, after = simulation_bytes(sc, figures=True), simulation_bytes(problem, figures=True)
    assert problem.substeps > 50 and after.bytes > 2 * before.bytes
    limit = (before.bytes + after.bytes) // 2  # the scenario fits, the resolved run does not
    path = tmp_path / "stiff.toml"
    path.write_text(sc.to_toml())
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"),
                 "--max-memory", str(limit)]) == 2
    err = capsys.readouterr().err
    assert f"{problem.substeps} RK4 substeps" in err and "above the limit" in err, err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_compensation_counts_every_trajectory_it_keeps():
    from smcde.scenario.controller_schema import COMPENSATIONS
    from smcde.studies.compensation import compare_compensation

    sc = short("paper-motor", 20.0)
    runs = len(COMPENSATIONS[sc.controller.law])
    one, kept = simulation_bytes(sc, figures=True), simulation_bytes(sc, figures=True, runs=runs)
    assert runs > 1 and kept.bytes > 1.5 * one.bytes and f"{runs} runs of" in kept.what
    with smcde.runtime.resources.memory_limit((one.bytes + kept.bytes) // 2), \
            pytest.raises(ScenarioError, match=rf"memory: .*\({runs} runs of"):
        compare_compensation(sc)


# -- compare and the API's counts: predicted and bounded before any work (issue 31, pt 3) --

def test_a_comparison_counts_what_every_seed_keeps():
    sc = smcde.load_scenario("paper-motor")
    spec = sc.estimation
    one = estimation_bytes(sc).bytes
    for repeats in (1, 30, 10**6):
        # per seed, both methods: G + 1 best J, k estimates, nfev and wall time, 8 bytes each
        kept = 2 * (spec.generations + 1 + max(1, len(spec.parameters)) + 2) * 8
        assert comparison_bytes(sc, repeats).bytes == one + repeats * kept
    assert comparison_bytes(sc).bytes == comparison_bytes(sc, spec.repeats).bytes


def test_compare_optimizers_refuses_a_huge_repeats_before_any_seed(monkeypatch):
    from smcde.estimation import comparison

    monkeypatch.setattr(comparison, "_setup", lambda sc: pytest.fail("the work started"))
    sc = smcde.load_scenario("paper-motor")
    with pytest.raises(ScenarioError, match=r"memory: this run needs about .* \(a comparison "
                                            r"of 1000000000 seeds.*change --repeats"):
        smcde.compare_optimizers(sc, repeats=10**9)
    with pytest.raises(ArgumentError, match=r"^repeats = 1000.*: expected an integer in "
                                            r"\[1, 1000000000000\] or None$"):
        smcde.compare_optimizers(sc, repeats=10**400)


def test_compare_optimizers_is_predicted_and_refused_above_the_time_limit(monkeypatch):
    from smcde.estimation import comparison

    calls = []
    real = comparison._seed
    monkeypatch.setattr(comparison, "_seed", lambda *a: calls.append(a) or real(*a))
    sc = smcde.load_scenario("paper-motor")
    with memory_limit("64G"), time_limit(1.0), \
            pytest.raises(ScenarioError, match=r"time: this run is predicted to take .* "
                                               r"\(100000 DE searches at .* per generation "
                                               r"and 100000 PSO searches .*change --repeats"):
        smcde.compare_optimizers(sc, repeats=100_000)
    assert not calls  # refused before the first seed


def test_a_long_estimation_is_predicted_and_refused_above_the_time_limit():
    sc = smcde.load_scenario("paper-motor").with_values({"estimation.generations": 100000})
    with time_limit(0.5), pytest.raises(ScenarioError, match=r"time: .*1 DE search at .* per "
                                                             r"generation, 100001 generations"):
        smcde.estimate(sc)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: smcde.montecarlo(smcde.load_scenario("paper-motor"),
                              [smcde.parse_vary("b=uniform(15,30)")], 10**400),
     r"^samples = 1000.*: expected an integer in \[1, 1000000000000\]$"),
    (lambda: smcde.trajectory_columns(10**12), r"^order = 1000000000000: expected an integer "
                                                r"in \[1, 12\]$"),
    (lambda: smcde.trajectory_columns(np.int64(2**62)), r"^order = .*4611686018427387904.*: "
                                                         r"expected an integer in \[1, 12\]$"),
    (lambda: smcde.DiscreteController(smcde.load_scenario("paper-motor")).step(
        10**400, [0.0, 0.0]), r"^t = 1000.*: expected a finite real number$"),
    (lambda: smcde.compare_compensation(smcde.load_scenario("paper-motor"), samples=10**13),
     r"^samples = 10000000000000: expected an integer in \[0, 1000000000000\]$"),
])
def test_api_counts_are_bounded_with_one_line_naming_them(call, message):
    with pytest.raises(ArgumentError, match=message):
        call()
