"""Derived once: lambdified expressions, grids and parsed scenarios kept across calls."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.scenario import compiled
from smcde.scenario.compiled import numpy_function, on_uniform_grid

T = sp.Symbol("t", real=True)


def _counting_lambdify(monkeypatch) -> list:
    calls = []
    real = sp.lambdify

    def counted(*args, **kwargs):
        calls.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(compiled.sp, "lambdify", counted)
    return calls


def test_resolving_a_scenario_again_lambdifies_nothing(monkeypatch):
    sc = smcde.scenario_from_dict({
        "plant": {"order": 2, "b": 2.0, "u_max": 3.0, "f": "-0.7*x2 + 0.1*sin(x1)",
                  "disturbance": "0.2*cos(3*t)"},
        "reference": {"y_d": "sin(1.3*t)"}, "controller": {"eta": 0.5},
        "simulation": {"t_final": 1.0}})
    first = smcde.simulate(sc)
    calls = _counting_lambdify(monkeypatch)
    again = smcde.simulate(sc)
    changed = smcde.simulate(sc.with_values({"plant.b": 2.5}))  # same expressions
    assert calls == []
    np.testing.assert_array_equal(again.x, first.x)  # and the same run, bit for bit
    assert not np.array_equal(changed.x, first.x)
    smcde.simulate(sc.with_values({"reference.y_d": "sin(1.4*t)"}))
    assert calls, "a changed y_d is lambdified (a new key, never a stale value)"


def test_with_values_keeps_the_parsed_expressions_it_does_not_change():
    sc = smcde.load_scenario("third-order")
    other = sc.with_values({"plant.b": 3.0, "controller.eta": 2.0})
    for key in ("plant.f", "plant.disturbance", "reference.y_d", "reference.derivatives"):
        assert other.parsed[key] is sc.parsed[key], key
    changed = sc.with_values({"plant.f": "-3*x3"})
    assert changed.parsed["plant.f"] is not sc.parsed["plant.f"]
    assert changed.parsed["plant.f"].expr == -3 * sp.Symbol("x3", real=True)


def test_a_bad_expression_is_refused_every_time():
    sc = smcde.load_scenario("third-order")
    for _ in range(2):  # an error is raised again, never kept as a value
        with pytest.raises(smcde.ScenarioError, match="plant.f"):
            sc.with_values({"plant.f": "x1 +* 2"})


def test_a_kept_grid_is_the_computed_one_read_only():
    expr = sp.sin(T) * sp.exp(-T / 3)
    fn = numpy_function(expr, (T,))
    direct = fn(np.arange(5000) * 1e-3)
    kept = on_uniform_grid(("test", expr), 5000, 1e-3, fn)
    assert on_uniform_grid(("test", expr), 5000, 1e-3, fn) is kept
    np.testing.assert_array_equal(kept, direct)
    assert not kept.flags.writeable
    other = on_uniform_grid(("test", expr), 5000, 2e-3, fn)  # another grid, another entry
    np.testing.assert_array_equal(other, fn(np.arange(5000) * 2e-3))


def test_the_grid_cache_stays_within_its_budget(monkeypatch):
    monkeypatch.setattr(compiled, "GRID_CACHE_BYTES", 80_000)
    monkeypatch.setattr(compiled, "_GRIDS", type(compiled._GRIDS)())
    monkeypatch.setattr(compiled, "_GRID_BYTES", [0])
    for k in range(10):
        on_uniform_grid(("budget", k), 2000, 1e-3, lambda t: t * 2.0)  # 16 kB each
    assert compiled._GRID_BYTES[0] <= 80_000
    assert sum(v.nbytes for v in compiled._GRIDS.values()) == compiled._GRID_BYTES[0]
    big = on_uniform_grid(("budget", "big"), 10_000, 1e-3, lambda t: t)  # > budget / 4
    assert ("budget", "big") not in {key[0] for key in compiled._GRIDS} and big.size == 10_000
