"""How far a model is open-loop unstable along logged data.

Output error integrates the model over the whole log: an error in theta (or in
the start) is amplified by the model's own dynamics. Where the plant is open-loop
unstable (an inverted pendulum held up by its controller), that amplification is
exp(integral of max(Re lambda_max, 0) dt), lambda_max the eigenvalue of largest
real part of the companion Jacobian of Eq. 1 along the states. Above
:data:`GROWTH_WARNING` output error is badly conditioned and multiple shooting
(:mod:`smcde.estimation.shooting`), which integrates one segment at a time, suits
the data better.
"""

from __future__ import annotations

import numpy as np

from ..model.plant import Plant
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, state_gradient, state_symbols
from .criterion import Criterion
from .identification import EquationErrorData, OutputErrorData
from .shooting import segment_starts

__all__ = ["GROWTH_WARNING", "growth_along", "logged_states", "unstable_growth"]

#: A model that amplifies an error by more than this along the data is "unstable".
GROWTH_WARNING = 1e3


def logged_states(data: OutputErrorData) -> np.ndarray:
    """The state along a log, shape (N, n): the logged one, or y and its numerical
    derivatives (``numpy.gradient``) when x_2..x_n are not all logged."""
    if data.states is not None:
        return data.states
    columns = [np.asarray(data.y, dtype=float)]
    with np.errstate(all="ignore"):
        for _ in range(len(data.x0) - 1):
            columns.append(np.gradient(columns[-1], data.t))
    return np.column_stack(columns)


def growth_along(plant: Plant, crit: Criterion, x: np.ndarray,
                 data: EquationErrorData | OutputErrorData, segment: int
                 ) -> tuple[float, float]:
    """:func:`unstable_growth` of an output-error or multiple-shooting fit (over the log,
    or over its worst segment); (1.0, 0.0) for equation error, which integrates nothing."""
    if not isinstance(data, OutputErrorData):
        return 1.0, 0.0
    starts = segment_starts(len(data.t), segment) if crit.form == "multiple-shooting" \
        else None
    return unstable_growth(plant, crit, x, data.t, logged_states(data), starts)


def unstable_growth(plant: Plant, crit: Criterion, x: np.ndarray, t: np.ndarray,
                    states: np.ndarray, starts: np.ndarray | None = None
                    ) -> tuple[float, float]:
    """How much the model at ``x`` amplifies an error along the data, open loop.

    The companion Jacobian of Eq. 1 at the given states; with lambda(t) its
    eigenvalue of largest real part, growth = exp(integral of max(Re lambda, 0) dt)
    over the whole log, or (``starts``: the segment starts of multiple shooting) the
    largest over one segment.

    Returns
    -------
    growth : float
    rate : float
        max Re lambda over the samples (1/s).
    """
    values = {**plant.values, **{k: float(v) for k, v in zip(crit.names, x) if k != "b"}}
    f = plant.f_at(values)
    n = plant.order
    symbols = state_symbols(n)
    grads = [state_gradient(f, s) for s in symbols]
    fn = numpy_function(tuple(grads), (*symbols, T))
    with np.errstate(all="ignore"):
        rows = [np.broadcast_to(np.asarray(g, dtype=float), t.shape)
                for g in fn(*states.T, t)]
    jac = np.zeros((len(t), n, n))
    jac[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    jac[:, n - 1, :] = np.column_stack(rows)
    finite = np.all(np.isfinite(jac.reshape(len(t), -1)), axis=1)
    if len(t) < 2 or not finite.any():
        return 1.0, 0.0
    real = np.full(len(t), 0.0)
    real[finite] = np.max(np.linalg.eigvals(jac[finite]).real, axis=1)
    rate = np.maximum(real, 0.0)
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    if starts is None:
        exponent = float(cumulative[-1])
    else:
        ends = np.append(starts[1:], len(t) - 1)
        exponent = float(np.max(cumulative[ends] - cumulative[starts]))
    return float(np.exp(min(exponent, 700.0))), float(np.max(real))
