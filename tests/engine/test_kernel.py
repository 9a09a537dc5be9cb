"""The compiled closed loop: replay through the open-loop RK4, accumulators, divergence."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.inputs import loop_inputs, shared_inputs
from smcde.engine.integrate import open_loop
from smcde.engine.kernel import ACCUMULATORS, SIGNALS, run, run_batch, work_length
from smcde.engine.simulate import run_problem
from smcde.errors import SimulationError

from ..conftest import short
from ..reference_controller import replay


def _scenario(sample_time: float = 0.001, t_final: float = 1.0, **changes) -> smcde.Scenario:
    """Order 2, f depending on x, t and a parameter, d(t), 3 RK4 steps, sat law, saturating."""
    data = {"plant": {"order": 2, "f": "-a*x2 - 0.5*sin(x1) + 0.2*cos(3*t)", "b": 4.0,
                      "u_max": 1.5, "disturbance": "0.3*sin(5*t)", "x0": [1.0, 0.0],
                      "params": {"a": 2.0}},
            "reference": {"y_d": "sin(2*t)", "mu": 0.05},
            "controller": {"eta": 2.5, "c": [5.0, 1.0], "switching": "sat",
                           "boundary_layer": 0.05, "params": {"a": 1.5}},
            "simulation": {"t_final": t_final, "sample_time": sample_time, "substeps": 3}}
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        data[section][key] = value
    return smcde.scenario_from_dict(data)


def _replay(problem: smcde.Problem, u: np.ndarray) -> np.ndarray:
    """The logged input, integrated open loop with the problem's stage-time table."""
    sh = shared_inputs(problem)
    out = np.empty((1, len(problem.t), problem.order))
    open_loop(sh.code, sh.consts, problem.p_true[None, :], np.array([problem.plant.b]),
              np.array(problem.t), np.array(u), problem.plant.x0[None, :].copy(),
              problem.substeps, problem.sample_time, np.array(problem.d_fine), out)
    return out[0]


@pytest.fixture(scope="module")
def saturating():
    problem = smcde.resolve(_scenario(t_final=2.0))
    return problem, run_problem(problem)


def test_the_fixture_saturates_and_uses_f_hat(saturating):
    problem, r = saturating
    assert 0.01 < np.mean(r.delta_u != 0.0) < 0.5
    assert problem.p_hat.tolist() == [1.5] and problem.p_true.tolist() == [2.0]


def test_replay_through_open_loop_is_bit_for_bit(saturating):
    # the kernel writes rk4_hold out inline: the logged u replayed open loop with the
    # problem's stage-time table must give the same state, to the last bit
    problem, r = saturating
    np.testing.assert_array_equal(_replay(problem, r.u), r.x)


def test_accumulators_against_the_logged_arrays(saturating):
    problem, r = saturating
    acc = dict(zip(ACCUMULATORS, r.accumulators))
    err = r.x[:, 0] - r.reference[:, 0]
    half = r.t >= problem.scenario.simulation.t_final / 2
    mu = problem.scenario.reference.mu
    p = problem.plant
    outside = np.flatnonzero(np.abs(err) > mu)
    assert outside.size and outside[-1] < len(err) - 1  # leaves mu, then stays inside
    # sums: sequential in the kernel, pairwise in NumPy
    assert acc["sum_sq"] == pytest.approx(np.sum(err**2), rel=1e-12, abs=0)
    assert acc["sum_sq_half"] == pytest.approx(np.sum(err[half] ** 2), rel=1e-12, abs=0)
    assert acc["total_variation"] == pytest.approx(np.sum(np.abs(np.diff(r.u))), rel=1e-12,
                                                   abs=0)
    assert acc["max_abs"] == np.max(np.abs(err))
    assert acc["max_abs_half"] == np.max(np.abs(err[half]))
    assert acc["count_half"] == np.count_nonzero(half) == (len(err) + 1) // 2
    assert acc["last_outside"] == outside[-1]
    assert acc["saturated"] == np.count_nonzero((r.v > p.u_max) | (r.v < p.u_min)) \
        == np.count_nonzero(r.delta_u)
    assert acc["max_abs_lambda_1"] == np.max(np.abs(r.lambda_[:, 0])) > 0
    assert acc["samples"] == len(r.t)
    assert np.isnan(acc["diverged_at"])


def test_batch_kernel_accumulates_the_same_without_logging(saturating):
    problem, r = saturating
    sh, va = loop_inputs(problem)
    acc = np.empty((1, len(ACCUMULATORS)))
    final, status = np.empty((1, problem.order)), np.empty(1, dtype=np.int64)
    run_batch(sh, va, acc, final, status)
    assert status[0] == 0
    np.testing.assert_array_equal(acc[0], r.accumulators)
    np.testing.assert_array_equal(final[0], r.x[-1])


@pytest.mark.parametrize("law", ["smc", "super-twisting"])
def test_each_logged_signal_is_the_controllers_at_that_sample(law):
    """Every logged row (SIGNALS, lambda) against the independent reference controller
    fed the logged states: the kernel logs each signal in its place and before the
    sample advances the states."""
    comp = "chen-ge-ren" if law == "smc" else "back-calculation"
    problem = smcde.resolve(_scenario(t_final=0.5, controller__law=law,
                                      controller__compensation=comp))
    r = run_problem(problem)
    ref = replay(problem, r.x)
    assert set(SIGNALS) <= set(ref) | {"e"}
    assert np.any(r.delta_u != 0) and np.any(r.w if law != "smc" else r.xi)
    for name in SIGNALS:
        np.testing.assert_allclose(getattr(r, name), ref[name], rtol=1e-10, atol=1e-12,
                                   err_msg=name)
    np.testing.assert_allclose(r.lambda_[:, 0], ref["lambda_1"], rtol=1e-10, atol=1e-12)


def _run_logged(problem):
    sh, va = loop_inputs(problem)
    count, n = sh.yd.shape[0], problem.order
    out_x, out_lam = np.full((count, n), np.nan), np.full((count, n), np.nan)
    out_sig, acc, final = np.full((7, count), np.nan), np.empty(len(ACCUMULATORS)), np.empty(n)
    no_sensor = np.empty((0, n))  # without [sensor] the state is measured: nothing logged
    work = np.full(work_length(sh), np.nan)  # run initialises what it reads
    status = run(sh, va, 0, True, out_x, out_lam, out_sig, no_sensor, no_sensor, acc, final,
                 work)
    return status, dict(zip(ACCUMULATORS, acc)), final, out_x


@pytest.mark.parametrize(
    ("changes", "finite"),
    [({"controller__b_hat": -4.0, "simulation__state_limit": 2.5}, True),
     ({"plant__f": "log(x1)"}, False)],
    ids=["state-limit", "non-finite"],
)
def test_a_diverging_run_returns_1_and_the_divergence_time(changes, finite):
    problem = smcde.resolve(_scenario(t_final=2.0, **changes))
    status, acc, final, out_x = _run_logged(problem)
    limit = problem.scenario.simulation.state_limit
    samples = int(acc["samples"])
    assert status == 1 and 0 < samples < len(problem.t)
    # the state after the last logged sample is the first one outside the limit
    assert acc["diverged_at"] == pytest.approx(samples * problem.sample_time, rel=1e-12, abs=0)
    assert not np.all(np.abs(final) <= limit)
    assert np.all(np.isfinite(final)) == finite
    assert np.all(np.abs(out_x[:samples]) <= limit)
    assert np.all(np.isnan(out_x[samples:]))  # nothing logged after the divergence
    with pytest.raises(SimulationError, match=rf"diverged at t = {acc['diverged_at']:.6g} s"):
        run_problem(problem)


@pytest.mark.parametrize("observer", ["extended-kalman", "high-gain", "levant",
                                      "finite-difference"])
def test_the_loop_reads_nothing_of_its_work_space_before_writing_it(observer):
    sc = short("liu-motor", 0.3, sensor__measured="y", sensor__noise_std=1e-3,
               sensor__delay=2, controller__observer=observer)
    sh, va = loop_inputs(smcde.resolve(sc))
    count, n, m = sh.yd.shape[0], va.x0.shape[1], sh.measured.shape[0]
    runs = []
    for fill in (np.nan, 1e300, -3.0):
        out_x, out_lam, out_sig = np.empty((count, n)), np.empty((count, n)), \
            np.empty((7, count))
        out_meas, out_xhat = np.empty((count, m)), np.empty((count, n))
        acc, final = np.empty(len(ACCUMULATORS)), np.empty(n)
        status = run(sh, va, 0, True, out_x, out_lam, out_sig, out_meas, out_xhat, acc, final,
                     np.full(work_length(sh), fill))
        assert status == 0
        runs.append((out_x, out_sig, out_xhat, acc))
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            np.testing.assert_array_equal(a, b)
    assert np.isfinite(runs[0][1]).all()


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("f", ["constant", "program"])
def test_every_order_replays_through_open_loop_bit_for_bit(order, f):
    """Orders 1-3 step on scalars (engine/stages.py), higher ones on the work array:
    both are rk4_hold's operations, so the logged u integrated open loop (the generic
    rk4_hold) gives the same state to the last bit, with 1 and 3 RK4 steps a sample."""
    c = {1: [1.0], 2: [6.0, 1.0], 3: [12.0, 7.0, 1.0], 4: [24.0, 26.0, 9.0, 1.0],
         5: [120.0, 154.0, 71.0, 14.0, 1.0]}[order]
    expr = "0.5" if f == "constant" else \
        " + ".join(f"-{i + 1}*x{i + 1}" for i in range(order)) + " + 0.3*sin(x1)"
    for substeps in (1, 3):
        problem = smcde.resolve(smcde.scenario_from_dict({
            "plant": {"order": order, "f": expr, "b": 2.0, "u_max": 1.5,
                      "disturbance": "0.2*sin(3*t)", "x0": [0.3] + [0.0] * (order - 1)},
            "reference": {"y_d": "0.5*sin(t)"},
            "controller": {"c": c, "eta": 0.4, "switching": "sat", "b_hat": 1.8},
            "simulation": {"t_final": 1.5, "sample_time": 0.005, "substeps": substeps}}))
        r = run_problem(problem)
        assert np.all(np.isfinite(r.x)) and np.any(r.x != r.x[0])
        np.testing.assert_array_equal(_replay(problem, r.u), r.x)
