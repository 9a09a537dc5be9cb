"""b in the estimation model: estimated, known, or following estimated parameters.

When ``plant.b`` is an expression of the parameters (b = kt / (Rm Jr)), a candidate's
b is the expression at its estimated values, the other parameters at
``[plant.params]`` (the values f takes in the model too). The equation-error
criterion stays linear least squares when b is linear in the estimated parameters
(b = kt g in g); otherwise (1/Jr) it is the nonlinear criterion, for DE or PSO.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import sympy as sp

from ..errors import ScenarioError
from ..model.plant import Plant, substitute
from ..scenario.input_gain import gain_rows

__all__ = ["input_gain", "linear_gain"]


def input_gain(plant: Plant, names: tuple[str, ...], b_known: float
               ) -> Callable[[np.ndarray], np.ndarray]:
    """``gain(theta) -> b`` (P,) for candidates theta (P, k) in the order of ``names``.

    b is theta's column when b is estimated; the expression of ``plant.b`` at each
    candidate's parameters (the others at ``[plant.params]``) when it depends on an
    estimated parameter; otherwise ``b_known``.

    Raises
    ------
    ScenarioError
        b and a parameter of its expression are both estimated.
    """
    inside = [k for k in names if k in plant.b_parameters]
    if "b" in names:
        if inside:
            raise ScenarioError(f"estimation.parameters: b and {', '.join(inside)} are both "
                                "estimated, but plant.b depends on "
                                f"{', '.join(inside)}: estimate b or the parameters b "
                                "depends on")
        column = names.index("b")
        return lambda theta: theta[:, column]
    if not inside:
        return lambda theta: np.full(len(theta), b_known)
    columns = {k: names.index(k) for k in inside}
    known = {k: v for k, v in plant.values.items() if k not in columns}

    def gain(theta: np.ndarray) -> np.ndarray:
        return gain_rows(plant.b_expression, {**known, **{k: theta[:, j] for k, j in
                                                          columns.items()}}, len(theta))

    return gain


def linear_gain(plant: Plant, free: list[str], known: dict[str, float],
                 syms: dict[str, sp.Symbol]
                 ) -> tuple[float | None, dict[str, float]] | None:
    """b(theta) = b0 + sum_k slope_k theta_k when b's expression is linear in the free
    parameters it depends on: (b0, slopes); (None, {}) when it depends on none of them;
    None when it is not linear (b = kt / (Rm Jr) in Jr: the criterion is then the
    nonlinear one, minimised by DE or PSO)."""
    inside = [k for k in free if k in plant.b_parameters]
    if not inside:
        return None, {}
    expr = substitute(plant.b_expression, known)
    slopes = {k: sp.diff(expr, syms[k]) for k in inside}
    if any(d.free_symbols for d in slopes.values()):
        return None
    try:
        b0 = float(substitute(expr, dict.fromkeys(free, 0.0)))
    except (ScenarioError, TypeError):
        return None
    return b0, {k: float(d) for k, d in slopes.items()}
