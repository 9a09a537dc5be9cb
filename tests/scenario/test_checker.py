"""The checker records a problem per bad key and returns None for it."""

from __future__ import annotations

import math

import pytest

from smcde.errors import Finding
from smcde.scenario.checker import Checker, show


@pytest.fixture
def chk():
    return Checker([])


def test_number_ok_and_bad(chk):
    assert chk.number("k", 2) == 2.0
    assert chk.number("k", True) is None and chk.number("k", "2") is None
    assert chk.number("k", 10**400) is None  # overflows float: not finite
    assert [p.key for p in chk.problems] == ["k", "k", "k"]


def test_ruled_uses_the_shared_rule(chk):
    assert chk.ruled("plant.u_max", 0.5) == 0.5
    assert chk.ruled("plant.u_max", -0.5) == -0.5  # any interval u_min < u_max
    assert chk.ruled("controller.eta", -0.5) is None
    assert chk.problems == [Finding("controller.eta", "= -0.5 is invalid: expected a number "
                                    ">= 0")]


def test_integer_and_vector(chk):
    assert chk.integer("n", 3, 1, 12) == 3
    assert chk.integer("n", 3.0, 1, 12) is None and chk.integer("n", 13, 1, 12) is None
    assert chk.vector("x0", [1, 2], 2) == (1.0, 2.0)
    assert chk.vector("x0", [1, math.nan], 2) is None
    assert "one per state, plant.order = 2" in str(chk.vector("x0", [1], 2) or chk.problems[-1])


def test_show_shortens_long_values():
    assert show("x" * 100).endswith("...") and len(show("x" * 100)) == 60
