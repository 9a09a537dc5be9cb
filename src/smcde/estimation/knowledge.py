"""What the estimation model takes as known: the controller's knowledge.

J (Eq. 10) compares the data with a model of the plant. The parameters of f that
``[estimation.parameters]`` does not name are not the plant's true values (which a
user does not have) but what the controller knows, the values its f-hat uses:
``[controller.params]`` where given, else ``[plant.params]`` (a scenario without a
controller value says the controller knows the true one). b, when not estimated, is
``controller.b_hat`` (``plant.b`` when not written), or ``plant.b``'s expression at
those values. :func:`model_knowledge` returns that model and where each value came
from (``fixed`` of estimation.json). The identification experiment itself runs on
the true plant.
"""

from __future__ import annotations

import dataclasses

from ..model.plant import Plant
from ..scenario.spec import Scenario

__all__ = ["model_knowledge", "CONTROLLER_SOURCE", "PLANT_SOURCE"]

#: Source of a fixed parameter given in ``[controller.params]``.
CONTROLLER_SOURCE = "controller.params"
#: Source of a fixed parameter the controller has no value of its own for.
PLANT_SOURCE = "plant.params (no controller.params value: the controller's default)"


def model_knowledge(scenario: Scenario, names: tuple[str, ...]
                    ) -> tuple[Plant, dict[str, dict]]:
    """The plant model J is computed with, and where each fixed value came from.

    The parameters of f that are not in ``names`` take ``[controller.params]`` where
    given, else ``[plant.params]`` (the controller's default: the true value); b, when
    not estimated, is ``controller.b_hat`` (or ``plant.b``'s expression at those values).

    Returns
    -------
    plant : Plant
        The scenario's plant with those values (its ``values`` and ``b``).
    fixed : dict of str to dict
        ``{name: {"value": float, "source": str}}`` for every value not estimated.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("liu-motor").with_values({"controller.params": {"a": 20.0},
    ...     "estimation.parameters": {"b": [10.0, 500.0]}})
    >>> plant, fixed = model_knowledge(sc, ("b",))
    >>> plant.values["a"], fixed["a"]["source"]
    (20.0, 'controller.params')
    """
    true = Plant.from_scenario(scenario)
    given = scenario.controller.params
    values, fixed = dict(true.values), {}
    for name in true.parameters:
        if name in names:
            continue
        if name in given:
            values[name] = float(given[name])
        fixed[name] = {"value": float(values[name]),
                       "source": CONTROLLER_SOURCE if name in given else PLANT_SOURCE}
    plant = dataclasses.replace(true, values=values)
    if true.b_expression is not None and values != true.values:
        plant = dataclasses.replace(plant, b=plant.b_at({}))
    if "b" not in names and not set(plant.b_parameters) & set(names):
        if scenario.plant.b_expression:
            fixed["b"] = {"value": plant.b, "source": "plant.b (its expression at the values "
                          "above)"}
        elif scenario.controller.b_hat != "estimate":
            written = scenario.raw.get("controller", {}) if isinstance(scenario.raw, dict) \
                else {}
            fixed["b"] = {"value": float(scenario.controller.b_hat),
                          "source": "controller.b_hat" if "b_hat" in written else
                          "plant.b (no controller.b_hat: the controller's default)"}
    return plant, fixed
