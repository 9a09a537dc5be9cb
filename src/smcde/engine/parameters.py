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

When ``plant.b`` is an expression of the parameters (b = kt / (Rm Jr)), a column of a
parameter it depends on changes each variant's b with it (:func:`derived_gains`); a
``plant.b`` column is then refused, as it would describe a plant whose b does not
follow its parameters. A b_hat that is the expression at the controller's values
(not given as a number) follows ``controller.params.NAME`` columns the same way,
unless ``controller.b_hat`` is given as a column.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import ScenarioError
from ..model.problem import B_AT_PARAMS, Problem
from ..model.stiffness import EXPLICIT_LIMIT, spectral_radius
from ..scenario.input_gain import gain_rows

__all__ = ["parameter_keys", "check_parameter_columns", "derived_gains", "PLANT",
           "CONTROLLER"]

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


def derived_gains(problem: Problem, columns: Mapping[str, np.ndarray], size: int
                  ) -> dict[str, np.ndarray]:
    """``plant.b`` (and ``controller.b_hat``) per variant when they follow parameter
    columns through the expression of ``plant.b``; empty for a numeric b.

    Raises
    ------
    ScenarioError
        A ``plant.b`` column for an expression b, or a row where the expression is not
        a finite nonzero number.
    """
    plant = problem.plant
    if plant.b_expression is None:
        return {}
    text = problem.scenario.plant.b_expression
    inside = plant.b_parameters
    if "plant.b" in columns:
        keys = ", ".join(PLANT + k for k in inside) or "none: it is a constant"
        raise ScenarioError(f"variants['plant.b']: plant.b = {text!r} is an expression of "
                            f"[plant.params], so b follows them; vary the parameters it "
                            f"depends on ({keys}) instead of b")
    out = {}
    controller = problem.controller
    follows = controller.sources.get("b_hat", "").startswith(B_AT_PARAMS) and \
        "controller.b_hat" not in columns
    for key, prefix, nominal, applies in (("plant.b", PLANT, plant.values, True),
                                          ("controller.b_hat", CONTROLLER, controller.params,
                                           follows)):
        if not applies or not any(prefix + k in columns for k in inside):
            continue
        values = gain_rows(plant.b_expression, {k: columns.get(prefix + k, nominal[k])
                                                for k in inside}, size)
        bad = np.flatnonzero(~np.isfinite(values) | (values == 0))
        if bad.size:
            row = bad[0]
            shown = ", ".join(f"{k} = {_row(columns.get(prefix + k, nominal[k]), row):g}"
                              for k in inside)
            raise ScenarioError(f"variants: {key} = {text!r} is {float(values[row])!r} at rows "
                                f"{bad[:5].tolist()} (row {row}: {shown}): expected a finite "
                                "nonzero number")
        out[key] = values
    return out


def _row(value, row: int) -> float:
    """Row ``row`` of a column, or the nominal value (a scalar)."""
    return float(value[row]) if np.ndim(value) else float(value)
