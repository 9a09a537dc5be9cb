"""The closed loop with each law and compensation, against a loop written here.

The reference loop is written from the update rules of smcde.control.laws, not from
the kernel: the controller of tests/reference_controller.py (matrix powers of A,
Eq. 11 stepped with scipy's expm) and Eq. 1 by RK4 with d at the stage times.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde

from ..reference_controller import ReferenceController
from ..reference_observers import rk4


def _scenario(order, law, compensation, u_max, **controller):
    c = {2: [4.0, 1.0], 3: [9.0, 6.0, 1.0]}[order]
    return smcde.scenario_from_dict({
        "plant": {"order": order, "f": f"-0.5*x{order}", "b": 2.0, "u_max": u_max,
                  "u_min": -0.8 * u_max, "disturbance": "0.3*sin(2*t)",
                  "x0": [0.4] + [0.0] * (order - 1)},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": c, "eta": 0.5, "k": 0.5, "m": [3.0] * order, "b_hat": 1.8,
                       "params": {}, "law": law, "compensation": compensation,
                       **controller},
        "simulation": {"t_final": 1.0, "sample_time": 0.002, "substeps": 2}})


def reference_loop(problem, scenario=None):
    """The sampled loop of the update rules, in plain Python (the gains from ``scenario``,
    as written, by the documented rules when it is given)."""
    p = problem.scenario.plant
    n, ts, steps, b = p.order, problem.sample_time, problem.substeps, p.b
    ctrl = ReferenceController(problem, scenario)
    x = np.array(p.x0, dtype=float)
    h = ts / steps
    out = {"y": [], "u": [], "v": [], "w": [], "xi": [], "lam1": []}

    def rhs(z, t, u):
        dz = np.empty(n)
        dz[:-1] = z[1:]
        dz[-1] = -0.5 * z[-1] + b * u + 0.3 * math.sin(2 * t)
        return dz

    for k in range(len(problem.yd)):
        t = k * ts
        row = ctrl.step(k, x)
        u = row["u"]
        for key, value in (("y", x[0]), ("u", u), ("v", row["v"]), ("w", row["w"]),
                           ("xi", row["xi"]), ("lam1", row["lambda_1"])):
            out[key].append(value)
        x = rk4(lambda z, tj, u=u: rhs(z, tj, u), x, t, h, steps)
    return {k: np.array(v) for k, v in out.items()}


CASES = [(order, law, comp, u_max)
         for order in (2, 3)
         for law, comp in (("smc", "none"), ("smc", "paper"), ("smc", "deadzone"),
                           ("smc", "chen-ge-ren"), ("super-twisting", "none"),
                           ("super-twisting", "paper"), ("super-twisting", "back-calculation"),
                           ("super-twisting", "clamping"), ("super-twisting", "chen-ge-ren"))
         for u_max in (1.2, 100.0)]
IDS = [f"n{o}-{law}-{comp}-{'sat' if u < 10 else 'free'}" for o, law, comp, u in CASES]


@pytest.mark.parametrize(("order", "law", "comp", "u_max"), CASES, ids=IDS)
def test_kernel_follows_the_update_rules(order, law, comp, u_max):
    sc = _scenario(order, law, comp, u_max)
    problem = smcde.resolve(sc)
    r = smcde.simulate(problem.scenario)
    ref = reference_loop(problem, sc)  # the gains from the scenario by the documented rules
    saturated = np.any((r.v > r.scenario.plant.u_max) | (r.v < r.scenario.plant.u_min))
    assert saturated == (u_max < 10)  # each case does what its id says
    # sign() switching chatters: compare up to the first near-zero sigma exactly, and
    # the whole run by its RMS error and bounds
    sigma = r.s - r.xi
    first = int(np.argmax(np.abs(sigma) < 1e-3)) or len(sigma)
    for key, got in (("y", r.y), ("u", r.u), ("w", r.w), ("xi", r.xi),
                     ("lam1", r.lambda_[:, 0])):
        np.testing.assert_allclose(got[:first], ref[key][:first], rtol=1e-9, atol=1e-12,
                                   err_msg=key)
    rms = np.sqrt(np.mean((r.y - r.y_d) ** 2))
    rms_ref = np.sqrt(np.mean((ref["y"] - r.y_d) ** 2))
    assert rms == pytest.approx(rms_ref, rel=0.05, abs=1e-4)
    assert np.all(r.u <= r.scenario.plant.u_max) and np.all(r.u >= r.scenario.plant.u_min)


@pytest.mark.parametrize("law, comp", [("smc", "deadzone"), ("smc", "chen-ge-ren"),
                                       ("super-twisting", "deadzone"),
                                       ("super-twisting", "chen-ge-ren"),
                                       ("super-twisting", "back-calculation"),
                                       ("super-twisting", "clamping")],
                         ids=lambda v: v)
@pytest.mark.parametrize("order", [2, 3])
def test_every_compensator_is_none_when_the_limits_are_never_reached(order, law, comp):
    free = smcde.simulate(_scenario(order, law, "none", 100.0))
    other = smcde.simulate(_scenario(order, law, comp, 100.0))
    assert not np.any(other.delta_u)
    assert not np.any(other.lambda_) and not np.any(other.xi)
    for key in ("x", "u", "v", "s", "w"):
        np.testing.assert_array_equal(getattr(other, key), getattr(free, key), err_msg=key)


def test_back_calculation_unwinds_the_deficit():
    plain = smcde.simulate(_scenario(2, "super-twisting", "none", 0.6))
    back = smcde.simulate(_scenario(2, "super-twisting", "back-calculation", 0.6,
                                    antiwindup_gain=1 / 0.002))
    # k_aw = 1 / Ts (conditioning, given here; not the default): w takes up the whole
    # deficit of a sample, so v comes back to the limit; without it the deficit persists
    assert np.mean(np.abs(back.delta_u[1:])) < 0.1 * np.mean(np.abs(plain.delta_u[1:]))


def test_clamping_holds_w_while_it_would_push_further_into_the_limit():
    r = smcde.simulate(_scenario(2, "super-twisting", "clamping", 0.6))
    dw = np.diff(r.w)
    up = (r.v[:-1] > r.scenario.plant.u_max) & (r.problem.controller.b_hat * dw > 0)
    down = (r.v[:-1] < r.scenario.plant.u_min) & (r.problem.controller.b_hat * dw < 0)
    assert not np.any(up | down)
