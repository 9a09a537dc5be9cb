"""Any actuator interval u_min < u_max, zero inside or not (issue 28 point 2).

A thrust, a heater or a pump pushes one way only: u in [0.2, 3] against a constant
pull (-2 in f), or u in [-3, -0.2] against a constant push. Every law and compensation
runs on both, checked against the loop of the update rules written in this file (the
controller of tests/reference_controller.py, the plant by RK4 here), and the
feasibility report's required range against one computed here from Eq. 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.errors import ScenarioError
from smcde.estimation.identification import excitation_range
from smcde.export.stepping import DiscreteController
from smcde.model.plant import authority

from ..reference_controller import ReferenceController
from ..reference_observers import rk4

#: (u_min, u_max, constant term of f): the actuator must hold about -offset / b
SIDES = {"thrust": (0.2, 3.0, -2.0), "reverse": (-3.0, -0.2, 2.0)}
LAWS = [("smc", "none"), ("smc", "paper"), ("smc", "deadzone"), ("smc", "chen-ge-ren"),
        ("super-twisting", "none"), ("super-twisting", "paper"),
        ("super-twisting", "back-calculation"), ("super-twisting", "clamping"),
        ("super-twisting", "chen-ge-ren")]
CASES = [(side, law, comp) for side in SIDES for law, comp in LAWS]


def _scenario(side, law="smc", compensation="paper", **controller):
    lo, hi, offset = SIDES[side]
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": f"-0.5*x2 + {offset}", "b": 2.0, "u_min": lo,
                  "u_max": hi, "disturbance": "0.3*sin(2*t)", "x0": [1.0, 0.0]},
        "reference": {"y_d": "0.2*sin(t)"},
        "controller": {"c": [4.0, 1.0], "eta": 1.0, "k": 2.0, "m": [3.0, 3.0],
                       "b_hat": 1.8, "params": {}, "law": law,
                       "compensation": compensation, **controller},
        "simulation": {"t_final": 3.0, "sample_time": 0.002, "substeps": 2}})


def _reference_loop(problem, offset):
    """Eq. 1 by RK4 under the held u of the reference controller (plain Python)."""
    p = problem.scenario.plant
    ts, steps, b = problem.sample_time, problem.substeps, p.b
    ctrl = ReferenceController(problem)
    x, h = np.array(p.x0, dtype=float), problem.sample_time / problem.substeps
    ys, us = [], []

    def rhs(z, t, u):
        return np.array([z[1], -0.5 * z[1] + offset + b * u + 0.3 * math.sin(2 * t)])

    for k in range(len(problem.yd)):
        t = k * ts
        u = ctrl.step(k, x)["u"]
        ys.append(x[0])
        us.append(u)
        x = rk4(lambda z, tj, u=u: rhs(z, tj, u), x, t, h, steps)
    return np.array(ys), np.array(us)


@pytest.mark.parametrize(("side", "law", "comp"), CASES, ids=["-".join(c) for c in CASES])
def test_every_law_and_compensation_runs_a_one_sided_actuator(side, law, comp):
    lo, hi, offset = SIDES[side]
    r = smcde.simulate(_scenario(side, law, comp))
    assert np.all(r.u >= lo) and np.all(r.u <= hi)
    assert np.any((r.v < lo) | (r.v > hi))  # the transient saturates: the limits matter
    y_ref, u_ref = _reference_loop(r.problem, offset)
    sigma = r.s - r.xi  # sign() chatters: exact up to the first near-zero sigma
    first = int(np.argmax(np.abs(sigma) < 1e-3)) or len(sigma)
    np.testing.assert_allclose(r.y[:first], y_ref[:first], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.u[:first], u_ref[:first], rtol=1e-9, atol=1e-12)
    rms, rms_ref = (float(np.sqrt(np.mean((y - r.y_d) ** 2))) for y in (r.y, y_ref))
    assert rms == pytest.approx(rms_ref, rel=0.05, abs=1e-4)
    last = 3 * len(r.t) // 4  # and it tracks: the last quarter within 15 % of y_d's 0.2
    assert np.max(np.abs(r.y[last:] - r.y_d[last:])) < 0.03


@pytest.mark.parametrize("side", list(SIDES))
def test_the_stepping_controller_replays_a_one_sided_run(side):
    r = smcde.simulate(_scenario(side, "super-twisting", "back-calculation"))
    ctrl = DiscreteController(r.problem)
    u = np.array([ctrl.step(float(t), x) for t, x in zip(r.t, r.x)])
    np.testing.assert_array_equal(u, r.u)


@pytest.mark.parametrize("side", list(SIDES))
def test_feasibility_needs_the_required_input_inside_a_one_sided_interval(side):
    lo, hi, offset = SIDES[side]
    sc = _scenario(side, **{"compensation": "paper"})
    rep = smcde.feasibility(sc.with_values({"plant.disturbance_bound": 0.3}))
    # u_req = (y_d'' - f(y_d) -+ D) / b along the reference, from Eq. 1 here
    t = np.linspace(0.0, 3.0, 1501)
    yd1, yd2 = 0.2 * np.cos(t), -0.2 * np.sin(t)  # f depends on x2 only
    need = np.stack([(yd2 - (-0.5 * yd1 + offset) + s * 0.3) / 2.0 for s in (-1, 1)])
    assert rep.required_u_min == pytest.approx(need.min(), abs=2e-3)
    assert rep.required_u_max == pytest.approx(need.max(), abs=2e-3)
    assert lo < need.min() and need.max() < hi
    assert rep.required_exceeds_limit_fraction == 0.0
    assert rep.authority == 0.0  # it cannot push both ways from u = 0
    assert "do not hold u = 0" in rep.verdict
    # the same interval shifted so that the need leaves it: infeasible, named side
    shifted = sc.with_values({"plant.u_min": lo + 0.55 * (hi - lo) if side == "thrust" else lo,
                              "plant.u_max": hi if side == "thrust" else hi - 0.55 * (hi - lo),
                              "plant.disturbance_bound": 0.3})
    assert smcde.feasibility(shifted).required_exceeds_limit_fraction > 0


def test_a_batch_may_move_one_sided_limits_and_refuses_rows_that_cross():
    problem = smcde.resolve(_scenario("thrust"))
    batch = smcde.simulate_batch(problem, {"plant.u_max": [2.0, 3.0, 4.0]})
    assert not np.any(batch.metrics["diverged"])
    assert np.all(batch.metrics["saturated_fraction"] > 0)
    with pytest.raises(ScenarioError, match=r"variants\['plant.u_max'\]: plant.u_min >= "
                                            r"plant.u_max at rows \[1\] \(row 1: "
                                            r"u_min = 0.2, u_max = 0.1\)"):
        smcde.simulate_batch(problem, {"plant.u_max": [2.0, 0.1]})


def test_a_montecarlo_runs_on_a_one_sided_actuator():
    from smcde.studies.montecarlo import montecarlo
    from smcde.studies.sampling import parse_vary
    problem = smcde.resolve(_scenario("thrust"))
    mc = montecarlo(problem, [parse_vary("plant.b=uniform(1.8,2.2)")], 8, rng=3)
    assert not np.any(mc.batch.metrics["diverged"])
    assert np.all(mc.batch.metrics["saturated_fraction"] > 0)


@pytest.mark.parametrize(("limits", "match"), [
    ((0.5, 0.2), r"plant.u_min: = 0.5 is not below plant.u_max = 0.2: expected u_min < u_max"),
    ((0.3, 0.3), r"plant.u_min: = 0.3 is not below plant.u_max = 0.3"),
    ((None, -0.5), r"plant.u_max: = -0.5 needs plant.u_min"),
], ids=["crossed", "empty", "symmetric-needs-positive"])
def test_an_empty_interval_is_a_one_line_error(limits, match):
    lo, hi = limits
    plant = {"order": 1, "b": 1.0, "u_max": hi, **({} if lo is None else {"u_min": lo})}
    with pytest.raises(ScenarioError, match=match):
        smcde.scenario_from_dict({"plant": plant, "reference": {"y_d": "sin(t)"}})


@pytest.mark.parametrize(("lo", "hi"), [(0.0, 0.6), (-1.0, -0.1), (0.2, 3.0), (-0.43, 0.43)])
def test_any_interval_loads_as_written(lo, hi):
    sc = smcde.scenario_from_dict({"plant": {"order": 1, "b": 1.0, "u_min": lo, "u_max": hi},
                                   "reference": {"y_d": "0"}, "controller": {"eta": 1.0}})
    assert (sc.plant.u_min, sc.plant.u_max) == (lo, hi)


def test_authority_is_about_u_zero():
    assert float(authority(2.0, -0.3, 0.7)) == pytest.approx(0.6)
    assert float(authority(2.0, 0.0, 0.7)) == 0.0
    assert float(authority(2.0, -0.7, -0.1)) == 0.0


@pytest.mark.parametrize(("lo", "hi", "centre", "half"), [
    (-0.43, 0.43, 0.0, 0.43), (-0.3, 0.7, 0.0, 0.3), (0.0, 0.6, 0.3, 0.3),
    (-1.0, -0.2, -0.6, 0.4)])
def test_the_identification_experiment_swings_inside_the_limits(lo, hi, centre, half):
    assert excitation_range(lo, hi) == pytest.approx((centre, half))
    from smcde.estimation.identification import run_experiment
    sc = smcde.scenario_from_dict({
        "plant": {"order": 1, "f": "-x1", "b": 2.0, "u_min": lo, "u_max": hi},
        "reference": {"y_d": "0"}, "controller": {"eta": 1.0},
        "estimation": {"samples": 400, "amplitude": 0.8}})
    data = run_experiment(sc)
    u = np.asarray(data.u)
    assert np.all(u >= lo) and np.all(u <= hi)
    assert np.max(u) == pytest.approx(centre + 0.8 * half, rel=1e-9)
    assert np.min(u) >= centre - 0.8 * half - 1e-12


@pytest.mark.parametrize(("side", "law", "comp"), [("thrust", "smc", "paper"),
                                                   ("reverse", "super-twisting", "clamping")],
                         ids=["thrust-smc-paper", "reverse-st-clamping"])
def test_the_c_controller_replays_a_one_sided_run_bit_for_bit(tmp_path, side, law, comp):
    from smcde.export.c_code import SOURCE_NAME, export_c

    from ..export.test_c_code import CC, FLAGS, CController, _compile
    if CC is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    r = smcde.simulate(_scenario(side, law, comp))
    export_c(r.problem, tmp_path / "c", prefix="one")
    lib = tmp_path / "libone.so"
    _compile([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), str(tmp_path / "c" / SOURCE_NAME),
              "-lm"])
    import ctypes
    ctrl = CController(ctypes.CDLL(str(lib)), "one", 2)
    u = np.array([ctrl.step(t, x) for t, x in zip(r.t, r.x)])
    np.testing.assert_array_equal(u, r.u)
