"""Multiple shooting: the output-error criterion on short segments of a logged run.

Output error simulates the model from the first sample over the whole log. For a
plant that is open-loop unstable (an inverted pendulum held up by its controller),
a small error in theta grows like exp(lambda t) along the log, so J is a narrow
valley between cliffs and DE with a small budget ends far from the minimum (the
pendulum of ``tests/estimation/test_diagnostics.py``: friction 1.10 for a true 0.1,
with J at the truth 1e15 times lower).

Multiple shooting cuts the log into segments of ``estimation.segment_samples``
intervals and restarts the model at the start of every segment from the logged
state (y and ``x_2..x_n``), so an error can grow over one segment only. Continuity
between segments is not a constraint here: each segment starts from the measured
state, not from a free start state, so with exact states the segments join by
construction and with noisy states the noise of each start enters that segment's
residuals (the Jacobian interval does not include it; see the README). The
residual at sample i is y_i - x_1(t_i) of the segment that ends at or runs
through i; r_0 = 0.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import DataError
from .identification import Integrator, OutputErrorData

__all__ = ["segment_starts", "shooting_residual"]


def segment_starts(count: int, segment: int) -> np.ndarray:
    """Start indices of the segments of a log of ``count`` samples.

    Each segment covers ``segment`` intervals (the last one what is left), so segment
    ``k`` runs from sample ``starts[k]`` to ``starts[k + 1]``.

    Examples
    --------
    >>> segment_starts(11, 4).tolist()
    [0, 4, 8]
    """
    return np.arange(0, max(count - 1, 1), segment)


def shooting_residual(integrator: Integrator, substeps: int, known_d: bool,
                      data: OutputErrorData, names: tuple[str, ...],
                      gain: Callable[[np.ndarray], np.ndarray], segment: int
                      ) -> Callable[[np.ndarray], np.ndarray]:
    """Residuals y_i - x_1(t_i; theta) of the model restarted from the logged state at
    every segment start.

    Parameters
    ----------
    integrator : Integrator
    substeps : int
        RK4 steps per sample interval.
    known_d : bool
        The model includes the scenario's d(t).
    data : OutputErrorData
        With ``states`` (every ``x_k`` logged).
    names : tuple of str
        The estimated parameters, in the column order of theta.
    gain : callable
        ``gain(theta) -> b`` of shape (P,): b of each candidate (estimated, derived
        from the estimated parameters, or known).
    segment : int
        Sample intervals per segment.

    Returns
    -------
    callable
        ``residual(theta)`` with theta (P, k) -> r (P, N).

    Raises
    ------
    DataError
        The log does not have every state.
    """
    if data.states is None:
        raise DataError(data.description, "estimation.formulation = 'multiple-shooting' "
                        "restarts the model from the logged state at every segment, but "
                        f"{', '.join(data.assumed_zero)} not logged; log every x_k or use "
                        "output-error")
    f_cols = {k: names.index(k) for k in names if k != "b"}
    starts = segment_starts(len(data.t), segment)
    ends = np.append(starts[1:], len(data.t) - 1)

    def residual(theta: np.ndarray) -> np.ndarray:
        b = gain(theta)
        params = {k: theta[:, j] for k, j in f_cols.items()}
        out = np.zeros((len(theta), len(data.t)))
        for first, last in zip(starts, ends):
            rows = slice(first, last + 1)
            x = integrator.run(params, b, data.t[rows], data.u[rows], data.states[first],
                               substeps=substeps, disturbance=known_d)
            with np.errstate(all="ignore"):
                out[:, first + 1:last + 1] = data.y[None, first + 1:last + 1] - x[:, 1:, 0]
        return out

    return residual
