"""plant.b as an expression of [plant.params]: values, defaults, refusals, round trip."""

from __future__ import annotations

import pytest

import smcde
from smcde.errors import ScenarioError

KT, RM, JR, BR = 0.042, 8.4, 4.0e-5, 1.0e-6


def motor(**changes):
    """A DC motor with b = kt / (Rm Jr) (values of a small servo, SI units)."""
    data = {"plant": {"order": 2, "f": "-(br + kt*kt/Rm)/Jr * x2", "b": "kt / (Rm * Jr)",
                      "u_max": 10.0, "params": {"kt": KT, "Rm": RM, "Jr": JR, "br": BR}},
            "reference": {"y_d": "sin(t)", "mu": 0.05},
            "controller": {"c": [10.0, 1.0], "eta": 2.0, "k": 5.0},
            "simulation": {"t_final": 1.0}}
    for dotted, value in changes.items():
        section, _, key = dotted.partition("__")
        data.setdefault(section, {})[key] = value
    return smcde.scenario_from_dict(data)


def test_b_is_the_expression_at_the_plant_parameters():
    sc = motor()
    assert sc.plant.b == KT / (RM * JR)  # same float operations: exactly equal
    assert sc.plant.b_expression == "kt / (Rm * Jr)"
    assert sc.controller.b_hat == sc.plant.b  # no [controller.params]: b_hat = b


def test_b_hat_defaults_to_the_expression_at_the_controller_parameters():
    sc = motor(controller__params={"Jr": 5.0e-5})
    assert sc.plant.b == pytest.approx(125.0, rel=1e-15)
    assert sc.controller.b_hat == pytest.approx(KT / (RM * 5.0e-5), rel=1e-15)
    problem = smcde.resolve(sc)
    assert problem.controller.sources["b_hat"] == "plant.b at the controller's parameters"
    assert problem.controller.b_hat == sc.controller.b_hat


def test_a_given_b_hat_wins_over_the_default():
    sc = motor(controller__b_hat=90.0, controller__params={"Jr": 5.0e-5})
    assert sc.controller.b_hat == 90.0
    assert smcde.resolve(sc).controller.sources["b_hat"] == "controller.b_hat"


def test_with_values_moves_b_with_its_parameters_and_the_toml_keeps_the_expression():
    sc = motor()
    heavier = sc.with_values({"plant.params.Jr": 8.0e-5})
    assert heavier.plant.b == pytest.approx(62.5, rel=1e-15)
    assert heavier.controller.b_hat == heavier.plant.b
    assert sc.to_dict()["plant"]["b"] == "kt / (Rm * Jr)"
    again = smcde.scenario_from_dict(sc.to_dict())
    assert again.plant.b == sc.plant.b and again.plant.b_expression == sc.plant.b_expression
    ran = smcde.resolve(motor(controller__params={"Jr": 5.0e-5})).scenario
    assert ran.to_dict()["plant"]["b"] == "kt / (Rm * Jr)"
    assert ran.to_dict()["controller"]["b_hat"] == pytest.approx(100.0, rel=1e-15)


@pytest.mark.parametrize(("b", "match"), [
    ("kt * t", r"plant.b: = 'kt \* t' depends on t, but b may depend only on "
               r"\[plant.params\]: the compiled loop, .* take b as one number per run$"),
    ("kt * x2", r"plant.b: = 'kt \* x2' depends on x2, but b may depend only on "
                r"\[plant.params\]"),
    ("kt / Lm", r"plant.b: = 'kt / Lm' is invalid: expected a finite nonzero number or an "
                r"expression of \[plant.params\] \(unknown name 'Lm'"),
    ("kt - kt", r"plant.b: = 'kt - kt' is 0.0: expected a finite nonzero"),
    ("kt / (Jr - 4e-5)", r"plant.b: = 'kt / \(Jr - 4e-5\)' is inf at Jr = 4e-05, "
                         r"kt = 0.042: expected a finite nonzero"),
], ids=["time", "state", "unknown", "zero", "division-by-zero"])
def test_bad_expressions_are_refused_naming_the_key(b, match):
    with pytest.raises(ScenarioError, match=match):
        motor(plant__b=b)


def test_a_controller_value_that_makes_b_hat_zero_is_refused():
    with pytest.raises(ScenarioError, match=r"controller.b_hat: \(the default, plant.b at "
                                            r"\[controller.params\]\) = 'kt / \(Rm \* Jr\)' is "
                                            r"0.0 at Jr = 4e-05, Rm = 8.4, kt = 0.0"):
        motor(controller__params={"kt": 0.0})


def test_estimate_needs_b_or_a_parameter_of_b():
    with pytest.raises(ScenarioError, match=r"needs bounds for b or a parameter of plant.b "
                                            r"\(Jr, Rm, kt\)"):
        motor(controller__b_hat="estimate", estimation__parameters={"br": [0.0, 1e-5]})
    with pytest.raises(ScenarioError, match=r"b and Jr are both estimated, but plant.b = "
                                            r"'kt / \(Rm \* Jr\)' depends on Jr"):
        motor(controller__b_hat="estimate",
              estimation__parameters={"b": [1.0, 500.0], "Jr": [1e-5, 1e-4]})
    ok = motor(controller__b_hat="estimate", estimation__parameters={"Jr": [1e-5, 1e-4]})
    assert ok.controller.b_hat == "estimate"


def test_a_number_stays_a_number():
    sc = smcde.load_scenario("paper-motor")
    assert sc.plant.b == 23.0 and sc.plant.b_expression == ""
    assert sc.to_dict()["plant"]["b"] == 23.0
