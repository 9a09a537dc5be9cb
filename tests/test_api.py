"""The top-level API (smcde.api): a scenario or its resolved problem, the same runs."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError

from .conftest import short

TRAJECTORIES = ("t", "x", "reference", "e", "s", "v", "u", "delta_u", "lambda_",
                "disturbance", "accumulators")


def _parameterised():
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "-a*x2 + 0.3*sin(t)", "b": 4.0, "u_max": 1.0,
                  "x0": [0.3, 0.0], "params": {"a": 2.0}},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5, "params": {"a": 1.5}},
        "simulation": {"t_final": 1.0}})


SCENARIOS = {
    "third-order": lambda: short("third-order", 1.0),
    "liu-motor": lambda: short("liu-motor", 1.0),
    "parameterised": _parameterised,
}


@pytest.fixture(scope="module")
def feasible():
    """The resolve doc example: paper-motor-feasible resolved (b estimated by DE) once."""
    return smcde.resolve(smcde.load_scenario("paper-motor-feasible"))


def test_resolve_doc_example(feasible):
    # As in the docstring of smcde.resolve.
    assert (round(feasible.controller.b_hat, 6), feasible.controller.sources["b_hat"]) == \
        (23.0, "estimated (de)")
    assert isinstance(feasible, smcde.Problem)


def test_resolve_returns_a_problem_as_it_is(feasible):
    assert smcde.resolve(feasible) is feasible


def _assert_same_run(a, b):
    for name in TRAJECTORIES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.b_hat == b.b_hat
    assert a.scenario == b.scenario


@pytest.mark.parametrize("name", sorted(SCENARIOS), ids=sorted(SCENARIOS))
def test_simulate_problem_equals_simulate_scenario(name):
    scenario = SCENARIOS[name]()
    problem = smcde.resolve(scenario)
    from_problem = smcde.simulate(problem)
    assert from_problem.problem is problem
    _assert_same_run(from_problem, smcde.simulate(scenario))


def test_simulate_estimated_problem_equals_scenario_with_its_estimation(feasible):
    scenario = smcde.load_scenario("paper-motor-feasible")
    problem = smcde.resolve(scenario.with_values({"simulation.t_final": 1.0}),
                            estimation=feasible.controller.estimation)
    from_problem = smcde.simulate(problem)
    assert from_problem.x.shape == (1001, 2)  # the simulate doc example's shape
    _assert_same_run(from_problem,
                     smcde.simulate(scenario.with_values({"simulation.t_final": 1.0}),
                                    estimation=feasible.controller.estimation))


def test_simulate_problem_with_an_estimation_is_refused(feasible):
    with pytest.raises(ScenarioError, match="the problem is already resolved"):
        smcde.simulate(feasible, estimation=feasible.controller.estimation)


@pytest.mark.parametrize(
    ("name", "variants"),
    [
        ("liu-motor", {"plant.b": [100.0, 133.0, 160.0]}),
        ("third-order", {"plant.u_max": [1.0, 2.0], "controller.eta": [0.6, 0.8]}),
        ("parameterised", {"plant.x0": [[0.3, 0.0], [-0.2, 0.1]]}),
    ],
    ids=["liu-b", "third-u_max-eta", "parameterised-x0"],
)
def test_simulate_batch_problem_equals_simulate_batch_scenario(name, variants):
    scenario = SCENARIOS[name]()
    problem = smcde.resolve(scenario)
    from_problem = smcde.simulate_batch(problem, variants, workers=1)
    from_scenario = smcde.simulate_batch(scenario, variants, workers=1)
    assert from_problem.problem is problem
    assert set(from_problem.metrics) == set(from_scenario.metrics)
    for key in from_problem.metrics:
        np.testing.assert_array_equal(from_problem.metrics[key], from_scenario.metrics[key],
                                      err_msg=key)
    assert set(from_problem.variants) == set(from_scenario.variants)
    for key in from_problem.variants:
        np.testing.assert_array_equal(from_problem.variants[key], from_scenario.variants[key])
    assert (from_problem.b_hat, from_problem.params_hat) == \
        (from_scenario.b_hat, from_scenario.params_hat)
    assert from_problem.scenario == from_scenario.scenario


# -- every public function checks its arguments ------------------------------------------
class _Wrong:
    """A value of no type any argument takes."""

    def __repr__(self):
        return "<wrong>"


def _public_calls(tmp):
    """{name: (function, valid arguments)} for every function and class the package and its
    subpackages export that takes arguments (scheduler: any object is a Dask client)."""
    import control
    import smcde.engine
    import smcde.scenario
    import smcde.studies

    sc = short("liu-motor", 0.2)
    problem = smcde.resolve(sc)
    result = smcde.simulate(problem)
    dist = [smcde.parse_vary("b=uniform(100,150)")]
    estimated = short("paper-motor", 0.2, estimation__generations=2, estimation__population=6)
    return {
        "simulate": (smcde.simulate, {"scenario": sc, "estimation": None}),
        "simulate_batch": (smcde.simulate_batch, {
            "scenario": sc, "variants": {"plant.b": [120.0]}, "workers": 1, "chunk_size": 8,
            "progress": None, "checkpoint": None}),
        "run_variants": (smcde.engine.run_variants, {"problem": problem,
                                                     "variants": {"plant.b": [120.0]}}),
        "run_problem": (smcde.engine.run_problem, {"problem": problem}),
        "feasibility": (smcde.feasibility, {"scenario": sc, "estimation": None}),
        "compute_metrics": (smcde.compute_metrics, {"result": result}),
        "trajectory_columns": (smcde.trajectory_columns, {"order": 2, "extra": ()}),
        "write_figures": (smcde.write_figures, {"result": result, "out_dir": tmp / "f"}),
        "export_c": (smcde.export_c, {"problem": problem, "out_dir": tmp / "c",
                                      "prefix": "m"}),
        "to_control": (smcde.to_control, {"scenario_or_problem": problem}),
        "plant_from_control": (smcde.plant_from_control, {
            "sys": control.tf([133], [1, 25, 0]), "u_max": 0.3, "u_min": None}),
        "DiscreteController": (smcde.DiscreteController, {"problem": problem, "log": None}),
        "load_scenario": (smcde.load_scenario, {"path_or_name": "liu-motor"}),
        "builtin_text": (smcde.scenario.builtin_text, {"name": "liu-motor"}),
        "scenario_from_dict": (smcde.scenario_from_dict, {"data": sc.to_dict(), "source": ""}),
        "with_values": (sc.with_values, {"values": {"plant.b": 120.0}}),
        "parse_vary": (smcde.parse_vary, {"text": "b=uniform(1,2)", "source": "vary",
                                          "scenario": sc}),
        "montecarlo": (smcde.montecarlo, {
            "scenario": sc, "distributions": dist, "samples": 2, "rng": 0, "workers": 1,
            "progress": None, "checkpoint_dir": None, "resume": False, "chunk_size": 2}),
        "tune": (smcde.studies.tune, {"scenario": sc, "workers": 1, "progress": None,
                                      "checkpoint_dir": None, "resume": False}),
        "compare_compensation": (smcde.compare_compensation, {
            "scenario": sc, "laws": None, "distributions": (), "samples": 0, "rng": 0,
            "workers": 1, "progress": None, "estimation": None}),
        "resolve": (smcde.resolve, {"scenario": sc, "estimation": None}),
        "estimate": (smcde.estimate, {"scenario": estimated, "data": None, "method": None,
                                      "rng": None, "progress": None}),
        "compare_optimizers": (smcde.compare_optimizers, {"scenario": estimated,
                                                          "repeats": 1, "progress": None}),
        "feasibility_report": (smcde.analysis.feasibility_report, {"problem": problem}),
        "write_fmu": (smcde.write_fmu, {"problem": problem, "out_dir": tmp / "fmu",
                                        "compiler": False}),
    }


#: Public functions not swept here (none left: resolve, estimate, compare_optimizers and
#: feasibility_report were added to the sweep after the estimation and feasibility work)
NOT_YET: set[str] = set()


@pytest.fixture(scope="module")
def public_calls(tmp_path_factory):
    return _public_calls(tmp_path_factory.mktemp("api"))


def test_the_sweep_covers_every_exported_callable(public_calls):
    import importlib
    import inspect

    exported = set()
    for module in ("smcde", "smcde.analysis", "smcde.control", "smcde.engine",
                   "smcde.estimation", "smcde.export", "smcde.model", "smcde.scenario",
                   "smcde.studies"):
        mod = importlib.import_module(module)
        for name in mod.__all__:
            obj = getattr(mod, name)
            takes = inspect.isfunction(obj) and inspect.signature(obj).parameters
            if takes or (inspect.isclass(obj) and not issubclass(obj, BaseException)
                         and not hasattr(obj, "__dataclass_fields__")):
                exported.add(name)
    exported.discard("builtin_scenarios")  # takes nothing
    names = {"csv_columns": "trajectory_columns"}
    covered = {names.get(n, n) for n in exported} - NOT_YET
    # and the method with_values, which the issue named
    assert covered | {"with_values"} == set(public_calls) == set(CALLS), \
        covered ^ set(public_calls)


CALLS = [
    "simulate", "simulate_batch", "run_variants", "run_problem", "feasibility",
    "compute_metrics", "trajectory_columns", "write_figures", "export_c", "to_control",
    "plant_from_control", "DiscreteController", "load_scenario", "builtin_text",
    "scenario_from_dict", "with_values", "parse_vary", "montecarlo", "tune",
    "compare_compensation", "resolve", "estimate", "compare_optimizers", "feasibility_report",
    "write_fmu"]


@pytest.mark.parametrize("function", CALLS)
def test_every_argument_of_the_wrong_type_is_a_one_line_error_naming_it(public_calls,
                                                                        function):
    # before: AttributeError, LinAlgError, "cannot create weak reference", OverflowError
    call, valid = public_calls[function]
    for name in valid:
        wrong = {**valid, name: _Wrong()}
        with pytest.raises(smcde.SmcdeError) as caught:
            call(**wrong)
        message = str(caught.value)
        assert name in message and ("<wrong>" in message or "_Wrong" in message), message
        assert "\n" not in message, message


# -- a scenario is resolved once (issue 21, point 3) --

def test_resolving_the_same_scenario_again_is_a_look_up(monkeypatch):
    from smcde.estimation import pipeline
    from smcde.model import resolution

    calls = []
    real = pipeline.estimate
    monkeypatch.setattr(pipeline, "estimate", lambda sc: calls.append(sc) or real(sc))
    sc = short("paper-motor", 0.5)  # b_hat = "estimate": resolving runs DE
    assert sc.controller.b_hat == "estimate"
    first = smcde.resolve(sc)
    assert smcde.resolve(sc) is first and len(calls) == 1
    a, b = smcde.simulate(sc), smcde.simulate(first)
    assert len(calls) == 1 and np.array_equal(a.u, b.u) and a.problem is first
    other = sc.with_values({"controller.eta": sc.controller.eta})  # equal, another object
    assert smcde.resolve(other) is not first and len(calls) == 2
    # the same values as resolving afresh, bit for bit
    resolution._RESOLVED.clear()
    fresh = smcde.simulate(sc)
    assert np.array_equal(fresh.u, a.u) and fresh.b_hat == a.b_hat


def test_problems_are_kept_only_for_living_scenarios_and_a_few():
    import gc

    from smcde.model import resolution as pipeline  # the resolver keeps the problems

    pipeline._RESOLVED.clear()
    kept = [short("liu-motor", 0.1 + 0.01 * i) for i in range(pipeline.KEPT_PROBLEMS + 3)]
    for sc in kept:
        smcde.resolve(sc)
    assert len(pipeline._RESOLVED) == pipeline.KEPT_PROBLEMS
    sc = short("liu-motor", 0.05)
    smcde.resolve(sc)
    key = id(sc)
    del sc
    gc.collect()
    newcomer = short("liu-motor", 0.06)  # may reuse the id: its own problem all the same
    problem = smcde.resolve(newcomer)
    assert problem.scenario.simulation.t_final == 0.06
    assert key not in pipeline._RESOLVED or pipeline._RESOLVED[key][0]() is newcomer
    assert all(ref() is not None for ref, _ in pipeline._RESOLVED.values())  # no dead ones
