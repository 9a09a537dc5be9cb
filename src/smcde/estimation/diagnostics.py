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
  point, from the local minima of each slice that lie inside the estimate's region
  but away from it (:data:`SLICE_MINIMA` per parameter: another valley as deep), and
  from :data:`RESTARTS` random points of the box. The lowest SSR = 2 J
  found is SSR_min. DE's estimate is replaced by that point when SSR_DE lies above
  the 95 % joint region of the minimum, SSR_min (1 + k F_{k,dof} / dof) (a note
  says so when the estimate then passes every check, a warning when it does not:
  the minimum found is then the estimate, and DE's stop alone is no reason to
  distrust it); minima of other refinements inside that region but more than
  :data:`DISTINCT` of the box away mean the data do not determine the parameters.

:func:`intervals` then computes the profile interval of each parameter
(likelihood ratio: SSR <= SSR_min (1 + t^2 / dof)) and uses it, widened to hold the
Jacobian's, when the Jacobian's is not finite or the profile reaches more than
:data:`PROFILE_WIDER` times farther on a side; a profile that stays below the
threshold across the whole box means the parameter is not determined.
:func:`check_minimum` runs :func:`search` and measures how far the model is
open-loop unstable along the data (:mod:`smcde.estimation.instability`), to
suggest multiple shooting.

All SSR comparisons add a floor N (1e-8 range(y))^2, so that rounding in a
noise-free fit does not count as a better minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import Plant
from .criterion import Criterion
from .identification import EquationErrorData, OutputErrorData
from .instability import GROWTH_WARNING, growth_along
from .profile import LocalFit, profile_interval, refine

__all__ = ["Checks", "Search", "advice", "check_minimum", "search", "intervals", "ssr_floor",
           "region", "RESTARTS", "SLICE_POINTS", "SLICE_MINIMA", "DISTINCT", "PROFILE_WIDER"]

#: Random starting points of the local refinements (besides DE's best and the slices).
RESTARTS = 3
#: Points of each slice of J along one parameter.
SLICE_POINTS = 41
#: Local minima of each slice (away from the estimate, inside its region) refined too.
SLICE_MINIMA = 2
#: Two minima farther apart than this fraction of the box width are distinct.
DISTINCT = 1e-2
#: The profile interval is used when it reaches this many times farther than the
#: Jacobian's on a side.
PROFILE_WIDER = 1.5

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
    replacement : str
        When ``replaced``, the sentence that says so with both J (a note when the
        estimate passes every check, a warning otherwise); else "".
    """

    x: np.ndarray
    ssr: float
    replaced: bool
    minima: tuple[LocalFit, ...]
    nfev: int
    warnings: tuple[str, ...]
    determined: bool
    replacement: str = ""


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
           label: str, chunk: int = 50) -> Search:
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
    chunk : int
        Most parameter sets evaluated in one call (the population: the memory of one
        generation is the memory the run was checked for).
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
            slices = np.concatenate([np.sum(crit.residual(rows[i:i + chunk]) ** 2, axis=1)
                                     for i in range(0, len(rows), max(chunk, 1))])
        slices = np.where(np.isfinite(slices), slices, np.inf)
        starts = [x]
        if np.min(slices) < ssr_x:
            starts.append(rows[int(np.argmin(slices))])
        deep = region(ssr_x, k, dof, floor)
        for j in range(k):
            part = slices[j * SLICE_POINTS:(j + 1) * SLICE_POINTS]
            inner = np.flatnonzero((part[1:-1] <= part[:-2]) & (part[1:-1] <= part[2:])) + 1
            ends = [i for i in (0, SLICE_POINTS - 1) if part[i] < part[1 if i == 0 else i - 1]]
            valleys = [i for i in sorted([*inner, *ends], key=lambda i: part[i])
                       if part[i] <= deep and
                       abs(rows[j * SLICE_POINTS + i, j] - x[j]) > DISTINCT * width[j]]
            starts += [rows[j * SLICE_POINTS + i] for i in valleys[:SLICE_MINIMA]]
        starts += list(crit.lower + rng.random((RESTARTS, k)) * width)
        fits = [refine(crit, s) for s in starts]
        nfev = len(rows) + sum(f.nfev for f in fits)
    fits.sort(key=lambda f: f.ssr)
    best = fits[0]
    bound = region(best.ssr, k, dof, floor)
    warnings, determined, out_x, out_ssr, replacement = [], True, x, ssr_x, ""
    if ssr_x > bound:
        out_x, out_ssr = best.x, best.ssr
        how = "least squares (J is linear in theta)" if crit.linear else "local least squares"
        replacement = (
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
                  warnings=tuple(warnings), determined=determined, replacement=replacement)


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


@dataclass(frozen=True)
class Checks:
    """What :func:`check_minimum` found about the optimiser's best.

    Attributes
    ----------
    x : ndarray, shape (k,)
        The estimate (the optimiser's unless ``replaced``).
    fun : float
        J at ``x``.
    replaced : bool
    determined : bool
    warnings : tuple of str
    growth, rate : float
        The model's open-loop error growth along the data and its largest real
        eigenvalue (1.0 and 0.0 for equation error).
    diagnostics : dict
        The ``diagnostics`` of estimation.json.
    replacement : str
        :attr:`Search.replacement`.
    """

    x: np.ndarray
    fun: float
    replaced: bool
    determined: bool
    warnings: tuple[str, ...]
    growth: float
    rate: float
    diagnostics: dict
    replacement: str = ""


def check_minimum(crit: Criterion, run, method: str,
                  data: EquationErrorData | OutputErrorData, plant: Plant, *,
                  segment: int, rng: np.random.Generator, chunk: int) -> Checks:
    """:func:`search` around an :class:`~smcde.estimation.optimizers.OptimizerRun`, and
    the open-loop growth of the model along the data, with the advice it calls for.

    The advice (multiple shooting for output error) is a warning when the search
    replaced the estimate or found it not determined, else left to the caller as a note.
    """
    label = (f"{method.upper()} ({run.nit} generations, {run.nfev} evaluations)"
             if method != "lstsq" else "least squares")
    k = len(crit.names)
    dof = len(crit.measured) - k - (crit.form == "output-error")
    found = search(crit, run.x, dof, rng, label, chunk)
    growth, rate = growth_along(plant, crit, found.x, data, segment)
    x, fun = (found.x, found.ssr / 2) if found.replaced else (run.x, float(run.fun))
    names = crit.names
    return Checks(
        x=np.asarray(x, dtype=float), fun=float(fun), replaced=found.replaced,
        determined=found.determined, warnings=found.warnings, growth=growth, rate=rate,
        diagnostics={
            "optimizer_x": {n: float(v) for n, v in zip(names, run.x)},
            "optimizer_fun": float(run.fun), "replaced": found.replaced,
            "minima": [{"x": {n: float(v) for n, v in zip(names, m.x)}, "fun": m.ssr / 2}
                       for m in found.minima],
            "nfev": found.nfev, "growth": growth, "max_real_eigenvalue": rate},
        replacement=found.replacement)


def advice(checks: Checks, form: str) -> str | None:
    """The sentence on an unstable model, when its growth exceeds
    :data:`~smcde.estimation.instability.GROWTH_WARNING`, else None."""
    if not checks.growth > GROWTH_WARNING:
        return None
    text = (f"the model is open-loop unstable along these data (largest real eigenvalue "
            f"{checks.rate:.3g} 1/s, an error grows by {checks.growth:.3g} over "
            f"{'one segment' if form == 'multiple-shooting' else 'the log'}): {form} J has "
            "narrow valleys where DE can stop far from the minimum")
    if form == "output-error":
        text += ("; estimation.formulation = \"multiple-shooting\" restarts the model from "
                 "the logged states and suits such a plant")
    else:
        text += "; fewer estimation.segment_samples shorten the segments"
    return text
