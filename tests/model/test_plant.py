"""The plant of Eq. 1 (smcde.model.plant): authority, parameter substitution, d on a grid."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.model.plant import Plant, authority, substitute

T = sp.Symbol("t", real=True)
X1, X2 = sp.symbols("x1 x2", real=True)
A, Z = sp.symbols("a z", real=True)


def _plant(**values):
    plant = {"order": 2, "f": "-a*x2 + z*sin(x1)", "b": -4.0, "u_max": 1.0, "u_min": -0.3,
             "params": {"z": 0.5, "a": 2.0}, "disturbance": "a*cos(t) + 0.1*t",
             "x0": [0.2, -0.1]}
    plant.update(values)
    return Plant.from_scenario(smcde.scenario_from_dict(
        {"plant": plant, "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5}}))


def _by_hand(b, u_min, u_max):
    """|b| min(u_max, -u_min), one value at a time in plain Python."""
    return abs(b) * min(u_max, -u_min)


@pytest.mark.parametrize(
    ("b", "u_min", "u_max"),
    [
        ([23.0], [-0.43], [0.43]),                          # Section 4 motor: 9.89
        ([23.0, -5.0, 133.0], [-0.43, -1.0, -0.3], [0.43, 0.5, 0.3]),
        ([2.0, 2.0], [-0.1, -3.0], [1.0, 1.0]),             # u_min binds, then u_max binds
        ([-7.5], [-2.0], [0.25]),                           # negative b, asymmetric
    ],
    ids=["paper", "mixed", "asymmetric-both-sides", "negative-b"],
)
def test_authority_vectorised_equals_the_rule_by_hand(b, u_min, u_max):
    expected = [_by_hand(*row) for row in zip(b, u_min, u_max)]
    got = authority(np.array(b), np.array(u_min), np.array(u_max))
    assert got.shape == (len(b),)
    np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0)


def test_authority_broadcasts_and_takes_scalars():
    b = np.array([[1.0], [2.0]])
    got = authority(b, np.array([-1.0, -2.0, -3.0]), 1.5)
    expected = [[_by_hand(bi, lo, 1.5) for lo in (-1.0, -2.0, -3.0)] for bi in (1.0, 2.0)]
    np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0)
    np.testing.assert_allclose(authority(23.0, -0.43, 0.43), 9.89, rtol=1e-12)  # 23 * 0.43


def test_plant_authority_uses_the_tighter_limit():
    plant = _plant()  # b = -4, u in [-0.3, 1.0]: 4 * 0.3
    assert plant.authority == pytest.approx(_by_hand(-4.0, -0.3, 1.0), rel=1e-15)
    assert isinstance(plant.authority, float)


def test_plant_from_scenario_fields():
    plant = _plant()
    assert plant.order == 2
    assert plant.parameters == ("a", "z")  # sorted, whatever the file order
    assert plant.values == {"a": 2.0, "z": 0.5}
    assert (plant.b, plant.u_min, plant.u_max) == (-4.0, -0.3, 1.0)
    assert plant.disturbance_bound is None
    np.testing.assert_array_equal(plant.x0, [0.2, -0.1])
    assert plant.x0.dtype == np.float64
    # d has the true parameters substituted: an expression of t only.
    assert plant.disturbance.free_symbols == {T}
    assert sp.simplify(plant.disturbance - (2 * sp.cos(T) + sp.Rational(1, 10) * T)) == 0


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ({}, -A * X2 + Z * sp.sin(X1)),
        ({"a": 1.0}, -X2 + Z * sp.sin(X1)),
        ({"a": 3.0, "z": 0.0}, -3 * X2),
    ],
    ids=["none", "one", "both"],
)
def test_f_at_substitutes_the_given_values_only(values, expected):
    f = _plant().f_at(values)
    assert sp.simplify(f - expected) == 0
    assert {s.name for s in f.free_symbols} == {s.name for s in expected.free_symbols}


def test_f_true_has_the_true_values():
    plant = _plant()
    assert sp.simplify(plant.f_true - (-2 * X2 + sp.Rational(1, 2) * sp.sin(X1))) == 0
    assert plant.f_true.free_symbols == {X1, X2}
    # f itself keeps the parameters as symbols (the controller substitutes its own).
    assert {s.name for s in plant.f.free_symbols} == {"a", "z", "x1", "x2"}


def test_substitute_without_values_returns_the_same_expression():
    expr = -A * X2
    assert substitute(expr, {}) is expr
    assert substitute(expr, {"a": 2.0}) == -2.0 * X2


def test_disturbance_on_grid_matches_an_own_evaluation():
    plant = _plant()
    t = np.linspace(0.0, 3.0, 31)
    d = plant.disturbance_on_grid(t)
    assert d.shape == (31,) and d.dtype == np.float64
    np.testing.assert_allclose(d, 2.0 * np.cos(t) + 0.1 * t, rtol=0, atol=1e-14)


@pytest.mark.parametrize(("text", "value"), [("0", 0.0), ("2.5", 2.5), ("a", 2.0)],
                         ids=["zero", "constant", "parameter"])
def test_constant_disturbance_on_grid_has_the_grid_shape(text, value):
    d = _plant(disturbance=text).disturbance_on_grid(np.linspace(0.0, 1.0, 7))
    assert d.shape == (7,)
    np.testing.assert_array_equal(d, np.full(7, value))
