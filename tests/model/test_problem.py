"""The resolved problem (smcde.model.problem.resolve): sources, D, grids, and reloading."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import sympy as sp

import smcde
import smcde.estimation.identification
import smcde.model.reference
import smcde.scenario.expressions
import smcde.scenario.schema
from smcde.errors import ScenarioError
from smcde.model.problem import ControllerValues, Problem, build_problem

from ..conftest import short

T = sp.Symbol("t", real=True)
X1, X2 = sp.symbols("x1 x2", real=True)


def _scenario(*, plant=None, controller=None, simulation=None, estimation=None):
    data = {
        "plant": {"order": 2, "f": "-a*x2 - z*x1", "b": 4.0, "u_max": 1.0,
                  "params": {"z": 0.5, "a": 2.0}},  # written unsorted on purpose
        "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 0.5},
        "simulation": {"t_final": 0.5, "sample_time": 0.01},
    }
    for section, values in (("plant", plant), ("controller", controller),
                            ("simulation", simulation), ("estimation", estimation)):
        data.setdefault(section, {}).update(values or {})
    return smcde.scenario_from_dict(data)


@pytest.fixture(scope="module")
def feasible_result():
    """paper-motor-feasible (b_hat = "estimate") cut to 2 s, estimated and run once."""
    return smcde.simulate(short("paper-motor-feasible", 2.0))


# --- where b_hat and f-hat come from ---------------------------------------------------

def test_b_hat_written_in_the_scenario():
    problem = build_problem(_scenario(controller={"b_hat": 3.0}))
    assert problem.controller.b_hat == 3.0
    assert problem.controller.sources["b_hat"] == "controller.b_hat"
    assert problem.controller.estimation is None


def test_b_hat_defaults_to_plant_b():
    problem = build_problem(_scenario())
    assert problem.controller.b_hat == 4.0
    assert problem.controller.sources["b_hat"] == "plant.b (default)"
    assert problem.scenario.controller.b_hat == 4.0


def test_b_hat_estimated_by_de(feasible_result):
    problem = feasible_result.problem
    est = problem.controller.estimation
    assert isinstance(est, smcde.EstimationResult) and est.method == "de"
    assert problem.controller.sources == {"b_hat": "estimated (de)"}
    assert problem.controller.b_hat == est.x["b"]
    # Noise-free, disturbance-free experiment (the built-in's [notes]): J -> 0, b -> 23.
    np.testing.assert_allclose(problem.controller.b_hat, 23.0, rtol=1e-6)


@pytest.mark.parametrize(
    ("controller", "estimate", "expected"),
    [
        ({}, {}, {"a": "plant.params (default)", "z": "plant.params (default)"}),
        ({"params": {"a": 1.5}}, {}, {"a": "controller.params", "z": "plant.params (default)"}),
        ({"params": {"a": 1.5}}, {"method": "lstsq", "params_hat": {"a": 1.8}},
         {"a": "estimated (lstsq)", "z": "plant.params (default)"}),
        ({"params": {"z": 0.4}}, {"params_hat": {"a": 1.8}},
         {"a": "estimated (estimate)", "z": "controller.params"}),
    ],
    ids=["defaults", "controller-params", "estimated-over-written", "estimated-unnamed"],
)
def test_f_hat_parameter_sources(controller, estimate, expected):
    estimated = "method" in estimate or "params_hat" in estimate
    if estimated:
        controller = {**controller, "b_hat": "estimate"}
        scenario = _scenario(controller=controller,
                             estimation={"parameters": {"b": [1.0, 10.0]}})
        problem = build_problem(scenario, b_hat=3.9, **estimate)
        # b_hat and the estimated parameter name the same method.
        assert problem.controller.sources["b_hat"] == expected["a"]
        assert problem.controller.b_hat == 3.9
    else:
        problem = build_problem(_scenario(controller=controller))
    values = {"a": 2.0, "z": 0.5, **controller.get("params", {}),
              **estimate.get("params_hat", {})}
    assert {k: v for k, v in problem.controller.sources.items() if k != "b_hat"} == expected
    assert problem.controller.params == values
    assert problem.scenario.controller.params == values  # the scenario as it runs
    a, z = sp.symbols("a z", real=True)
    f = -a * X2 - z * X1
    assert sp.simplify(problem.f_hat - f.subs({a: values["a"], z: values["z"]})) == 0
    assert sp.simplify(problem.plant.f_true - f.subs({a: 2.0, z: 0.5})) == 0


def test_estimate_without_an_estimate_is_refused():
    scenario = short("paper-motor-feasible", 1.0)
    with pytest.raises(ScenarioError, match=r"controller.b_hat = 'estimate': an estimate of b "
                       r"is needed first \(smcde.resolve and smcde.simulate run the "
                       r"estimation\)"):
        build_problem(scenario)


def test_an_estimate_cannot_replace_a_fixed_b_hat():
    with pytest.raises(ScenarioError, match=r"controller.b_hat = 3 is fixed: an estimate "
                       r"cannot replace it; set controller.b_hat = \"estimate\""):
        build_problem(_scenario(controller={"b_hat": 3.0}), b_hat=2.5)
    with pytest.raises(ScenarioError, match=r"controller.b_hat = 4 is fixed"):
        build_problem(_scenario(), b_hat=4.0)  # also when b_hat is defaulted from plant.b


# --- the disturbance bound D -----------------------------------------------------------

def test_d_from_the_scenario():
    problem = build_problem(_scenario(plant={"disturbance": "3*sin(t)", "disturbance_bound": 4.0}))
    assert (problem.disturbance_bound, problem.disturbance_bound_source) == (4.0, "scenario")


@pytest.mark.parametrize(
    ("sample_time", "substeps", "t_final"),
    [(0.1, 1, 1.0), (0.1, 3, 1.0), (0.01, 2, 0.5)],
    ids=["S1", "S3", "fine-S2"],
)
def test_d_derived_is_max_abs_d_at_the_rk4_stage_times(sample_time, substeps, t_final):
    problem = build_problem(_scenario(plant={"disturbance": "a*sin(2*pi*t) - 0.5"},
                                simulation={"sample_time": sample_time,
                                            "substeps": substeps, "t_final": t_final}))
    count = int(round(t_final / sample_time)) + 1
    h = sample_time / substeps
    k = np.arange(2 * substeps * (count - 1) + 1)
    d = 2.0 * np.sin(2 * np.pi * k * h / 2) - 0.5  # own evaluation, a = 2 (plant.params)
    np.testing.assert_allclose(problem.d_fine, d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(problem.disturbance, d[:: 2 * substeps], rtol=0, atol=1e-12)
    assert problem.disturbance_bound_source == "max |d| over the run"
    np.testing.assert_allclose(problem.disturbance_bound, np.max(np.abs(d)), rtol=1e-12)
    # With Ts = 0.1 the stage time 0.75 = 15 h/2 reaches the trough -2.5, which no
    # sample time reaches (|d(0.7)| = 2.40): D is taken over the stages, not the samples.
    if sample_time == 0.1:
        np.testing.assert_allclose(problem.disturbance_bound, 2.5, rtol=1e-12)
        assert np.max(np.abs(problem.disturbance)) < 2.45


def test_zero_disturbance_gives_d_zero():
    problem = build_problem(_scenario())
    assert problem.disturbance_bound == 0.0
    assert not problem.d_fine.any()


# --- grids and parameter vectors -------------------------------------------------------

@pytest.mark.parametrize("substeps", [1, 4], ids=["S1", "S4"])
def test_grid_shapes_values_and_read_only(substeps):
    problem = build_problem(_scenario(simulation={"substeps": substeps}))
    count, n = 51, 2
    assert problem.t.shape == (count,)
    assert problem.yd.shape == (count, n + 1)
    assert problem.d_fine.shape == (2 * substeps * (count - 1) + 1,)
    assert problem.disturbance.shape == (count,)
    np.testing.assert_allclose(problem.t, np.arange(count) * 0.01, rtol=0, atol=1e-15)
    t = problem.t  # y_d = sin t: derivatives sin, cos, -sin (analytic)
    np.testing.assert_allclose(problem.yd, np.column_stack([np.sin(t), np.cos(t), -np.sin(t)]),
                               rtol=0, atol=1e-14)
    for name in ("t", "yd", "d_fine"):
        array = getattr(problem, name)
        assert not array.flags.writeable, name
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    assert (problem.order, problem.sample_time, problem.substeps) == (2, 0.01, substeps)


def test_p_true_and_p_hat_in_sorted_parameter_order():
    problem = build_problem(_scenario(controller={"params": {"z": 0.25}}))
    assert problem.plant.parameters == ("a", "z")
    np.testing.assert_array_equal(problem.p_true, [2.0, 0.5])
    np.testing.assert_array_equal(problem.p_hat, [2.0, 0.25])
    assert problem.p_true.dtype == problem.p_hat.dtype == np.float64


def test_problem_without_parameters_has_empty_vectors():
    problem = build_problem(short("third-order", 0.5))
    assert problem.plant.parameters == ()
    assert problem.p_true.shape == problem.p_hat.shape == (0,)
    assert isinstance(problem, Problem) and isinstance(problem.controller, ControllerValues)


# --- the reload guarantee --------------------------------------------------------------

PARAMETERISED = {
    "plant": {"order": 2, "f": "-a*x2 + 0.3*sin(t)", "b": 4.0, "u_max": 1.0,
              "disturbance": "0.2*cos(3*t)", "x0": [0.3, 0.0], "params": {"a": 2.0}},
    "reference": {"y_d": "sin(t)"},
    "controller": {"eta": 0.5, "params": {"a": 1.5}},  # b_hat defaulted to plant.b
    "simulation": {"t_final": 2.0},
}


@pytest.mark.parametrize("case", ["paper-motor-feasible", "parameterised", "third-order"],
                         ids=["estimated-b_hat", "defaulted-b_hat-f-hat", "third-order"])
def test_reloading_the_scenario_that_ran_gives_the_same_run(case, feasible_result, tmp_path):
    if case == "paper-motor-feasible":
        first = feasible_result
    elif case == "parameterised":
        first = smcde.simulate(smcde.scenario_from_dict(PARAMETERISED))
    else:
        first = smcde.simulate(short(case, 2.0))
    ran = first.scenario
    assert isinstance(ran.controller.b_hat, float)
    assert ran.controller.b_hat == first.problem.controller.b_hat
    path = tmp_path / "ran.toml"
    path.write_text(ran.to_toml())
    reloaded = smcde.load_scenario(path)
    assert reloaded.controller == ran.controller
    again = smcde.simulate(reloaded)
    assert again.problem.controller.sources["b_hat"] == "controller.b_hat"
    assert again.problem.controller.params == first.problem.controller.params
    for name in ("x", "u", "v", "s", "lambda_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name), err_msg=name)


# --- parsed once -----------------------------------------------------------------------

def _modules_importing(name):
    """Every loaded smcde module holding the expressions function ``name`` by name."""
    original = getattr(smcde.scenario.expressions, name)
    return [m for key, m in sorted(sys.modules.items())
            if key.startswith("smcde") and getattr(m, name, None) is original]


def test_expressions_are_parsed_and_differentiated_once(tmp_path, monkeypatch):
    path = tmp_path / "third.toml"
    path.write_text(short("third-order", 0.5).to_toml())
    parse_users = _modules_importing("parse_expression")
    derivative_users = _modules_importing("derivatives")
    # The modules that import them by name (grep src), plus their home module.
    assert {smcde.scenario.schema, smcde.estimation.identification,
            smcde.scenario.expressions} <= set(parse_users)
    assert {smcde.scenario.schema, smcde.model.reference,
            smcde.scenario.expressions} <= set(derivative_users)
    calls = {"parse": [], "derivatives": []}

    def counting(kind, module, original):
        def wrapper(*args, **kwargs):
            calls[kind].append((module.__name__, kwargs.get("key")))
            return original(*args, **kwargs)
        return wrapper

    for module in parse_users:
        monkeypatch.setattr(module, "parse_expression",
                            counting("parse", module, module.parse_expression))
    for module in derivative_users:
        monkeypatch.setattr(module, "derivatives",
                            counting("derivatives", module, module.derivatives))

    # parsed and differentiated expressions are kept for the process (scenario/schema.py):
    # start from empty memories so that the first parse is counted
    smcde.scenario.schema._parsed.cache_clear()
    smcde.scenario.schema._derivatives.cache_clear()
    scenario = smcde.load_scenario(path)
    result = smcde.simulate(scenario)
    smcde.compute_metrics(result)
    smcde.simulate(scenario.with_values({"plant.b": 3.0}))  # unchanged expressions: kept

    assert sorted(calls["parse"]) == sorted(
        [("smcde.scenario.schema", "plant.f"), ("smcde.scenario.schema", "plant.disturbance"),
         ("smcde.scenario.schema", "reference.y_d")])
    assert calls["derivatives"] == [("smcde.scenario.schema", "reference.y_d")]


@pytest.mark.parametrize("d", ["sqrt(t - 0.25)", "1/t"], ids=["sqrt", "pole"])
def test_a_disturbance_undefined_on_the_run_is_refused_naming_it(d):
    sc = smcde.scenario_from_dict({"plant": {"order": 1, "b": 1.0, "u_max": 1.0,
                                             "disturbance": d},
                                   "reference": {"y_d": "0"}, "controller": {"eta": 1.0},
                                   "simulation": {"t_final": 0.5}})
    with pytest.raises(smcde.ScenarioError, match=r"plant.disturbance = .* not finite at t = "):
        build_problem(sc)


def test_a_disturbance_too_costly_for_the_stage_grid_is_refused(monkeypatch):
    import smcde.model.problem as module

    monkeypatch.setattr(module, "MAX_GRID_SECONDS", 1e-3)
    sc = smcde.scenario_from_dict({
        "plant": {"order": 1, "b": 1.0, "u_max": 1.0,
                  "disturbance": "sin(t) + cos(2*t) * exp(-t / 9)"},
        "reference": {"y_d": "sin(t)"}, "controller": {"eta": 1.0},
        "simulation": {"t_final": 100.0, "sample_time": 0.001, "substeps": 2}})
    with pytest.raises(smcde.ScenarioError, match=r"plant.disturbance: evaluating d\(t\) at "
                       r"the 400001 RK4 stage times of the run would take about"):
        smcde.resolve(sc)
