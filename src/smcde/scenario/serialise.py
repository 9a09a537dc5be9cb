"""A resolved :class:`~smcde.scenario.spec.Scenario` as a TOML-ready mapping.

Every default is written out, so the file says exactly what ran, except
``controller.boundary_layer`` when the scenario left it out: its default depends on the
sensor (:mod:`smcde.control.noise_layer`), and writing 0.05 would fix it.
"""

from __future__ import annotations

from typing import Any

from .codes import DisturbanceEstimate

__all__ = ["scenario_dict"]


def scenario_dict(scenario) -> dict[str, Any]:
    """The scenario as a TOML-ready mapping (``source`` left out)."""
    plant = {k: v for k, v in vars(scenario.plant).items() if k != "b_expression"}
    plant["b"] = scenario.plant.b_expression or plant["b"]  # an expression stays one
    del plant["params"]
    if plant["disturbance_bound"] is None:
        del plant["disturbance_bound"]
    plant["x0"] = list(plant["x0"])
    if scenario.plant.params:
        plant["params"] = dict(scenario.plant.params)
    controller = {k: v for k, v in vars(scenario.controller).items() if v is not None}
    if controller.pop("boundary_layer_default"):  # left out: its default may depend
        del controller["boundary_layer"]          # on the sensor (control/noise_layer.py)
    controller["c"], controller["m"] = list(controller["c"]), list(controller["m"])
    # the estimate's defaults left out: the text of older files stays
    if controller["disturbance_estimate"] == DisturbanceEstimate.NONE.key:
        del controller["disturbance_estimate"]
    if controller["disturbance_estimate_gain"] == 1.0:
        del controller["disturbance_estimate_gain"]
    if not controller["params"]:
        del controller["params"]
    estimation = dict(vars(scenario.estimation))
    estimation["parameters"] = {k: list(v) for k, v in scenario.estimation.parameters.items()}
    out = {"name": scenario.name, "description": scenario.description}
    if scenario.notes:
        out["notes"] = dict(scenario.notes)
    if scenario.names.to_dict():
        out["names"] = scenario.names.to_dict()
    tune = dict(vars(scenario.tune))
    tune["bounds"] = {k: ([list(p) for p in v] if isinstance(v[0], tuple) else list(v))
                      for k, v in scenario.tune.bounds.items()}
    tune["vary"] = dict(scenario.tune.vary)
    if tune["noise_seeds"] == 1:  # the defaults left out: the text of older files stays
        del tune["noise_seeds"]
    if tune["noise_quantile"] is None:  # TOML has no None: absent means the mean
        del tune["noise_quantile"]
    if not tune["normalise"]:  # the weights are written below, which makes false the default
        del tune["normalise"]
    for key in ("ise_scale", "tv_scale"):  # absent: the untuned run's ISE and TV
        if tune[key] is None:
            del tune[key]
    reference = {k: v for k, v in vars(scenario.reference).items() if v is not None}
    if scenario.reference.commanded:  # y_d is the filter's output, not a key
        del reference["y_d"]
    else:  # the keys of the run-time reference left out: the text of older files stays
        for key in ("source", "command"):
            del reference[key]
    out.update(plant=plant, reference=reference, controller=controller,
               simulation=dict(vars(scenario.simulation)), estimation=estimation, tune=tune)
    if scenario.sensor is not None and scenario.sensor.present:
        sensor = {k: v for k, v in vars(scenario.sensor).items() if k != "present"}
        out["sensor"] = {k: list(v) if isinstance(v, tuple) else v for k, v in sensor.items()}
    if scenario.montecarlo.derived:
        out["montecarlo"] = {"derived": dict(scenario.montecarlo.derived)}
    if scenario.actuator.present:
        out["actuator"] = {k: v for k, v in vars(scenario.actuator).items()
                           if k != "present" and v != float("inf")}
    return out
