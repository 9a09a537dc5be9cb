"""Local least squares on J (Eq. 10) and the profile of J along one parameter.

Both serve :mod:`smcde.estimation.diagnostics`: :func:`refine` polishes a candidate
(SciPy's ``least_squares``, trust-region reflective, inside the bounds), and
:func:`profile_interval` walks one parameter away from the estimate, re-fitting the
others at each step, until SSR = 2 J crosses a threshold: the likelihood-ratio (profile)
confidence interval, which holds where the linearisation behind the Jacobian interval
does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .criterion import Criterion

__all__ = ["LocalFit", "refine", "profile_interval", "BIG_RESIDUAL", "PROFILE_STEPS"]

#: What a non-finite residual (a model that diverged) is replaced by for least squares.
BIG_RESIDUAL = 1e50
#: Multiples of the first step tried along a parameter (then the bound).
PROFILE_STEPS = (0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 13.0, 21.0, 34.0, 55.0, 89.0)


@dataclass(frozen=True)
class LocalFit:
    """A local least-squares fit: ``x`` (k,), ``ssr`` = 2 J, ``nfev`` member evaluations."""

    x: np.ndarray
    ssr: float
    nfev: int


def _ssr(crit: Criterion, rows: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        r = crit.residual(np.atleast_2d(rows))
        value = np.sum(r * r, axis=1)
    return np.where(np.isfinite(value), value, np.inf)


def refine(crit: Criterion, start: np.ndarray, *, free: np.ndarray | None = None,
           max_nfev: int = 40) -> LocalFit:
    """Least squares from ``start`` over the parameters ``free`` (mask, default all),
    the others held; bounded by the box of ``crit``.

    Returns the better of ``start`` and the end point (never worse than ``start``).
    """
    from scipy.optimize import least_squares

    start = np.asarray(start, dtype=float)
    free = np.ones(len(start), bool) if free is None else np.asarray(free, bool)
    lower, upper = crit.lower[free], crit.upper[free]
    width = upper - lower
    step = 1e-6 * width
    count = [0]

    def full(z: np.ndarray) -> np.ndarray:
        rows = np.repeat(start[None, :], len(z), axis=0)
        rows[:, free] = z
        with np.errstate(all="ignore"):
            r = crit.residual(rows)
        count[0] += len(z)
        return np.nan_to_num(r, nan=BIG_RESIDUAL, posinf=BIG_RESIDUAL, neginf=-BIG_RESIDUAL)

    def fun(z: np.ndarray) -> np.ndarray:
        return full(z[None, :])[0]

    def jac(z: np.ndarray) -> np.ndarray:
        # one-sided inside the box, central where both sides fit: one vectorised call
        plus = np.minimum(z + step, upper)
        minus = np.maximum(z - step, lower)
        rows = np.concatenate([np.where(np.eye(len(z), dtype=bool), plus, z),
                               np.where(np.eye(len(z), dtype=bool), minus, z)])
        r = full(rows)
        k = len(z)
        return ((r[:k] - r[k:]) / (plus - minus)[:, None]).T

    z0 = np.clip(start[free], lower, upper)
    base = float(_ssr(crit, start[None, :])[0])
    with np.errstate(all="ignore"):
        fit = least_squares(fun, z0, jac=jac, bounds=(lower, upper), x_scale=width,
                            method="trf", max_nfev=max_nfev, xtol=1e-12, ftol=1e-12,
                            gtol=1e-12)
    x = start.copy()
    x[free] = fit.x
    ssr = float(_ssr(crit, x[None, :])[0])
    count[0] += 2
    if not ssr < base:
        return LocalFit(start.copy(), base, count[0])
    return LocalFit(x, ssr, count[0])


def profile_interval(crit: Criterion, x: np.ndarray, j: int, threshold: float,
                     first_step: float) -> tuple[tuple[float, float], tuple[bool, bool],
                                                 LocalFit | None]:
    """The interval of parameter ``j`` where the profile SSR stays <= ``threshold``.

    Parameters
    ----------
    crit : Criterion
    x : ndarray, shape (k,)
        The estimate (the profile's minimum).
    j : int
        Which parameter.
    threshold : float
        SSR bound of the interval (SSR_min (1 + t^2 / dof) for 95 %).
    first_step : float
        Steps tried are :data:`PROFILE_STEPS` times this, then the bound.

    Returns
    -------
    (lo, hi) : tuple of float
        The crossings, interpolated linearly in sqrt(SSR - SSR(x)) (exact for a
        parabola) between the last point inside and the first outside; a bound where
        the profile never crosses.
    (open_lo, open_hi) : tuple of bool
        True where the profile stayed below the threshold up to the bound.
    lowest : LocalFit or None
        The profile point with the lowest SSR if it is below SSR at ``x``, else None.
    """
    k = len(x)
    free = np.arange(k) != j
    ends, opened = [], []
    base = float(_ssr(crit, x[None, :])[0])
    lowest: LocalFit | None = None
    for sign, bound in ((-1.0, crit.lower[j]), (1.0, crit.upper[j])):
        previous, previous_ssr, current = float(x[j]), base, x.copy()
        crossed = None
        offsets = [m * first_step for m in PROFILE_STEPS if m * first_step < abs(bound - x[j])]
        for value in [x[j] + sign * o for o in offsets] + [float(bound)]:
            current = current.copy()
            current[j] = value
            if k > 1:
                fit = refine(crit, current, free=free, max_nfev=20)
                current, ssr = fit.x, fit.ssr
            else:
                ssr = float(_ssr(crit, current[None, :])[0])
            if ssr < base and (lowest is None or ssr < lowest.ssr):
                lowest = LocalFit(current.copy(), ssr, 0)
            if ssr > threshold:
                # linear in sqrt(SSR - SSR(x)): exact where the profile is a parabola
                rise = np.sqrt(max(previous_ssr - base, 0.0))
                share = ((np.sqrt(threshold - base) - rise) / (np.sqrt(ssr - base) - rise)
                         if np.isfinite(ssr) else 0.0)
                crossed = previous + float(np.clip(share, 0.0, 1.0)) * (value - previous)
                break
            previous, previous_ssr = value, ssr
        ends.append(float(bound) if crossed is None else crossed)
        opened.append(crossed is None)
    return (ends[0], ends[1]), (opened[0], opened[1]), lowest
