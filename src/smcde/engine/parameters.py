"""Model parameters as batch keys: ``plant.params.NAME`` (the true plant) and
``controller.params.NAME`` (f-hat).

A variant's parameters go into the stack program's parameter vector (``Variants.p_true``
and ``p_hat``), so varying them compiles nothing. Two limits, checked here:

- a plant parameter that appears in d(t) cannot vary per variant: d is sampled once
  per batch on the RK4 stage grid (vary ``plant.disturbance_scale`` instead);
- the batch integrates with the nominal problem's RK4 steps per sample, so the
  plant's fastest mode is checked at the smallest and the largest value of each
  column (the other parameters nominal): an RK4 step that would be unstable there
  (h rho > 1, :mod:`smcde.model.stiffness`) is refused, naming the value.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import ScenarioError
from ..model.problem import Problem
from ..model.stiffness import EXPLICIT_LIMIT, spectral_radius

__all__ = ["parameter_keys", "check_parameter_columns", "PLANT", "CONTROLLER"]

PLANT, CONTROLLER = "plant.params.", "controller.params."


def parameter_keys(problem: Problem) -> tuple[str, ...]:
    """``plant.params.NAME`` and ``controller.params.NAME`` for every parameter of f."""
    names = problem.plant.parameters
    return tuple(PLANT + n for n in names) + tuple(CONTROLLER + n for n in names)


def check_parameter_columns(problem: Problem, columns: Mapping[str, np.ndarray]) -> None:
    """Refuse parameter columns the batch cannot run faithfully (see the module text)."""
    plant = problem.plant
    in_d = {s.name for s in problem.scenario.parsed["plant.disturbance"].expr.free_symbols}
    h = problem.sample_time / problem.substeps
    for key, values in columns.items():
        if not key.startswith(PLANT):
            continue
        name = key[len(PLANT):]
        if name in in_d:
            raise ScenarioError(f"variants[{key!r}]: {name} appears in plant.disturbance, "
                                "which is sampled once per batch; vary "
                                "plant.disturbance_scale, or move the parameter out of d")
        if problem.scenario.simulation.allow_unstable_step:
            continue
        for value in (float(np.min(values)), float(np.max(values))):
            f = plant.f_at({**plant.values, name: value})
            radius, _ = spectral_radius(f, plant.order, problem.yd, problem.t, plant.x0)
            if h * radius > EXPLICIT_LIMIT:
                raise ScenarioError(
                    f"variants[{key!r}]: at {name} = {value:g} the plant's fastest mode is "
                    f"rho = {radius:.4g} 1/s and the batch's RK4 step h = {h:.3g} s (from the "
                    f"nominal {name} = {plant.values[name]:g}) gives h rho = {h * radius:.3g}"
                    f" > {EXPLICIT_LIMIT:g}, unstable; narrow the range or raise "
                    "simulation.substeps")
