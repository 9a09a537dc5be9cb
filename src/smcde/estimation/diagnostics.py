"""Does an estimate know its limits? Checks of the minimum DE returned.

DE stops after G generations wherever its best member is; on a J with narrow
valleys (output error of an open-loop unstable plant) that can be far from the
minimum while r2 still looks good. After the optimiser, :func:`search` checks the
result on the same J, with numbers computed in the run:

* J linear in theta: the bounded least-squares solution (SciPy's ``lsq_linear``)
  is the exact minimiser in the box; DE's estimate is compared with it and
  replaced when it lies outside its 95 % region.
* otherwise: a slice of J through the estimate along each parameter
  (:data:`SLICE_POINTS` points over its box), then local least squares
  (:func:`smcde.estimation.profile.refine`) from DE's best, from the lowest slice
  point and from :data:`RESTARTS` random points of the box. The lowest SSR = 2 J
  found is SSR_min. DE's estimate is replaced by that point when SSR_DE lies above
  the 95 % joint region of the minimum, SSR_min (1 + k F_{k,dof} / dof) (a
  warning says so); minima of other refinements inside that region but more than
  :data:`DISTINCT` of the box away mean the data do not determine the parameters.

:func:`intervals` then computes the profile interval of each parameter
(likelihood ratio: SSR <= SSR_min (1 + t^2 / dof)) and uses it, widened to hold the
Jacobian's, when the Jacobian's is not finite or the profile reaches more than
:data:`PROFILE_WIDER` times farther on a side; a profile that stays below the
threshold across the whole box means the parameter is not determined.
:func:`unstable_growth` measures how far the model is open-loop unstable along the
data, to suggest multiple shooting.

All SSR comparisons add a floor N (1e-8 range(y))^2, so that rounding in a
noise-free fit does not count as a better minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import Plant
from ..model.stiffness import state_gradient
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, state_symbols
from .criterion import Criterion
from .profile import LocalFit, profile_interval, refine

__all__ = ["Search", "search", "intervals", "unstable_growth", "ssr_floor", "region", "RESTARTS",
           "SLICE_POINTS", "DISTINCT", "PROFILE_WIDER", "GROWTH_WARNING"]

#: Random starting points of the local refinements (besides DE's best and the slices).
RESTARTS = 3
#: Points of each slice of J along one parameter.
SLICE_POINTS = 41
#: Two minima farther apart than this fraction of the box width are distinct.
DISTINCT = 1e-2
#: The profile interval is used when it reaches this many times farther than the
#: Jacobian's on a side.
PROFILE_WIDER = 1.5
#: A model that amplifies an error by more than this along the data is "unstable".
GROWTH_WARNING = 1e3


@dataclass(frozen=True)
class Search:
    """What :func:`search` found.

    Attributes
    ----------
    x : ndarray, shape (k,)
        The estimate: DE's, or the refined minimum when DE's lies outside its region.
    ssr : float
        2 J at ``x``.
    replaced : bool
        True when ``x`` is not DE's.
    minima : tuple of LocalFit
        The refinements' end points (best first).
    nfev : int
        Member evaluations spent by the checks.
    warnings : tuple of str
    determined : bool
        False when distinct minima fit equally well.
    """

    x: np.ndarray
    ssr: float
    replaced: bool
    minima: tuple[LocalFit, ...]
    nfev: int
    warnings: tuple[str, ...]
    determined: bool


def ssr_floor(crit: Criterion) -> float:
    """N (1e-8 range(y))^2: SSR differences below it are rounding."""
    y = np.asarray(crit.measured, dtype=float)
    scale = float(np.ptp(y)) or float(np.max(np.abs(y), initial=0.0)) or 1.0
    return len(y) * (1e-8 * scale) ** 2


def region(ssr: float, k: int, dof: int, floor: float) -> float:
    """SSR bound of the 95 % joint region around a minimum with this SSR:
    ssr (1 + k F_{0.95}(k, dof) / dof) + floor."""
    from scipy import stats

    factor = k * float(stats.f.ppf(0.95, k, dof)) / dof if dof > 0 else np.inf
    return ssr * (1.0 + factor) + floor


def _shown(crit: Criterion, x: np.ndarray) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in zip(crit.names, x))


def search(crit: Criterion, x: np.ndarray, dof: int, rng: np.random.Generator,
           label: str) -> Search:
    """Check that ``x`` (the optimiser's best) is the minimum of J; see the module notes.

    Parameters
    ----------
    crit : Criterion
    x : ndarray, shape (k,)
    dof : int
        Degrees of freedom of the residuals.
    rng : Generator
        Draws the random restarts.
    label : str
        Who found ``x`` (``"DE (200 generations, NP = 50)"``), for the warnings.
    """
    x = np.asarray(x, dtype=float)
    k, floor = len(x), ssr_floor(crit)
    ssr_x = float(np.sum(crit.residual(x[None, :])[0] ** 2))
    if crit.linear:
        from scipy.optimize import lsq_linear

        theta = lsq_linear(crit.regressors, crit.target - crit.offset,
                           bounds=(crit.lower, crit.upper), method="bvls").x
        fits = [LocalFit(theta, float(np.sum(crit.residual(theta[None, :])[0] ** 2)), 1)]
        nfev = 1
    else:
        width = crit.upper - crit.lower
        grid = np.linspace(0.0, 1.0, SLICE_POINTS)
        rows = np.repeat(x[None, :], k * SLICE_POINTS, axis=0)
        for j in range(k):
            rows[j * SLICE_POINTS:(j + 1) * SLICE_POINTS, j] = crit.lower[j] + grid * width[j]
        with np.errstate(all="ignore"):
            slices = np.sum(crit.residual(rows) ** 2, axis=1)
        slices = np.where(np.isfinite(slices), slices, np.inf)
        starts = [x]
        if np.min(slices) < ssr_x:
            starts.append(rows[int(np.argmin(slices))])
        starts += list(crit.lower + rng.random((RESTARTS, k)) * width)
        fits = [refine(crit, s) for s in starts]
        nfev = len(rows) + sum(f.nfev for f in fits)
    fits.sort(key=lambda f: f.ssr)
    best = fits[0]
    bound = region(best.ssr, k, dof, floor)
    warnings, determined, out_x, out_ssr = [], True, x, ssr_x
    if ssr_x > bound:
        out_x, out_ssr = best.x, best.ssr
        how = "least squares (J is linear in theta)" if crit.linear else "local least squares"
        warnings.append(
            f"{label} stopped at J = {ssr_x / 2:.4g} ({_shown(crit, x)}), outside the 95 % "
            f"region of the minimum found by {how}: J = {best.ssr / 2:.4g} "
            f"({_shown(crit, best.x)}), {ssr_x / max(best.ssr, floor):.3g} times lower; the "
            "estimate is that point; raise estimation.generations or estimation.population "
            "for DE to find it")
    width = crit.upper - crit.lower
    rivals = [f for f in fits[1:] if f.ssr <= bound and
              np.any(np.abs(f.x - best.x) > DISTINCT * width)]
    if rivals:
        determined = False
        other = rivals[0]
        warnings.append(
            f"J has distinct minima that fit these data equally well (inside the 95 % region "
            f"SSR <= {bound:.4g}): J = {best.ssr / 2:.4g} at {_shown(crit, best.x)} and J = "
            f"{other.ssr / 2:.4g} at {_shown(crit, other.x)} ({len(rivals) + 1} of "
            f"{len(fits)} local refinements); the parameters are not determined by these data")
    return Search(x=np.asarray(out_x, dtype=float), ssr=float(out_ssr),
                  replaced=out_x is not x, minima=tuple(fits), nfev=int(nfev),
                  warnings=tuple(warnings), determined=determined)


def intervals(crit: Criterion, x: np.ndarray, ssr: float, ci95: np.ndarray, dof: int,
              jac: np.ndarray) -> tuple[np.ndarray, tuple[str, ...], list[str], bool,
                                        LocalFit | None]:
    """95 % intervals: the Jacobian's, or the profile's where that is not trustworthy.

    The Jacobian interval is trusted for parameter j when the slice of SSR at
    x +- half e_j (half: the Jacobian half-width) is within a factor
    :data:`PROFILE_WIDER` ^ 2 of the Gauss-Newton prediction SSR + |J_r e_j|^2 half^2
    on both sides (one vectorised evaluation); otherwise, or when half is not finite,
    the profile of j is walked and its interval used where it reaches farther.

    Parameters
    ----------
    crit : Criterion
    x : ndarray, shape (k,)
    ssr : float
        2 J at ``x``.
    ci95 : ndarray, shape (k, 2)
        The Jacobian intervals.
    dof : int
    jac : ndarray, shape (N, k)
        d r / d theta at ``x``.

    Returns
    -------
    ci95 : ndarray, shape (k, 2)
    methods : tuple of str
        ``"jacobian"`` or ``"profile"`` per parameter.
    warnings : list of str
    determined : bool
        False when a profile stays inside the threshold over the whole box.
    lower : LocalFit or None
        A profile point with a lower SSR than ``x`` (the estimate is then not the minimum).
    """
    from scipy import stats

    ci95 = np.array(ci95, dtype=float)
    k = len(x)
    if crit.linear or dof <= 0:  # the linearisation is exact for a linear J
        return ci95, ("jacobian",) * k, [], True, None
    threshold = ssr * (1.0 + float(stats.t.ppf(0.975, dof)) ** 2 / dof)
    half = (ci95[:, 1] - ci95[:, 0]) / 2
    suspect = ~np.isfinite(half) | ~(half > 0)
    if not suspect.all():
        shift = np.where(suspect, 0.0, half)
        rows = np.concatenate([x + np.diag(shift), x - np.diag(shift)])
        with np.errstate(all="ignore"):
            actual = np.sum(crit.residual(rows) ** 2, axis=1)
            predicted = ssr + np.sum(jac ** 2, axis=0) * shift ** 2
            ratio = actual / np.tile(predicted, 2)
        bad = ~((ratio >= PROFILE_WIDER ** -2) & (ratio <= PROFILE_WIDER ** 2))
        suspect |= bad[:k] | bad[k:]
    methods, warnings, determined, lowest = [], [], True, None
    for j, name in enumerate(crit.names):
        if not suspect[j]:
            methods.append("jacobian")
            continue
        width = crit.upper[j] - crit.lower[j]
        step = half[j] if np.isfinite(half[j]) and half[j] > 0 else 1e-3 * width
        (lo, hi), (open_lo, open_hi), low = profile_interval(crit, x, j, threshold, step)
        if low is not None and (lowest is None or low.ssr < lowest.ssr):
            lowest = low
        if np.isfinite(half[j]) and max(x[j] - lo, hi - x[j]) <= PROFILE_WIDER * half[j]:
            methods.append("jacobian")
        else:
            methods.append("profile")
            jac_lo, jac_hi = ci95[j] if np.isfinite(half[j]) else (lo, hi)
            ci95[j] = (min(lo, jac_lo), max(hi, jac_hi))
        if open_lo and open_hi:
            determined = False
            warnings.append(f"{name}: J stays within the 95 % threshold SSR <= {threshold:.4g} "
                            f"over its whole bounds [{crit.lower[j]:g}, {crit.upper[j]:g}] "
                            f"(profile, the other parameters re-fitted): the data do not "
                            f"determine {name}")
        elif open_lo or open_hi:
            bound = crit.lower[j] if open_lo else crit.upper[j]
            warnings.append(f"{name}: the 95 % profile interval reaches the bound {bound:g} "
                            f"(ci95 [{ci95[j, 0]:.6g}, {ci95[j, 1]:.6g}]): the bounds, not the "
                            "data, limit it")
    return ci95, tuple(methods), warnings, determined, lowest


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
