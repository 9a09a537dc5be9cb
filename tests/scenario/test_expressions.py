"""Safe expression parsing: the grammar, the refusals, and agreement with SymPy."""

from __future__ import annotations

import math
import time

import pytest
import sympy as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import smcde
from smcde.errors import ExpressionError, ScenarioError
from smcde.scenario.expressions import MAX_DEPTH, MAX_LENGTH, T, parse_expression, state_symbols

X1, X2, X3 = state_symbols(3)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("0", sp.Integer(0)),
        ("10*sin(t)", 10 * sp.sin(T)),
        ("-9.81*sin(x1)", -9.81 * sp.sin(X1)),
        ("-a*x_2 + x1**2", -sp.Symbol("a", real=True) * X2 + X1**2),
        ("exp(-t/2)*cos(pi*t)", sp.exp(-T / 2) * sp.cos(sp.pi * T)),
        ("+x3 - -x2", X3 + X2),
        ("abs(x1) + sqrt(t + 1) + tanh(x2) + log(e)", sp.Abs(X1) + sp.sqrt(T + 1)
         + sp.tanh(X2) + 1),
        ("2**3", sp.Float(8.0)),
    ],
    ids=["zero", "disturbance", "pendulum", "params-and-x_i", "damped", "unary",
         "functions", "constant-power"],
)
def test_valid_expressions_build_the_expected_sympy(text, expected):
    got = parse_expression(text, key="plant.f", order=3, parameters=["a"]).expr
    assert sp.simplify(got - expected) == 0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("__import__('os')", "unknown function '__import__'"),
        ("__import__", "dunder name"),
        ("t.real", "attribute access"),
        ("().__class__", "attribute access"),
        ("x1[0]", "subscripts"),
        ("lambda: 1", "lambdas"),
        ("[i for i in t]", "comprehensions"),
        ("'abc'", "strings are not allowed"),
        ("foo(t)", "unknown function 'foo'"),
        ("sin(t, 1)", r"sin\(\) takes 1"),
        ("sin(x=t)", "keyword arguments"),
        ("2^3", r"use '\*\*'"),
        ("t < 1", "comparisons"),
        ("y", "unknown name 'y'"),
        ("x4", "state 'x4' does not exist for order 3"),
        ("1 +", "syntax error"),
        ("", "empty expression"),
        ("9**9**9", "constant sub-expression cannot be evaluated"),
        ("exp(exp(1e9))", "constant sub-expression cannot be evaluated"),
        ("1" + "0" * 400, "number is not finite"),
        ("min(t, 1/0)", "ZeroDivisionError"),
        ("sqrt(-1)*t", "cannot be evaluated"),
        ("log(0)", "cannot be evaluated"),
        ("1/(t - t)", "cannot be evaluated"),
        ("True", "True are not allowed"),
        ("1j", "not allowed; only real numbers"),
    ],
    ids=lambda v: v if len(v) < 20 else v[:20],
)
def test_refused_expressions_name_the_key_and_reason(text, match):
    with pytest.raises(ExpressionError, match=match) as info:
        parse_expression(text, key="plant.f", order=3)
    assert str(info.value).startswith("plant.f")
    assert isinstance(info.value, ScenarioError)


def test_position_points_at_the_offending_part():
    with pytest.raises(ExpressionError) as info:
        parse_expression("sin(t) + os.system(1)", key="plant.disturbance", allow_state=False)
    assert info.value.position == 9
    assert "at position 9" in str(info.value)


@pytest.mark.parametrize(("text", "order"), [("abs(t - 0.5)", 2), ("max(t, 1)", 2),
                                             ("sign(t - 1)", 1)],
                         ids=["abs", "max", "sign"])
def test_reference_must_be_n_times_differentiable(text, order):
    from smcde.scenario.expressions import derivatives
    expr = parse_expression(text, key="reference.y_d", allow_state=False).expr
    with pytest.raises(ExpressionError, match="Dirac delta"):
        derivatives(expr, order, key="reference.y_d", text=text)


def test_state_is_refused_where_only_time_is_allowed():
    with pytest.raises(ExpressionError, match="state 'x1' is not allowed here"):
        parse_expression("x1 + t", key="reference.y_d", order=2, allow_state=False)


def test_non_string_is_refused():
    with pytest.raises(ExpressionError, match="expected a string, got int"):
        parse_expression(3, key="plant.f")


def test_length_and_depth_limits():
    with pytest.raises(ExpressionError, match=f"longer than {MAX_LENGTH}"):
        parse_expression("t+" * MAX_LENGTH + "t", key="plant.f")
    deep = "sin(" * (MAX_DEPTH + 5) + "t" + ")" * (MAX_DEPTH + 5)
    with pytest.raises(ExpressionError, match="nested deeper|cannot parse|syntax error"):
        parse_expression(deep, key="plant.f")


def test_flat_sums_and_products_are_one_level_but_nesting_is_not():
    # a 60-harmonic y_d and a 61-term polynomial are flat runs of +; compared with the
    # same sums built in SymPy term by term (issue 20)
    harmonics = " + ".join(f"{1 / k:.6g}*sin({k}*t)" for k in range(1, 61))
    expected = sum(sp.Float(float(f"{1 / k:.6g}")) * sp.sin(k * T) for k in range(1, 61))
    assert sp.simplify(parse_expression(harmonics, key="reference.y_d").expr - expected) == 0
    poly = " - ".join(f"{k + 1}*t**{k}" for k in range(61))
    expected = 2 * sp.Integer(1) - sum((k + 1) * T**k for k in range(61))
    assert sp.expand(parse_expression(poly, key="reference.y_d").expr - expected) == 0
    product = "*".join(["t"] * 40) + "/" + "/".join(["2"] * 40)
    assert parse_expression(product, key="k").expr == T**40 / 2**40
    assert parse_expression("1 - 2 + 3*t/4*5 - t", key="k").expr - (11 * T / 4 - 1) == 0
    alternating = "(" * (MAX_DEPTH + 1) + "t" + "".join(")*t+1" for _ in range(MAX_DEPTH + 1))
    with pytest.raises(ExpressionError, match=f"nested deeper than {MAX_DEPTH}"):
        parse_expression(alternating, key="plant.f")  # Horner form: real nesting
    with pytest.raises(ExpressionError, match=f"nested deeper than {MAX_DEPTH}"):
        parse_expression("-" * (MAX_DEPTH + 5) + "t", key="plant.f")


def test_constant_power_bomb_is_refused_quickly():
    # SymPy would try to evaluate 9**(9**9) exactly; the parser must refuse it at once.
    start = time.perf_counter()
    with pytest.raises(ExpressionError):
        parse_expression("9**9**9**9", key="plant.f")
    assert time.perf_counter() - start < 5  # a hang, not a timing claim


@pytest.mark.parametrize(
    "payload",
    [
        "open('{path}', 'w')",
        "__import__('pathlib').Path('{path}').touch()",
        "[c for c in ().__class__.__base__.__subclasses__()]",
        "exec(\"open('{path}','w')\")",
        "eval(\"open('{path}','w')\")",
        "sin(open('{path}','w'))",
    ],
    ids=["open", "pathlib", "subclasses", "exec", "eval", "nested"],
)
def test_hostile_payloads_run_nothing(tmp_path, payload):
    target = tmp_path / "pwned"
    with pytest.raises(ExpressionError):
        parse_expression(payload.format(path=target), key="plant.f", order=2)
    assert not target.exists()


# --- property-based: random valid expressions evaluate like SymPy -------------------

_LEAVES = st.sampled_from(["t", "x1", "x2", "1.5", "2", "pi"])
_UNARY = st.sampled_from(["sin", "cos", "tanh", "exp", "abs"])


def _expr_strategy():
    def extend(children):
        binary = st.tuples(children, st.sampled_from(["+", "-", "*"]), children).map(
            lambda p: f"({p[0]} {p[1]} {p[2]})")
        call = st.tuples(_UNARY, children).map(lambda p: f"{p[0]}({p[1]})")
        neg = children.map(lambda c: f"-({c})")
        return binary | call | neg
    return st.recursive(_LEAVES, extend, max_leaves=8)


@settings(max_examples=150, deadline=None)
@given(_expr_strategy(), st.floats(-2, 2), st.floats(-2, 2), st.floats(0, 3))
def test_random_valid_expressions_match_sympy(text, x1, x2, t):
    parsed = parse_expression(text, key="plant.f", order=2)
    fn = sp.lambdify((*state_symbols(2), T), parsed.expr, modules="math")
    expected = sp.sympify(text.replace("pi", "3.141592653589793"), locals={"abs": sp.Abs}
                          ).subs({"x1": x1, "x2": x2, "t": t})
    try:
        got = fn(x1, x2, t)
    except OverflowError:  # exp(exp(exp(...))) leaves float range: not a parser question
        assume(False)
    assert math.isclose(got, float(expected), rel_tol=1e-9, abs_tol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_random_text_raises_only_the_documented_error(text):
    try:
        parse_expression(text, key="plant.f", order=2)
    except ExpressionError:
        pass


@pytest.mark.parametrize(("text", "position"), [("t^2", 1), ("sin(t) + t^2", 10),
                                                ("(t)^2", 3)])
def test_a_caret_is_reported_where_it_is(text, position):
    with pytest.raises(smcde.ScenarioError, match=rf"use '\*\*' at position {position} "):
        smcde.scenario_from_dict({"plant": {"order": 1, "b": 1, "u_max": 1},
                                  "reference": {"y_d": text}, "controller": {"eta": 1}})


def test_an_invalid_order_is_reported_once_not_as_wrong_lengths():
    with pytest.raises(smcde.ScenarioError) as info:
        smcde.scenario_from_dict({"plant": {"order": "2", "b": 1, "u_max": 1, "x0": [0, 0]},
                                  "reference": {"y_d": "sin(t)"},
                                  "controller": {"eta": 1, "c": [5, 1], "m": [1, 2]}})
    text = str(info.value)
    assert "plant.order" in text and "controller.c" not in text and "plant.x0" not in text
