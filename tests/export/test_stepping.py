"""The stepping controller (smcde.export.stepping.DiscreteController) against simulate."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import sympy as sp

import smcde
from smcde.export.stepping import DiscreteController
from smcde.scenario.controller_schema import COMPENSATIONS
from smcde.scenario.expressions import T, state_symbols

from ..reference_controller import replay as reference_replay

BUILTIN = ("paper-motor", "paper-motor-feasible", "liu-motor", "third-order")


def _short(name, t_final=1.0, **values):
    sc = smcde.load_scenario(name)
    changes = {"simulation.t_final": t_final}
    if sc.controller.b_hat == "estimate":
        changes["controller.b_hat"] = float(sc.plant.b) * 0.97
    changes.update(values)
    return sc.with_values(changes)


def replay(result):
    """Feed the logged (t_k, x_k) in order; return the controller's signals per sample."""
    ctrl = DiscreteController(result.problem)
    out = {"u": [], "v": [], "s": [], "w": [], "xi": [], "lam": []}
    for t, x in zip(result.t, result.x):
        before = ctrl.state
        out["lam"].append(before.lambda_)
        out["w"].append(before.w)
        out["xi"].append(before.xi)
        ctrl.step(float(t), x)
        after = ctrl.state
        for key in ("u", "v", "s"):
            out[key].append(getattr(after, key))
    return {k: np.array(v) for k, v in out.items()}


OPTIONS = [(name, law, comp) for name in BUILTIN for law in ("smc", "super-twisting")
           for comp in COMPENSATIONS[law]]
#: the switching function rotates over the cases (super-twisting ignores it)
SWITCHING = ("sign", "sat", "tanh")


@pytest.mark.parametrize(("name", "law", "comp"), OPTIONS, ids=["-".join(o) for o in OPTIONS])
def test_replay_follows_the_update_rules_and_reproduces_simulate(name, law, comp):
    """Fed the logged states of a run, the stepping controller computes what the
    independent reference controller computes (to rounding), and what simulate logged
    (bit for bit: one controller sample, the same states and y_d rows)."""
    switching = SWITCHING[OPTIONS.index((name, law, comp)) % 3]
    r = smcde.simulate(_short(name, **{"controller.law": law, "controller.compensation": comp,
                                       "controller.switching": switching}))
    got = replay(r)
    for key, logged in (("u", r.u), ("v", r.v), ("s", r.s), ("w", r.w), ("xi", r.xi),
                        ("lam", r.lambda_)):
        np.testing.assert_array_equal(got[key], logged, err_msg=key)
    ref = reference_replay(r.problem, r.x)
    # sign() switching: a last-ulp difference in s may flip sign(s) and change the
    # states from then on, so the arithmetic is compared up to the first |sigma| < 1e-9
    sigma = r.s - r.xi
    close = np.abs(sigma) < 1e-9 if (switching == "sign" or law == "super-twisting") \
        else np.zeros(len(r.s), bool)
    upto = int(np.argmax(close)) if close.any() else len(r.s)
    assert upto > 50, "the comparison must cover more than the first samples"
    for key, expected in (("u", ref["u"]), ("v", ref["v"]), ("s", ref["s"]),
                          ("w", ref["w"]), ("xi", ref["xi"]), ("lam", ref["lambda_1"])):
        values = got[key][:, 0] if key == "lam" else got[key]
        np.testing.assert_allclose(values[:upto], expected[:upto], rtol=1e-10, atol=1e-12,
                                   err_msg=key)


def _plant_loop(problem, ctrl):
    """Closed loop: the controller at each t_k, RK4 with d at the stage times (here)."""
    plant, n = problem.plant, problem.order
    f = sp.lambdify((*state_symbols(n), T), plant.f_true, modules="math")
    d = sp.lambdify(T, plant.disturbance, modules="math")
    ts, steps, b = problem.sample_time, problem.substeps, plant.b
    h = ts / steps
    x = np.array(plant.x0, dtype=float)
    xs, us = [], []

    def rhs(z, t, u):
        dz = np.empty(n)
        dz[:-1] = z[1:]
        dz[-1] = f(*z, t) + b * u + d(t)
        return dz

    for k in range(len(problem.t)):
        t = k * ts
        xs.append(x.copy())
        u = ctrl.step(t, x)
        us.append(u)
        for j in range(steps):
            tj = t + j * h
            k1 = rhs(x, tj, u)
            k2 = rhs(x + h / 2 * k1, tj + h / 2, u)
            k3 = rhs(x + h / 2 * k2, tj + h / 2, u)
            k4 = rhs(x + h * k3, tj + h, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("name", BUILTIN)
@pytest.mark.parametrize("comp", ["none", "paper", "deadzone", "chen-ge-ren"])
def test_closed_loop_with_smooth_switching_reproduces_the_trajectory(name, comp):
    r = smcde.simulate(_short(name, **{"controller.switching": "tanh",
                                       "controller.compensation": comp}))
    x, u = _plant_loop(r.problem, DiscreteController(r.problem))
    np.testing.assert_allclose(x, r.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(u, r.u, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("law", ["smc", "super-twisting"])
def test_closed_loop_with_sign_matches_the_metrics(law):
    r = smcde.simulate(_short("paper-motor-feasible", 2.0, **{"controller.law": law}))
    x, _ = _plant_loop(r.problem, DiscreteController(r.problem))
    err, ref = x[:, 0] - r.y_d, r.tracking_error
    if not np.array_equal(x, r.x):
        half = r.t >= r.t[-1] / 2
        assert np.sqrt(np.mean(err**2)) == pytest.approx(np.sqrt(np.mean(ref**2)), rel=1e-6)
        assert np.max(np.abs(err[half])) == pytest.approx(np.max(np.abs(ref[half])),
                                                          rel=1e-6, abs=1e-9)


def test_bad_time_and_bad_state_are_refused():
    ctrl = DiscreteController(_short("paper-motor-feasible"))
    with pytest.raises(smcde.ScenarioError, match=r"t = 0.001 is not the next sample t_k = "
                                                  r"k Ts = 0 s \(k = 0"):
        ctrl.step(0.001, [0.0, 0.0])
    ctrl.step(0.0, [0.0, 0.0])
    with pytest.raises(smcde.ScenarioError,
                       match=r"measurement = \[0.0\] must be 2 numbers \(x_1, x_2\)"):
        ctrl.step(0.001, [0.0])
    with pytest.raises(smcde.ScenarioError, match="must be 2 numbers"):
        ctrl.step(0.001, [[0.0, 0.0]])
    with pytest.raises(smcde.ScenarioError, match="must be 2 numbers"):
        ctrl.step(0.001, ["a", "b"])
    for wrong in ([True, False], np.array([0.1 + 2j, 0.0])):  # not cast to 1.0 / 0.1
        with pytest.raises(smcde.ScenarioError, match="must be 2 numbers"):
            ctrl.step(0.001, wrong)
    assert ctrl.faults == 0
    ctrl.step(0.001, [0.0, float("nan")])  # a bad reading is a fault, not an error
    assert ctrl.faults == 1
    with pytest.raises(smcde.ScenarioError, match="is not the next sample"):
        ctrl.step(0.0035, [0.0, 0.0])
    ctrl.reset()
    assert ctrl.state.samples == 0 and not ctrl.state.lambda_.any()
    ctrl.step(0.0, [0.0, 0.0])  # after reset, t = 0 again


def test_state_is_read_only():
    ctrl = DiscreteController(_short("paper-motor"))
    ctrl.step(0.0, [0.0, 0.0])
    with pytest.raises(ValueError):
        ctrl.state.lambda_[0] = 1.0


def test_steps_beyond_t_final_evaluate_the_reference():
    r = smcde.simulate(_short("paper-motor-feasible", 0.5))
    ctrl = DiscreteController(r.problem)
    for t, x in zip(r.t, r.x):
        ctrl.step(float(t), x)
    u = ctrl.step(len(r.t) * r.problem.sample_time, r.x[-1])
    assert np.isfinite(u) and ctrl.state.samples == len(r.t) + 1


def test_stream_log_has_the_simulate_columns_and_values(tmp_path):
    r = smcde.simulate(_short("third-order", 0.5, **{"controller.law": "super-twisting"}))
    path = tmp_path / "rig.csv"
    with DiscreteController(r.problem, log=path) as ctrl:
        for t, x in zip(r.t, r.x):
            ctrl.step(float(t), x)
        assert (tmp_path / "rig.csv.partial").is_file() and not path.exists()
    assert not (tmp_path / "rig.csv.partial").exists()
    r.to_csv(tmp_path / "sim.csv")
    with open(path) as a, open(tmp_path / "sim.csv") as b:
        rig, sim = list(csv.reader(a)), list(csv.reader(b))
    assert rig[0] == sim[0] and rig[0][-1] == "w"
    assert rig[1:] == sim[1:]  # the same doubles, written exactly by both


def test_evaluate_is_step_without_side_effects():
    r = smcde.simulate(_short("third-order", 0.3, **{"controller.law": "super-twisting",
                                                     "controller.compensation": "paper"}))
    ctrl, free = DiscreteController(r.problem), DiscreteController(r.problem)
    states = np.zeros(r.problem.order + 2)
    for k, (t, x) in enumerate(zip(r.t, r.x)):
        signals, states = free.evaluate(k, x, states)
        assert signals["u"] == ctrl.step(float(t), x)
        s = ctrl.state
        np.testing.assert_array_equal(states, np.concatenate([s.lambda_, [s.w, s.xi]]))
    assert free.state.samples == 0


def test_reference_beyond_the_grid_is_what_the_grid_would_hold():
    long = smcde.simulate(_short("paper-motor-feasible", 0.6))
    short = _short("paper-motor-feasible", 0.3)
    ctrl = DiscreteController(smcde.resolve(short))
    full = DiscreteController(long.problem)
    for t, x in zip(long.t, long.x):
        assert ctrl.step(float(t), x) == full.step(float(t), x)


IMPLICIT = [("smc", "paper", "sign"), ("smc", "deadzone", "sat"), ("smc", "chen-ge-ren", "sign"),
            ("super-twisting", "clamping", "sign"), ("super-twisting", "back-calculation", "sign"),
            # with the one-sample disturbance estimate
            ("smc", "paper", "sign", "one-sample"), ("smc", "none", "sat", "one-sample"),
            ("super-twisting", "clamping", "sign", "one-sample")]


@pytest.mark.parametrize("case", IMPLICIT, ids=["-".join(o) for o in IMPLICIT])
def test_implicit_replay_reproduces_simulate_bit_for_bit(case):
    """controller.discretization = "implicit": the stepping controller is the same
    compiled sample, so fed the logged states it logs what simulate logged, to the bit;
    and in closed loop with the plant stepped here it follows the trajectory."""
    law, comp, kind, *estimate = case
    r = smcde.simulate(_short("paper-motor", 0.5, **{
        "controller.law": law, "controller.compensation": comp,
        "controller.switching": kind, "controller.discretization": "implicit",
        **({"controller.disturbance_estimate": estimate[0]} if estimate else {})}))
    assert np.any(r.delta_u != 0)  # the limit is reached
    got = replay(r)
    for key, logged in (("u", r.u), ("v", r.v), ("s", r.s), ("w", r.w), ("xi", r.xi),
                        ("lam", r.lambda_)):
        np.testing.assert_array_equal(got[key], logged, err_msg=key)
    x, u = _plant_loop(r.problem, DiscreteController(r.problem))
    np.testing.assert_allclose(x, r.x, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(u, r.u, rtol=1e-8, atol=1e-8)
