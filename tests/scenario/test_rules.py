"""The value rules of the scenario keys (smcde.scenario.rules), checked on arrays."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError
from smcde.scenario.rules import (
    RULES,
    default_c,
    follows_u_max,
    hurwitz_rows,
    suggest,
    surface_problem,
)

# key -> (values the rule accepts, values it refuses); rows (B, n) for vector keys.
GOOD_BAD = {
    "plant.b": ([23.0, -5.0, 1e-9], [0.0, -0.0]),
    "controller.b_hat": ([133.0, -1.0], [0.0]),
    "controller.eta": ([0.0, 10.5], [-0.1]),
    "controller.k": ([0.0, 2.0], [-1e-9]),
    "controller.boundary_layer": ([0.05], [0.0, -0.05]),
    "plant.disturbance_bound": ([0.0, 10.0], [-1.0]),
    "controller.m": ([[5.0, 5.0], [0.1, 20.0]], [[5.0, 0.0], [-1.0, 5.0]]),
    "controller.c": ([[10.0, 1.0], [0.5, 1.0]], [[-1.0, 1.0], [10.0, 2.0], [0.0, 1.0]]),
    "controller.k1": ([0.0, 4.7], [-1.0]),
    "controller.k2": ([0.0, 11.0], [-0.5]),
    "controller.antiwindup_gain": ([0.0, 1000.0], [-1e-3]),
    "controller.deadzone": ([0.0, 0.4], [-0.1]),
    "controller.aux_gain": ([5.0, 1e-3], [0.0, -2.0]),
    "controller.aux_threshold": ([0.1, 1e-9], [0.0, -1.0]),
    "controller.observer_epsilon": ([0.02, 1e-6], [0.0, -0.01]),
    "controller.observer_lipschitz": ([100.0, 1e-3], [0.0, -5.0]),
    "controller.observer_process_noise": ([10.0, 1e-9], [0.0, -1.0]),
    "controller.observer_measurement_noise": ([5e-3, 1.0], [0.0, -1e-3]),
    # channel keys: rows (B, m), one verdict per row
    "sensor.noise_std": ([[0.0, 1e-3], [0.5, 0.5]], [[-1e-3, 0.0], [0.1, -0.1]]),
    "sensor.quantization": ([[0.0, 0.0], [2e-3, 1.0]], [[-1.0, 1e-3]]),
}
# Keys whose predicate accepts every (finite) value: finiteness is checked elsewhere.
ANY_VALUE = {
    "plant.disturbance_scale": [-2.0, 0.0, 1.0, 1e6],
    "plant.x0": [[0.5, 0.0], [-1e3, 7.0]],
    "sensor.bias": [[0.5, -0.5], [0.0, 1e3]],
    # any interval u_min < u_max, zero inside or not: the order is a rule across the two
    # keys (rules.limits_problem; tests/engine/test_actuator_interval.py)
    "plant.u_max": [0.43, 1e-6, 0.0, -0.1],
    "plant.u_min": [-0.43, 0.0, 0.2],
}
# Scalar keys the schema checks with the same rule (Checker.ruled or the same text).
SCALAR_IN_SCHEMA = ["plant.b", "controller.b_hat",
                    "controller.eta", "controller.k", "controller.boundary_layer",
                    "plant.disturbance_bound", "controller.k1", "controller.k2",
                    "controller.antiwindup_gain", "controller.deadzone", "controller.aux_gain",
                    "controller.aux_threshold", "controller.observer_epsilon",
                    "controller.observer_lipschitz", "controller.observer_process_noise",
                    "controller.observer_measurement_noise"]


def test_every_rule_has_cases_here():
    assert set(RULES) == set(GOOD_BAD) | set(ANY_VALUE)


@pytest.mark.parametrize("key", sorted(GOOD_BAD), ids=sorted(GOOD_BAD))
def test_rule_accepts_good_and_refuses_bad_values(key):
    ok, expected, batch_expected = RULES[key]
    good, bad = GOOD_BAD[key]
    verdict = ok(np.array(good + bad, dtype=float))
    assert verdict.dtype == bool
    assert verdict.shape == (len(good) + len(bad),)  # one verdict per value (row)
    assert verdict.tolist() == [True] * len(good) + [False] * len(bad)
    assert expected and batch_expected


@pytest.mark.parametrize("key", sorted(ANY_VALUE), ids=sorted(ANY_VALUE))
def test_rule_without_a_range_accepts_every_row(key):
    ok, expected, _ = RULES[key]
    values = np.array(ANY_VALUE[key], dtype=float)
    assert ok(values).tolist() == [True] * len(values)
    assert "finite" in expected


@pytest.mark.parametrize("key", SCALAR_IN_SCHEMA, ids=SCALAR_IN_SCHEMA)
def test_scenario_refuses_what_the_rule_refuses_with_its_text(key):
    bad = GOOD_BAD[key][1][-1]
    section, name = key.split(".")
    data = {"plant": {"order": 2, "b": 4.0, "u_max": 1.0}, "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.5}}
    data[section][name] = bad
    expected = RULES[key][1]
    with pytest.raises(ScenarioError, match=re.escape(f"{key}: = {bad!r} is invalid: "
                                                      f"expected {expected}")):
        smcde.scenario_from_dict(data)


def _hurwitz_by_roots(c: np.ndarray) -> bool:
    """Independent check: every root of c_n s^(n-1) + ... + c_1 has Re < 0 (numpy.roots)."""
    roots = np.roots(c[::-1])
    return bool(np.all(roots.real < 0))


def _margin(c: np.ndarray) -> float:
    roots = np.roots(c[::-1])
    return float(np.min(np.abs(roots.real))) if len(roots) else np.inf


@pytest.mark.parametrize("n", range(1, 7), ids=[f"n={n}" for n in range(1, 7)])
def test_hurwitz_rows_agrees_with_the_roots(n):
    rng = np.random.default_rng(20170 + n)
    # Mixed signs, c_n = 1: a monic Hurwitz polynomial has only positive coefficients,
    # so here hurwitz_rows is exactly the root test.
    c = rng.uniform(-1.0, 10.0, size=(200, n))
    c[:, -1] = 1.0
    c[: len(c) // 2, :-1] = np.abs(c[: len(c) // 2, :-1])  # half positive: both verdicts
    keep = np.array([_margin(row) > 1e-6 for row in c])    # no root on the axis (ties)
    c = c[keep]
    expected = np.array([_hurwitz_by_roots(row) for row in c])
    verdict = hurwitz_rows(c)
    assert verdict.shape == (len(c),)
    np.testing.assert_array_equal(verdict, expected)
    if n > 2:
        assert expected.any() and not expected.all()
    # Row by row gives the same verdicts as the batch.
    assert [bool(hurwitz_rows(row)[0]) for row in c[:20]] == verdict[:20].tolist()


@pytest.mark.parametrize(
    ("c", "expected"),
    [
        ([[1.0]], [True]),                 # n = 1: s = e, no surface polynomial to check
        ([[2.0]], [False]),                # c_n must be 1
        ([[20.0, 2.0]], [False]),          # Hurwitz polynomial but c_n != 1
        ([[100.0, 20.0, 1.0]], [True]),    # (s + 10)^2
        ([[1.0, 0.0, 1.0]], [False]),      # s^2 + 1: roots on the imaginary axis
        ([[25.0, 10.0, 1.0], [-25.0, 10.0, 1.0]], [True, False]),
    ],
    ids=["n1", "n1-cn2", "cn-not-1", "double-pole", "imag-axis", "batch"],
)
def test_hurwitz_rows_cases(c, expected):
    assert hurwitz_rows(c).tolist() == expected


@pytest.mark.parametrize(
    ("c", "match"),
    [
        ((1.0, 2.0), r"= \[1.0, 2.0\] is invalid: the last coefficient c_n must be 1"),
        ((2.0,), r"= \[2.0\] is invalid: the last coefficient c_n must be 1"),
        ((-1.0, 1.0), r"= \[-1.0, 1.0\] is not Hurwitz: roots 1; every root of "
                      r"c_n s\^\(n-1\) \+ \.\.\. \+ c_1 must have a negative real part"),
        ((1.0, -2.0, 1.0), r"is not Hurwitz: roots 1, 1; every root"),
        ((10.0, 1.0, 1.0, 1.0), r"is not Hurwitz: roots -2.365, 0.6825\+1.94j, 0.6825-1.94j;"),
    ],
    ids=["cn-is-2", "n1-cn-is-2", "root-at-1", "double-root-at-1", "complex-pair"],
)
def test_surface_problem_messages(c, match):
    # Expected roots from numpy.roots of c_n s^(n-1) + ... + c_1, shown to 4 digits:
    # s - 1 -> 1; s^2 - 2 s + 1 -> 1, 1; s^3 + s^2 + s + 10 -> -2.365, 0.6825 +- 1.94j.
    message = surface_problem(c)
    assert message is not None
    assert re.search(match, message), message


def test_surface_problem_lists_every_root():
    c = (6.0, -11.0, 6.0, 1.0)
    message = surface_problem(c)
    shown = re.search(r"roots (.*?);", message).group(1).split(", ")
    roots = np.roots(c[::-1])  # s^3 + 6 s^2 - 11 s + 6, numpy.roots
    assert len(shown) == len(roots) == 3
    by_place = lambda z: (round(z.real, 3), round(z.imag, 3))  # noqa: E731
    # Shown to 4 significant digits, so rtol = 1e-3.
    np.testing.assert_allclose(sorted((complex(v) for v in shown), key=by_place),
                               sorted(roots, key=by_place), rtol=1e-3)


@pytest.mark.parametrize("c", [(1.0,), (10.0, 1.0), (100.0, 20.0, 1.0), default_c(6)],
                         ids=["n1", "n2", "n3", "n6-default"])
def test_surface_problem_accepts_hurwitz_surfaces(c):
    assert surface_problem(c) is None


@pytest.mark.parametrize(
    ("u_min", "u_max", "expected"),
    [(-0.5, 0.5, True), (-0.3, 0.5, False), (-0.5, 0.3, False), (-0.43, 0.43, True)],
    ids=["symmetric", "asymmetric-low", "asymmetric-high", "paper-limit"],
)
def test_follows_u_max(u_min, u_max, expected):
    assert follows_u_max(u_min, u_max) is expected


@pytest.mark.parametrize(
    ("word", "choices", "expected"),
    [
        ("uMax", ["u_max", "u_min"], "; did you mean 'u_max'?"),
        ("controler", ["plant", "controller"], "; did you mean 'controller'?"),
        ("zzz", ["u_max", "u_min"], ""),
        ("b", [], ""),
    ],
    ids=["camel", "typo", "nothing-close", "no-choices"],
)
def test_suggest(word, choices, expected):
    assert suggest(word, choices) == expected


def test_suggest_takes_any_iterable():
    assert suggest("sgn", (s for s in ("sign", "sat", "tanh"))) == "; did you mean 'sign'?"


@pytest.mark.parametrize("n", range(1, 8), ids=[f"n={n}" for n in range(1, 8)])
def test_default_c_is_binomial_expansion_of_s_plus_10(n):
    # (s + 10)^(n-1) = sum_k C(n-1, k) 10^(n-1-k) s^k: c_{k+1} = C(n-1, k) 10^(n-1-k).
    expected = [math.comb(n - 1, k) * 10.0 ** (n - 1 - k) for k in range(n)]
    c = default_c(n)
    assert isinstance(c, tuple) and len(c) == n and c[-1] == 1.0
    np.testing.assert_allclose(c, expected, rtol=1e-12, atol=0)
    assert hurwitz_rows([c])[0]


def test_default_c_other_pole():
    # (s + 2)^3 = s^3 + 6 s^2 + 12 s + 8 (binomial expansion).
    np.testing.assert_allclose(default_c(4, pole=2.0), (8.0, 12.0, 6.0, 1.0), rtol=1e-12, atol=0)


@pytest.mark.parametrize("data", [
    {"plant": {"order": 1, "b": 1, "u_max": 1, "uMax": 2}},
    {"plant": {"order": 1, "b": 1, "u_max": 1}, "tune": {"bounds": {"etta": [1, 2]}}},
    {"plant": {"order": 1, "b": 1, "u_max": 1, "zzz": 2}},
], ids=["suggested", "tunable", "no-suggestion"])
def test_hints_are_punctuated_once(data):
    data = {"reference": {"y_d": "0"}, "controller": {"eta": 1.0}, **data}
    with pytest.raises(ScenarioError) as info:
        smcde.scenario_from_dict(data)
    text = str(info.value)
    assert "?;" not in text and "?." not in text and ".." not in text
