"""The actuator of [actuator] in the loop, against a plant integrated here from its rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.scenario.expressions import T, state_symbols

from ..conftest import short


def _replay(result):
    """The plant driven by the logged u through the actuator of the docstring of
    smcde.engine.actuator: a held over each RK4 step, then the lag and the slew bound."""
    problem = result.problem
    act, n = problem.scenario.actuator, problem.order
    f = sp.lambdify((*state_symbols(n), T), problem.plant.f_true, modules="math")
    d = sp.lambdify(T, problem.plant.disturbance, modules="math")
    ts, steps, b = problem.sample_time, problem.substeps, problem.plant.b
    h = ts / steps
    alpha = 1 - math.exp(-h / act.time_constant) if act.time_constant > 0 else 1.0
    x, a, xs = np.array(problem.plant.x0, dtype=float), 0.0, []

    def dead_zone(value):
        return 0.0 if abs(value) <= act.dead_zone else value - math.copysign(act.dead_zone,
                                                                             value)

    def rhs(z, t, applied):
        dz = np.empty(n)
        dz[:-1] = z[1:]
        dz[-1] = f(*z, t) + b * applied + d(t)
        return dz

    for k, u in enumerate(result.u):
        xs.append(x.copy())
        for j in range(steps):
            t = k * ts + j * h
            applied = dead_zone(a)
            k1 = rhs(x, t, applied)
            k2 = rhs(x + h / 2 * k1, t + h / 2, applied)
            k3 = rhs(x + h / 2 * k2, t + h / 2, applied)
            k4 = rhs(x + h * k3, t + h, applied)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            change = alpha * (u - a)
            a += max(-act.rate_limit * h, min(act.rate_limit * h, change))
    return np.array(xs)


@pytest.mark.parametrize("actuator", [{"time_constant": 0.02}, {"rate_limit": 4.0},
                                      {"dead_zone": 0.02},
                                      {"time_constant": 0.01, "rate_limit": 6.0,
                                       "dead_zone": 0.01}],
                         ids=["lag", "slew", "dead-zone", "all-three"])
def test_the_plant_gets_the_actuators_output(actuator):
    sc = short("liu-motor", 1.0, controller__switching="tanh", simulation__substeps=3,
               **{f"actuator__{k}": v for k, v in actuator.items()})
    r = smcde.simulate(sc)
    np.testing.assert_allclose(r.x, _replay(r), rtol=1e-9, atol=1e-11)
    assert not np.allclose(r.x, smcde.simulate(short("liu-motor", 1.0, controller__switching=
                                                     "tanh", simulation__substeps=3)).x)


def test_an_ideal_actuator_is_no_actuator_bit_for_bit():
    plain = short("liu-motor", 1.0)
    ideal = plain.with_values({"actuator.time_constant": 0.0, "actuator.dead_zone": 0.0})
    assert ideal.actuator.present and ideal.actuator.ideal
    a, b = smcde.simulate(plain), smcde.simulate(ideal)
    for key in ("x", "u", "v", "lambda_"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_a_slow_lag_needs_more_input_to_track():
    fast = smcde.compute_metrics(smcde.simulate(short("liu-motor", 4.0)))
    slow = smcde.compute_metrics(smcde.simulate(short("liu-motor", 4.0,
                                                      actuator__time_constant=0.05)))
    assert slow.max_abs_tracking_error_second_half > fast.max_abs_tracking_error_second_half


@pytest.mark.parametrize(("key", "value", "message"), [
    ("actuator.time_constant", -1.0, "a time constant >= 0"),
    ("actuator.rate_limit", 0.0, "a slew bound > 0"),
    ("actuator.dead_zone", "wide", "a dead-zone half width >= 0"),
    ("actuator.lag", 1.0, "unknown key")])
def test_bad_actuator_keys_are_refused_naming_them(key, value, message):
    with pytest.raises(smcde.ScenarioError, match=rf"{key}.*{message}"):
        short("liu-motor", 1.0).with_values({key: value})
