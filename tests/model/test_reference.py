"""The reference y_d and its derivatives (smcde.model.reference, Assumption 2.1)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.errors import ExpressionError
from smcde.model.reference import Reference

T = sp.Symbol("t", real=True)


def _analytic(t):
    """y_d = sin(2t) + t^3 and its derivatives, by hand."""
    return [np.sin(2 * t) + t**3,
            2 * np.cos(2 * t) + 3 * t**2,
            -4 * np.sin(2 * t) + 6 * t,
            -8 * np.cos(2 * t) + 6,
            16 * np.sin(2 * t),
            32 * np.cos(2 * t)]


def _scenario(order):
    return smcde.scenario_from_dict({
        "plant": {"order": order, "b": 1.0, "u_max": 1.0},
        "reference": {"y_d": "sin(2*t) + t**3"}, "controller": {"eta": 0.5}})


@pytest.mark.parametrize("order", [1, 2, 3, 5], ids=["n1", "n2", "n3", "n5"])
def test_derivatives_equal_the_analytic_ones(order):
    reference = Reference.from_scenario(_scenario(order))
    assert reference.order == order
    assert len(reference.derivatives) == order + 1
    t = np.linspace(-1.0, 2.0, 61)
    values = reference.evaluate(t)
    assert values.shape == (61, order + 1)
    expected = np.column_stack(_analytic(t)[: order + 1])
    np.testing.assert_allclose(values, expected, rtol=1e-13, atol=1e-12)


def test_symbolic_derivatives_are_exact():
    derivs = Reference.from_scenario(_scenario(3)).derivatives
    expected = (sp.sin(2 * T) + T**3, 2 * sp.cos(2 * T) + 3 * T**2,
                -4 * sp.sin(2 * T) + 6 * T, -8 * sp.cos(2 * T) + 6)
    for got, want in zip(derivs, expected, strict=True):
        assert sp.simplify(got - want) == 0


def test_from_expression_equals_from_scenario():
    a = Reference.from_expression(sp.sin(2 * T) + T**3, 3)
    b = Reference.from_scenario(_scenario(3))
    assert a.derivatives == b.derivatives


@pytest.mark.parametrize("count", [1, 4], ids=["one-sample", "four-samples"])
def test_constant_reference_evaluates_to_shape_n_plus_1(count):
    values = Reference.from_expression(sp.Integer(3), 2).evaluate(np.linspace(0.0, 1.0, count))
    assert values.shape == (count, 3)
    np.testing.assert_array_equal(values, np.tile([3.0, 0.0, 0.0], (count, 1)))


def test_not_differentiable_reference_is_refused():
    with pytest.raises(ExpressionError, match=r"reference.y_d: y_d must be 2 times "
                       r"differentiable \(Assumption 2.1\); its derivative of order 2 has "
                       r"a Dirac delta"):
        Reference.from_expression(sp.Abs(T), 2)
