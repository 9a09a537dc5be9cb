"""Estimating a motor's physical parameters when b = kt / (Rm Jr) follows them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.errors import ScenarioError
from smcde.estimation.criterion import build_criterion
from smcde.estimation.identification import run_experiment

from ..scenario.test_input_gain import BR, JR, KT, RM, motor

BOUNDS = {"Jr": [1.0e-5, 1.0e-4], "br": [0.0, 1.0e-5]}


def test_equation_error_recovers_jr_and_br_with_b_following_jr():
    sc = motor(estimation__parameters=BOUNDS)
    result = smcde.estimate(sc)
    assert result.form == "equation-error"
    assert result.x["Jr"] == pytest.approx(JR, rel=1e-6)
    assert result.x["br"] == pytest.approx(BR, rel=1e-4)  # br is 0.5 % of the damping
    crit = build_criterion(sc, run_experiment(sc))
    assert not crit.linear  # 1/Jr: not linear, so least squares is refused
    with pytest.raises(ScenarioError, match="lstsq' needs J linear in the parameters"):
        smcde.estimate(sc, method="lstsq")


def test_b_at_a_wrong_jr_is_what_the_criterion_sees():
    """J at a candidate Jr: residuals of x2' against the model with b = kt / (Rm Jr) and
    f at that Jr, computed here from the experiment's data."""
    sc = motor(estimation__parameters={"Jr": BOUNDS["Jr"]})
    data = run_experiment(sc)
    crit = build_criterion(sc, data)
    jr = 6.0e-5
    model = -(BR + KT * KT / RM) / jr * data.x[:, 1] + KT / (RM * jr) * data.u
    expected = 0.5 * np.sum((data.target - model) ** 2)
    assert crit.evaluate(np.array([[jr]]))[0] == pytest.approx(expected, rel=1e-10)


def _log(tmp_path, jr):
    """A run of the motor under a multisine, integrated here by DOP853 with the numeric
    b of ``jr`` and held input, sampled every 2 ms: t, u, y, x_2."""
    ts, count = 2e-3, 400
    t = np.arange(count) * ts
    u = 3.0 * np.sin(2 * np.pi * 2.0 * t) + 2.0 * np.sin(2 * np.pi * 7.0 * t + 1.0)
    b, a = KT / (RM * jr), (BR + KT * KT / RM) / jr
    x = np.zeros(2)
    rows = [x.copy()]
    for k in range(count - 1):
        x = solve_ivp(lambda _, z, v=u[k]: [z[1], -a * z[1] + b * v], (t[k], t[k + 1]), x,
                      method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        rows.append(x.copy())
    x = np.array(rows)
    path = tmp_path / "motor.csv"
    np.savetxt(path, np.column_stack([t, u, x[:, 0], x[:, 1]]), delimiter=",",
               header="t,u,y,x_2", comments="")
    return path


def test_output_error_recovers_jr_from_a_log_made_with_a_known_jr(tmp_path):
    jr = 6.0e-5
    sc = motor(estimation__parameters={"Jr": BOUNDS["Jr"]})
    result = smcde.estimate(sc, data=_log(tmp_path, jr))
    assert result.form == "output-error"
    assert result.x["Jr"] == pytest.approx(jr, rel=1e-5)


def test_a_b_linear_in_the_parameter_keeps_least_squares_exact():
    """b = kt * g is linear in g: the regressor of g is kt u, and lstsq is exact."""
    sc = motor(plant__f="-a * x2", plant__b="kt * g",
               plant__params={"kt": 0.5, "g": 40.0, "a": 5.0},
               estimation__parameters={"g": [1.0, 100.0], "a": [0.1, 50.0]})
    crit = build_criterion(sc, run_experiment(sc))
    assert crit.linear
    result = smcde.estimate(sc, method="lstsq")
    assert result.x["g"] == pytest.approx(40.0, rel=1e-9)
    assert result.x["a"] == pytest.approx(5.0, rel=1e-9)


def test_b_hat_estimate_through_the_parameters():
    sc = motor(controller__b_hat="estimate", estimation__parameters=BOUNDS,
               simulation__t_final=0.2)
    problem = smcde.resolve(sc)
    jr = problem.controller.estimation.x["Jr"]
    assert problem.controller.b_hat == pytest.approx(KT / (RM * jr), rel=1e-14)
    assert problem.controller.sources["b_hat"] == "plant.b at the controller's parameters (de)"
    assert problem.controller.params["Jr"] == jr


def test_estimating_b_and_a_parameter_of_b_is_refused():
    sc = motor(estimation__parameters={"b": [1.0, 500.0], "Jr": BOUNDS["Jr"]})
    with pytest.raises(ScenarioError, match=r"b and Jr are both estimated, but plant.b "
                                            r"depends on Jr"):
        smcde.estimate(sc)


def test_a_saved_estimate_of_jr_gives_b_hat_through_the_expression():
    from smcde.estimation.saved import with_estimate

    sc = motor(controller__b_hat="estimate", estimation__parameters=BOUNDS,
               controller__params={"kt": 0.05})
    ran = with_estimate(sc, {"Jr": 6.0e-5, "br": 2.0e-6})
    assert ran.controller.b_hat == pytest.approx(0.05 / (RM * 6.0e-5), rel=1e-15)
    assert ran.controller.params == {"kt": 0.05, "Jr": 6.0e-5, "br": 2.0e-6}
