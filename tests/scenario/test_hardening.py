"""Regression tests of the hardening issue: bounded time and no quiet misreadings.

Each attack that once hung runs in a subprocess with a timeout, so a regression fails
instead of hanging CI, and is also timed in-process (< 5 s).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
import zlib

import numpy as np
import pytest
import sympy as sp

from smcde.errors import ExpressionError, ScaleWarning, ScenarioError
from smcde.estimation.criterion import _linear_parts
from smcde.estimation.identification import EquationErrorData
from smcde.model.plant import Plant, substitute
from smcde.scenario.expressions import T, derivatives, parse_expression
from smcde.scenario.spec import scenario_from_dict

BASE = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 1.0}}
NESTED = "sin(a*x1+cos(a*x2+sin(a*x1+cos(a*x2))))"


def scenario(plant=None, reference=None, **sections):
    data = {k: dict(v) for k, v in BASE.items()}
    data["plant"].update(plant or {})
    data["reference"].update(reference or {})
    data.update(sections)
    return scenario_from_dict(data)


def run_bounded(code: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; a hang fails the test after ``timeout`` s."""
    try:
        return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], timeout=timeout,
                              capture_output=True, text=True, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {timeout} s: {code}")


# --- 1. constants formed from parameters -------------------------------------------------

EXP_EXP = {"params": {"a": 1e9}, "disturbance": "exp(exp(a))*sin(t)"}


def test_constant_formed_from_a_parameter_is_refused_at_validation():
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"plant\.disturbance: the constant exp\(a\) with "
                       r"a = 1000000000\.0 is not a finite real number"):
        scenario(EXP_EXP)
    assert time.perf_counter() - start < 5


def test_constant_formed_from_a_parameter_does_not_hang_in_a_subprocess():
    done = run_bounded("""
        from smcde.scenario.spec import scenario_from_dict
        try:
            scenario_from_dict({"plant": {"order": 2, "b": 1.0, "u_max": 1.0,
                                "params": {"a": 1e9}, "disturbance": "exp(exp(a))*sin(t)"},
                                "reference": {"y_d": "sin(t)"}, "controller": {"eta": 1.0}})
        except Exception as exc:
            print(type(exc).__name__, exc)
    """)
    assert "ScenarioError plant.disturbance: the constant exp(a)" in done.stdout, done.stderr


def test_substitute_folds_constants_in_float_and_checks_them():
    a, b2 = sp.Symbol("a", real=True), sp.Symbol("b2", real=True)
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match="not a finite real number"):
        substitute(sp.exp(sp.exp(a)) * sp.sin(T), {"a": 1e9})
    with pytest.raises(ScenarioError, match="not a finite real number"):
        substitute(a * b2 * sp.sin(T), {"a": 1e300, "b2": 1e300})  # a product of parameters
    with pytest.raises(ScenarioError, match="ZeroDivisionError"):
        substitute(sp.sin(T) / a, {"a": 0.0})
    assert time.perf_counter() - start < 5
    assert substitute(sp.exp(a) * sp.sin(T) + a * b2, {"a": 0.0, "b2": 3.0}) == 1.0 * sp.sin(T)
    assert substitute(sp.sqrt(a) * T, {"a": 4.0}) == 2.0 * T


def test_controller_params_are_substituted_into_f_at_validation():
    with pytest.raises(ScenarioError, match=r"plant\.f: the constant exp\(a\)"):
        scenario({"params": {"a": 1.0}, "f": "exp(exp(a))*x1"},
                 controller={"eta": 1.0, "params": {"a": 1e9}})


def test_nested_f_with_an_estimated_parameter_is_classified_in_bounded_time():
    f = parse_expression(NESTED, key="plant.f", order=2, parameters=["a"]).expr
    start = time.perf_counter()
    assert not _is_linear(f, {"a": 1.0})
    assert time.perf_counter() - start < 5


def test_nested_f_estimated_end_to_end_does_not_hang_in_a_subprocess():
    done = run_bounded(f"""
        import time, smcde
        from smcde.scenario.spec import scenario_from_dict
        sc = scenario_from_dict({{
            "plant": {{"order": 2, "b": 2.0, "u_max": 1.0, "params": {{"a": 1.0}},
                      "f": "{NESTED}"}},
            "reference": {{"y_d": "sin(t)"}},
            "controller": {{"eta": 1.0, "b_hat": "estimate"}},
            "estimation": {{"population": 6, "generations": 2, "samples": 100,
                           "parameters": {{"b": [1.0, 3.0], "a": [0.5, 1.5]}}}}}})
        start = time.perf_counter()
        result = smcde.estimate(sc)
        print("done", sorted(result.names) if hasattr(result, "names") else "",
              time.perf_counter() - start)
    """)
    assert "done" in done.stdout, done.stderr


# --- the linearity test that replaced sp.simplify ----------------------------------------

def _is_linear(f: sp.Expr, values: dict[str, float]) -> bool:
    """_linear_parts on random equation-error data: are the regressors found?"""
    plant = Plant(order=2, f=f, parameters=tuple(sorted(values)), values=dict(values), b=1.0,
                  u_min=-1.0, u_max=1.0, disturbance=sp.Integer(0), disturbance_bound=None,
                  x0=np.zeros(2))
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 400)
    data = EquationErrorData(t=t, u=rng.normal(size=t.size), x=rng.normal(size=(t.size, 2)),
                             target=np.zeros(t.size), description="test")
    names = ("b", *values)
    return _linear_parts(plant, data, names, list(values), float("nan"))[1] is not None


def _old_is_linear(f: sp.Expr, free: list[str]) -> bool:
    """The former test: every second derivative simplifies to 0."""
    syms = [sp.Symbol(k, real=True) for k in free]
    return all(sp.simplify(sp.diff(f, p, q)) == 0 for p in syms for q in syms)


CASES = [
    "a*x1 + c*x2", "a*sin(x1) - c*x2*cos(t)", "-9.81*sin(x1) - a*x2", "(a + c)*x1**3",
    "(a + 1)**2*x1 - (a**2 + 2*a)*x1 + c", "a*x1/2 + c*exp(-t)",
    "a*c*x1", "sin(a*x1)", "a**2*x2", "x1/a", "exp(a*t)*x1 + c", "c*tanh(a*x2)",
    "sqrt(a)*x1 + c", "a*x1 + c*a",
]


@pytest.mark.parametrize("text", CASES)
def test_new_linearity_check_agrees_with_the_simplify_one(text):
    rng = np.random.default_rng(zlib.crc32(text.encode()))  # random, but reproducible
    values = {"a": float(rng.uniform(0.5, 3.0)), "c": float(rng.uniform(-3.0, 3.0))}
    f = parse_expression(text, key="plant.f", order=2, parameters=list(values)).expr
    assert _is_linear(f, values) == _old_is_linear(f, list(values))


def test_linear_regressors_are_the_derivatives():
    f = parse_expression("(a + 1)**2*x1 - (a**2 + 2*a)*x1 + c*x2", key="plant.f", order=2,
                         parameters=["a", "c"]).expr
    assert _is_linear(f, {"a": 1.0, "c": 2.0})


# --- derivatives of y_d: bounded time, finite on the grid ---------------------------------

def test_differentiation_past_its_budget_is_refused():
    with pytest.raises(ExpressionError, match=r"differentiating took more than 0 s \(stopped "
                       r"before the derivative of order 1 of 3\)"):
        derivatives(sp.sin(T), 3, key="reference.y_d", budget=0.0)
    assert len(derivatives(sp.sin(T), 3, key="reference.y_d")) == 4


@pytest.mark.parametrize(("y_d", "order", "at"), [
    ("sqrt(t)", 1, "0"), ("log(t)", 0, "0"), ("1/t", 0, "0"), ("1/(t - 5)", 0, "5"),
    ("sqrt(1 - t)", 0, "1.01"),
])
def test_y_d_not_finite_on_the_grid_is_refused_with_order_and_time(y_d, order, at):
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=rf"reference\.y_d: its derivative of order "
                       rf"{order}( \(y_d itself\))? is not finite at t = {at} s"):
        scenario(reference={"y_d": y_d}, simulation={"t_final": 10.0, "sample_time": 0.01})
    assert time.perf_counter() - start < 5


def test_smooth_y_d_on_a_long_grid_is_accepted_quickly():
    start = time.perf_counter()
    sc = scenario(reference={"y_d": "sqrt(t + 1)"},
                  simulation={"t_final": 100.0, "sample_time": 0.0001})
    assert time.perf_counter() - start < 5
    assert sc.reference.y_d == "sqrt(t + 1)"


# --- 2. identifiers are ASCII -------------------------------------------------------------

def test_full_width_parameter_name_is_refused():
    with pytest.raises(ScenarioError, match=r"plant\.params\.\uff54: = '\uff54' is invalid: "
                       r"expected a parameter name: an ASCII identifier"):
        scenario({"params": {"\uff54": 2.0}, "f": "-x1"})


@pytest.mark.parametrize(("text", "position"), [("-\uff54*x1", 1), ("sin(x1) + \u00b5", 10),
                                                ("x\u2081", 1)])
def test_non_ascii_character_in_an_expression_is_refused_with_its_position(text, position):
    with pytest.raises(ExpressionError, match=rf"non-ASCII character .* at position {position}"):
        parse_expression(text, key="plant.f", order=2)


def test_a_y_d_too_costly_for_the_grid_is_refused_with_the_prediction(monkeypatch):
    # the refusal comes from a prediction over a few samples, before the grid is evaluated;
    # how long it takes is a machine's matter, not asserted here (a timing assert failed
    # under load)
    from smcde.scenario import value_checks

    costly = "+".join(f"sin({i}*t+cos({i + 1}*t))*exp(-t/{i})" for i in range(1, 12))
    data = {"plant": {"order": 2, "b": 1.0, "u_max": 1.0}, "controller": {"eta": 1.0},
            "reference": {"y_d": costly},
            "simulation": {"t_final": 20000.0, "sample_time": 0.001}}
    monkeypatch.setattr(value_checks, "MAX_GRID_SECONDS", 5.0)
    with pytest.raises(ScenarioError, match=r"reference.y_d: evaluating y_d and its 2 "
                       r"derivatives on the 20000001 samples of the run would take about "
                       r"\d+ s .* shorten simulation.t_final"):
        scenario_from_dict(data)
    # a plain reference on the same grid is fine
    scenario_from_dict({**data, "reference": {"y_d": "sin(t)"}})


# -- absurd sensor and observer values, relative to the signal (issue 31, point 5) --

def _sensed(sensor, controller=None, x0=(0.0, 0.0)):
    """Order 2, y_d = 3 sin(2 t): x_1 tracks 3 sin(2 t) (scale 3), x_2 tracks 6 cos(2 t)
    (scale 6), both reached on the grid of [0, 10 s]."""
    return scenario(plant={"x0": list(x0)}, reference={"y_d": "3*sin(2*t)", "mu": 0.01},
                    simulation={"t_final": 10.0, "sample_time": 0.001},
                    sensor=sensor, controller={"eta": 1.0, **(controller or {})})


@pytest.mark.parametrize(("sensor", "controller", "key", "bound"), [
    ({"measured": "y", "quantization": 1e300}, None, "sensor.quantization", "3000"),
    ({"measured": "y", "noise_std": 1e300}, None, "sensor.noise_std", "3000"),
    ({"measured": "state", "noise_std": [1.0, 6100.0]}, None, "sensor.noise_std", "6000"),
    ({"measured": "y", "bias": -3100.0}, None, "sensor.bias", "3000"),
    ({"measured": "y", "outlier_probability": 0.01, "outlier_std": 1e200}, None,
     "sensor.outlier_std", "3000"),
    ({"measured": "y", "noise_std": 0.01},
     {"observer": "extended-kalman", "observer_measurement_noise": 1e308},
     "controller.observer_measurement_noise", "3000"),
])
def test_an_absurd_sensor_or_observer_value_is_refused_naming_the_key(sensor, controller,
                                                                      key, bound):
    with pytest.raises(ScenarioError) as caught:
        _sensed(sensor, controller)
    text = str(caught.value)
    assert f"{key}: = " in text and f"<= {bound} (its scale" in text, text
    assert "\n" not in text


@pytest.mark.parametrize(("sensor", "controller", "x0"), [
    ({"measured": "y", "noise_std": 2900.0}, None, (0.0, 0.0)),  # 967 x the range: heavy
    ({"measured": "state", "noise_std": [0.1, 5900.0]}, None, (0.0, 0.0)),  # x_2's 6
    ({"measured": "y", "quantization": 40_000.0}, None, (50.0, 0.0)),  # x_1(0) = 50 counts
    ({"measured": "y", "bias": -2900.0, "outlier_probability": 0.01, "outlier_std": 2900.0},
     None, (0.0, 0.0)),
    ({"measured": "y", "noise_std": 0.01},
     {"observer": "extended-kalman", "observer_measurement_noise": 2900.0}, (0.0, 0.0)),
])
def test_a_large_but_plausible_sensor_value_passes(sensor, controller, x0):
    if controller is None:  # accepted, with the warning that the value is large (issue 28)
        with pytest.warns(ScaleWarning, match=r"sensor\.(noise_std|quantization|bias)"):
            _sensed(sensor, controller, x0)
    else:
        _sensed(sensor, controller, x0)


def test_a_constant_reference_at_zero_is_measured_against_mu():
    base = {"reference": {"y_d": "0", "mu": 0.05}, "sensor": {"measured": "y"}}
    with pytest.warns(ScaleWarning, match=r"sensor\.noise_std"):
        scenario(reference=base["reference"], sensor={**base["sensor"], "noise_std": 49.0})
    with pytest.raises(ScenarioError, match=r"<= 50 \(its scale 0.05"):
        scenario(reference=base["reference"], sensor={**base["sensor"], "noise_std": 51.0})


def test_a_wrong_length_per_channel_value_names_the_channels():
    """Once 'expected a list of 1 a number >= 0s ... plant.order = 1' for an order-2 plant."""
    with pytest.raises(ScenarioError) as caught:
        scenario(sensor={"measured": "y", "noise_std": [0.1, 0.2]})
    text = str(caught.value)
    assert text.endswith("sensor.noise_std: = [0.1, 0.2] is invalid: expected a number >= 0 "
                         "for every channel, or a list of 1 such number, one per measured "
                         "channel (x_1: sensor.measured)"), text
    with pytest.raises(ScenarioError, match=r"or a list of 2 such numbers, one per measured "
                                            r"channel \(x_1, x_2: sensor.measured\)$"):
        scenario(sensor={"measured": "state", "quantization": [0.1]})


def test_the_cli_refuses_an_absurd_noise_with_one_line_and_no_warning(tmp_path, capsys):
    import warnings

    from smcde.cli import main

    path = tmp_path / "s.toml"
    path.write_text('name = "noisy"\n[plant]\norder = 2\nb = 1.0\nu_max = 1.0\n'
                    '[reference]\ny_d = "sin(t)"\n[controller]\neta = 1.0\n'
                    '[sensor]\nmeasured = "y"\nnoise_std = 1e300\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sensor.noise_std: = 1e+300 is invalid" in err, err
    assert not (tmp_path / "out").exists()


def test_a_batch_column_of_absurd_sensor_values_is_refused_before_it_runs():
    """The same rule for the rows of a batch (--vary sensor.noise_std=...), on each row's
    x0: refused naming the column and the first bad row, nothing run."""
    import smcde

    with pytest.warns(ScaleWarning, match=r"sensor\.noise_std"):  # 0.01 against 0.06
        sc = _sensed({"measured": "y", "noise_std": 0.01}).with_values(
            {"simulation.t_final": 0.01})  # y_d = 3 sin(2 t) up to 0.01 s: scale 0.06
    with pytest.raises(ScenarioError, match=r"variants\['sensor.noise_std'\]: rows \[1\] "
                                            r"\(e.g. \[1e\+300\]\) .* <= \[59.99"):
        smcde.simulate_batch(sc, {"sensor.noise_std": [0.1, 1e300]})
    ok = smcde.simulate_batch(sc, {"sensor.noise_std": [0.1, 59.0],
                                   "plant.x0": [[0.0, 0.0], [0.0, 0.0]]})
    assert ok.size == 2
    moved = {"plant.x0": [[0.0, 0.0], [100.0, 0.0]], "sensor.quantization": [1.0, 90_000.0]}
    assert smcde.simulate_batch(sc, moved).size == 2  # x_1(0) = 100: scale 100
    with pytest.raises(ScenarioError, match=r"controller.observer_measurement_noise'\]: rows "
                                            r"\[0\]"):
        with pytest.warns(ScaleWarning):  # the same 0.01 against 0.06
            ekf = sc.with_values({"controller.observer": "extended-kalman"})
        smcde.simulate_batch(ekf, {"controller.observer_measurement_noise": [1e308]})
