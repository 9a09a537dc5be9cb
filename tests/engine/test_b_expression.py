"""A motor with b = kt / (Rm Jr): runs, batches and Monte Carlo follow the parameters."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.errors import ScenarioError

from ..reference_controller import ReferenceController
from ..scenario.test_input_gain import BR, JR, KT, RM, motor


def hand_b(kt=KT, rm=RM, jr=JR):
    return kt / (rm * jr)


def test_run_agrees_with_solve_ivp_of_the_motor_with_the_numeric_b():
    """The plant with b = kt / (Rm Jr) computed here, integrated by DOP853, driven by
    the controller written in the tests with b_hat = kt / (Rm Jr_hat) computed here."""
    jr_hat = 5.0e-5
    sc = motor(controller__params={"Jr": jr_hat}, controller__switching="sat",
               simulation__t_final=0.5)
    r = smcde.simulate(sc)
    assert r.b_hat == pytest.approx(hand_b(jr=jr_hat), rel=1e-15)
    ctrl = ReferenceController(r.problem)
    b, ts, n = hand_b(), sc.simulation.sample_time, 2
    m = np.array(sc.controller.m)
    z = np.concatenate([sc.plant.x0, np.zeros(n)])
    xs = [z[:n].copy()]
    for k in range(len(r.t) - 1):
        t0 = k * ts
        ctrl.lam = z[n:].copy()
        out = ctrl.step(k, z[:n], [np.sin(t0), np.cos(t0), -np.sin(t0)])
        u, du = out["u"], out["delta_u"]

        def rhs(t, w, u=u, du=du):
            x, lam = w[:n], w[n:]
            xn = -(BR + KT * KT / RM) / JR * x[1] + b * u
            lam_dot = -m * lam
            lam_dot[:-1] += lam[1:]
            lam_dot[-1] += ctrl.b_hat * du
            return np.concatenate([x[1:], [xn], lam_dot])

        z = solve_ivp(rhs, (t0, t0 + ts), z, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        xs.append(z[:n].copy())
    np.testing.assert_allclose(np.array(xs), r.x, rtol=0, atol=1e-8)


def test_the_expression_runs_exactly_as_the_number_it_gives():
    by_expression = smcde.simulate(motor())
    by_number = smcde.simulate(motor(plant__b=hand_b()))
    np.testing.assert_array_equal(by_expression.x, by_number.x)
    np.testing.assert_array_equal(by_expression.u, by_number.u)


def test_a_batch_over_jr_changes_b_with_it_as_one_by_one_runs_do():
    jr = np.array([2.0e-5, 4.0e-5, 7.0e-5])
    sc = motor(simulation__t_final=0.5)
    batch = smcde.simulate_batch(sc, {"plant.params.Jr": jr})
    np.testing.assert_allclose(batch.variants["plant.b"], hand_b(jr=jr), rtol=1e-15)
    nominal_b_hat = smcde.resolve(sc).controller.b_hat
    for i, value in enumerate(jr):
        # the same plant written with the numeric b; the controller keeps the nominal b_hat
        numeric = sc.with_values({"plant.b": hand_b(jr=value), "plant.params.Jr": value,
                                  "controller.b_hat": nominal_b_hat,
                                  "controller.params": {"Jr": JR}})
        metrics = smcde.compute_metrics(smcde.simulate(numeric))
        assert batch.metrics["rms_tracking_error"][i] == pytest.approx(
            metrics.rms_tracking_error, rel=1e-12)
        again = batch.scenario_of(i)
        assert again.plant.b == pytest.approx(hand_b(jr=value), rel=1e-15)
        assert again.plant.b_expression == "kt / (Rm * Jr)"


def test_b_hat_follows_the_controller_parameters_when_it_is_the_default():
    jr_hat = np.array([3.0e-5, 6.0e-5])
    batch = smcde.simulate_batch(motor(simulation__t_final=0.2),
                                 {"controller.params.Jr": jr_hat})
    np.testing.assert_allclose(batch.variants["controller.b_hat"], hand_b(jr=jr_hat),
                               rtol=1e-15)
    assert "plant.b" not in batch.variants  # the plant's Jr did not vary
    given = smcde.simulate_batch(motor(simulation__t_final=0.2),
                                 {"controller.params.Jr": jr_hat,
                                  "controller.b_hat": [90.0, 110.0]})
    np.testing.assert_array_equal(given.variants["controller.b_hat"], [90.0, 110.0])
    fixed = smcde.simulate_batch(motor(controller__b_hat=90.0, simulation__t_final=0.2),
                                 {"controller.params.Jr": jr_hat})
    assert "controller.b_hat" not in fixed.variants and fixed.b_hat == 90.0


def test_varying_b_itself_is_refused_when_it_is_an_expression():
    with pytest.raises(ScenarioError, match=r"variants\['plant.b'\]: plant.b = 'kt / \(Rm \* "
                                            r"Jr\)' is an expression of \[plant.params\], so b "
                                            r"follows them; vary .*plant.params.Jr"):
        smcde.simulate_batch(motor(), {"plant.b": [100.0, 120.0]})


def test_a_row_where_b_is_zero_is_refused():
    with pytest.raises(ScenarioError, match=r"variants: plant.b = 'kt / \(Rm \* Jr\)' is 0.0 "
                                            r"at rows \[1\] \(row 1: Jr = 4e-05, Rm = 8.4, "
                                            r"kt = 0\): expected a finite nonzero number"):
        smcde.simulate_batch(motor(), {"plant.params.kt": [0.042, 0.0]})


def test_montecarlo_over_jr_changes_each_variant_b():
    dist = smcde.parse_vary("Jr=uniform(2e-5, 8e-5)", scenario=motor())
    result = smcde.montecarlo(motor(simulation__t_final=0.2), [dist], 20, rng=3)
    jr = result.batch.variants["plant.params.Jr"]
    np.testing.assert_allclose(result.batch.variants["plant.b"], hand_b(jr=jr), rtol=1e-15)
    assert "plant.b" in result.to_dataframe().columns


def test_feasibility_c_and_python_control_see_the_numbers_of_the_expression():
    """Every reader of b and b_hat gets the expression's values: the same report, the
    same C, the same python-control plant as the scenario written with the numbers."""
    jr_hat = 5.0e-5
    expression = motor(controller__params={"Jr": jr_hat}, simulation__t_final=0.2)
    numbers = motor(plant__b=hand_b(), controller__b_hat=hand_b(jr=jr_hat),
                    controller__params={"Jr": jr_hat}, simulation__t_final=0.2)
    assert smcde.feasibility(expression).to_dict() == smcde.feasibility(numbers).to_dict()
    from smcde.export.c_code import c_source

    constant = re.compile(r"static const double smcde_b_hat = ([^;]+);")
    source = c_source(expression)[1]
    assert float(constant.search(source).group(1)) == hand_b(jr=jr_hat)
    assert "plant.b at the controller's parameters" in source
    # apart from that comment, the same C
    assert source.replace("plant.b at the controller's parameters", "controller.b_hat") == \
        c_source(numbers)[1]
    pytest.importorskip("control")
    a, b = smcde.to_control(expression), smcde.to_control(numbers)
    x = np.array([0.1, -0.2])
    for u in (0.5, -3.0):
        np.testing.assert_array_equal(a.plant.updfcn(0.0, x, [u], {}),
                                      b.plant.updfcn(0.0, x, [u], {}))
