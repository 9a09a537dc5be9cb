"""How many RK4 steps a hold interval needs: the stiffness of the plant (Eq. 1).

Between samples the plant x_i' = x_{i+1}, x_n' = f(x, t) + b u + d(t) runs open
loop under a held u, so the explicit RK4 steps see the Jacobian of the plant
alone: the companion matrix whose last row is df/dx. Its spectral radius rho
(evaluated along the reference, x = (y_d, ..., y_d^(n-1)), and at x0) sets the
step: RK4 is stable for h rho up to about 2.785 on the negative real axis, and its
error in a mode lambda is about (h lambda)^5 / 120 per step.

``simulation.substeps = "auto"`` (the default) takes the smallest S with
h rho <= :data:`AUTO_TARGET` (0.25: a local error about 8e-6 of the fastest mode
per step), at most :data:`MAX_SUBSTEPS`; beyond that the scenario is refused. An
explicit S with h rho > :data:`EXPLICIT_LIMIT` (1.0: RK4's error in the fastest
mode is then near 1 % per step, and unstable past 2.785) is refused too, unless
``simulation.allow_unstable_step = true``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import Finding, ScenarioError
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, state_gradient, state_symbols

__all__ = ["Stiffness", "spectral_radius", "choose_substeps", "AUTO_TARGET",
           "EXPLICIT_LIMIT", "MAX_SUBSTEPS", "RK4_STABILITY"]

#: h rho that ``"auto"`` keeps to (accuracy, not only stability).
AUTO_TARGET = 0.25
#: Largest h rho accepted for an explicit ``simulation.substeps``.
EXPLICIT_LIMIT = 1.0
#: RK4's stability limit on the negative real axis.
RK4_STABILITY = 2.785
#: Most RK4 steps per sample.
MAX_SUBSTEPS = 1000
#: Points along the run where the Jacobian is evaluated (plus x0 at t = 0).
POINTS = 200


@dataclass(frozen=True)
class Stiffness:
    """The plant's fastest mode and the RK4 steps chosen for it.

    Attributes
    ----------
    spectral_radius : float
        Largest |eigenvalue| of the plant's Jacobian found along the reference and at x0.
    at_time : float
        Where it was found (t, seconds).
    substeps : int
        S, RK4 steps per hold interval.
    step_product : float
        h rho with h = Ts / S.
    chosen : str
        ``"auto"`` or ``"given"``.
    """

    spectral_radius: float
    at_time: float
    substeps: int
    step_product: float
    chosen: str


def spectral_radius(f: sp.Expr, order: int, yd: np.ndarray, t: np.ndarray,
                    x0: np.ndarray) -> tuple[float, float]:
    """Largest |eigenvalue| of the companion Jacobian of Eq. 1, and the time it occurs.

    Parameters
    ----------
    f : sympy.Expr
        f(x, t) with the true parameter values.
    order : int
    yd : ndarray, shape (N, n + 1)
        The reference and its derivatives on the sample grid.
    t : ndarray, shape (N,)
    x0 : ndarray, shape (n,)

    Examples
    --------
    >>> x2 = state_symbols(2)[1]
    >>> spectral_radius(-2800 * x2, 2, np.zeros((3, 3)), np.arange(3.0), np.zeros(2))
    (2800.0, 0.0)
    """
    states = state_symbols(order)
    grads = [state_gradient(f, s) for s in states]
    if all(g == 0 for g in grads):
        return 0.0, 0.0
    pick = np.unique(np.linspace(0, len(t) - 1, min(POINTS, len(t))).astype(int))
    points = np.vstack([x0[None, :], yd[pick, :order]])
    times = np.concatenate([[0.0], t[pick]])
    fn = numpy_function(tuple(grads), (*states, T))
    with np.errstate(all="ignore"):
        rows = [np.broadcast_to(np.asarray(g, dtype=float), times.shape)
                for g in fn(*points.T, times)]
    jac = np.zeros((len(times), order, order))
    jac[:, np.arange(order - 1), np.arange(1, order)] = 1.0
    jac[:, order - 1, :] = np.column_stack(rows)
    finite = np.all(np.isfinite(jac.reshape(len(times), -1)), axis=1)
    if not finite.any():
        return 0.0, 0.0
    radius = np.max(np.abs(np.linalg.eigvals(jac[finite])), axis=1)
    k = int(np.argmax(radius))
    return float(radius[k]), float(times[finite][k])


def choose_substeps(given: int | str, sample_time: float, radius: float, at_time: float, *,
                    allow_unstable: bool = False) -> Stiffness:
    """S for ``simulation.substeps`` (``"auto"`` or an integer), checked against rho.

    Raises
    ------
    ScenarioError
        ``"auto"`` would need more than :data:`MAX_SUBSTEPS`, or an explicit S gives
        h rho > :data:`EXPLICIT_LIMIT` (and ``allow_unstable`` is false); the message
        names ``simulation.substeps``, rho and the step that is needed.

    Examples
    --------
    >>> choose_substeps("auto", 1e-3, 2800.0, 0.0).substeps
    12
    """
    need = max(1, math.ceil(radius * sample_time / AUTO_TARGET - 1e-12))
    where = (f"the plant is stiff: its Jacobian has a spectral radius rho = {radius:.4g} "
             f"1/s (at t = {at_time:g} s)")
    if given == "auto":
        if need > MAX_SUBSTEPS:
            raise ScenarioError(Finding("simulation.substeps", (
                f"= 'auto' cannot integrate this plant: {where}, so RK4 needs h <= "
                f"{AUTO_TARGET / radius:.3g} s, i.e. {need} steps per sample_time = "
                f"{sample_time:g} s, more than {MAX_SUBSTEPS}; reduce simulation.sample_time "
                "or check plant.f")))
        return Stiffness(radius, at_time, need, radius * sample_time / need, "auto")
    product = radius * sample_time / int(given)
    if product > EXPLICIT_LIMIT and not allow_unstable:
        stable = "unstable" if product > RK4_STABILITY else "inaccurate"
        raise ScenarioError(Finding("simulation.substeps", (
            f"= {given} is too small: {where}; h rho = {product:.3g} > {EXPLICIT_LIMIT:g} "
            f"makes RK4 {stable} for it (h = {sample_time / int(given):.3g} s); use "
            f"substeps = {need} or \"auto\", or set simulation.allow_unstable_step = true")))
    return Stiffness(radius, at_time, int(given), product, "given")
