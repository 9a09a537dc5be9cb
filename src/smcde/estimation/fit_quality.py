"""How well an estimate fits its data, and how precisely the data determine it.

At the optimum theta_hat of J (Eq. 10) the residuals r_i = y_i - y_hat_i(theta_hat)
give

* the fit: rmse = sqrt(SSR / N), nrmse = rmse / (max y - min y) and
  r2 = 1 - SSR / SST, with SSR = sum r_i^2 = 2 J and SST = sum (y_i - mean y)^2;
  y is the logged output against the simulated one (output error) or x_n' (or Y)
  against f + b u (or b u) (equation error);
* the uncertainty, by the Gauss-Newton (linearised least-squares) covariance
  cov = sigma^2 (J_r^T J_r)^-1 with sigma^2 = SSR / dof, the Jacobian J_r of the
  residuals by central differences (step :data:`STEP` times the box width of each
  parameter), stderr = sqrt(diag cov) and ci95 = theta_hat +- t_{0.975, dof}
  stderr (Student t), dof = N - k.

  Output error starts the model from x_1(0) = y_0, a noisy sample like the others:
  its error e_0 shifts every y_hat_i by g_i e_0 (g = d y_hat / d x_1(0)), which
  biases theta_hat by A g e_0 with A = (J_r^T J_r)^-1 J_r^T. So the covariance
  there is sigma^2 (A A^T + (A g)(A g)^T), and dof = N - 1 - k (r_0 = 0 by
  construction). Without the second term the interval of a closed-loop liu-motor
  log with noise on y missed the true b in 10 of 12 noise seeds.

  Both assume independent, equal-variance errors on y and a model that is right;
  correlated errors (an unmodelled disturbance, x_2(0) not logged) make the
  interval too narrow, and r2 is the first thing to look at.

:func:`likely_causes` names what usually makes a fit bad: units of t or y, the
bounds, initial states not logged, a disturbance left out of the model.
:func:`milliseconds_evidence` tells when t of a log is most likely in milliseconds:
its median step is at least 1 and longer than explicit RK4 could take through the
plant's fastest mode in one step (step rho > 2.785; no real log samples a plant
that coarsely, a log in ms of one sampled at 1 kHz does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.plant import Plant
from ..model.stiffness import RK4_STABILITY, spectral_radius
from .criterion import Criterion
from .identification import EquationErrorData, OutputErrorData

__all__ = ["FitQuality", "fit_quality", "jacobian", "likely_causes", "milliseconds_evidence",
           "unidentifiable", "condition_number", "noise_explains", "CONDITION_LIMIT", "FLAT",
           "MILLISECONDS_STEP", "NOISE_LEVEL", "R2_WARNING", "STEP", "UNCERTAINTY_METHOD"]

#: A fit with r2 below this gets a WARNING.
R2_WARNING = 0.9
#: Central-difference step of the Jacobian, as a fraction of each parameter's box width.
STEP = 1e-5
#: A median sample step of t at least this (s) is reported as t in milliseconds.
MILLISECONDS_STEP = 1.0
#: How ``uncertainty`` is computed (the ``uncertainty_method`` of estimation.json).
UNCERTAINTY_METHOD = "jacobian"
#: Largest condition number of the scaled Jacobian of the residuals: 1/sqrt(eps).
#: Above it (J_r^T J_r), whose condition is its square, exceeds 1/eps, and the
#: Gauss-Newton covariance has no correct digit.
CONDITION_LIMIT = 1.0 / np.sqrt(np.finfo(float).eps)
#: A residual is "at the noise level" when SSR / sigma^2 lies below the chi-square
#: (dof) quantile at this probability (what white noise of std sigma gives 99.5 % of
#: the time).
NOISE_LEVEL = 0.995


def condition_number(jac: np.ndarray, widths: np.ndarray) -> float:
    """Condition number of d r / d theta with each column scaled by its box width.

    The scaling makes it independent of the parameters' units; +inf when a column
    is zero (the parameter does not move the residuals) or not finite.

    Examples
    --------
    >>> import numpy as np
    >>> float(condition_number(np.array([[1.0, 0.0], [0.0, 1e-3]]), np.array([1.0, 1.0])))
    1000.0
    """
    scaled = np.asarray(jac, dtype=float) * np.asarray(widths, dtype=float)[None, :]
    if scaled.size == 0 or not np.all(np.isfinite(scaled)):
        return float("inf")
    s = np.linalg.svd(scaled, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def noise_explains(ssr: float, sigma: float | None, dof: int) -> bool:
    """True when a residual of this SSR is what noise of std ``sigma`` leaves.

    SSR / sigma^2 (chi-square with ``dof`` degrees of freedom for a right model) at
    most its :data:`NOISE_LEVEL` quantile. False when ``sigma`` is None (the noise
    level is not known) or not positive.

    Examples
    --------
    >>> noise_explains(100 * 0.05 ** 2, 0.05, 99), noise_explains(100 * 0.2 ** 2, 0.05, 99)
    (True, False)
    """
    if sigma is None or not sigma > 0 or dof <= 0 or not np.isfinite(ssr):
        return False
    from scipy import stats

    return bool(ssr <= sigma ** 2 * float(stats.chi2.ppf(NOISE_LEVEL, dof)))


@dataclass(frozen=True)
class FitQuality:
    """The fit at the optimum and the parameters' standard errors.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times of the data (s).
    measured, predicted : ndarray, shape (N,)
        y_i and the model's y_hat_i at the estimate.
    rmse, nrmse, r2 : float
        Root-mean-square residual, the same over the range of y, and the coefficient
        of determination (NaN where y is constant).
    stderr : ndarray, shape (k,)
        Standard error of each parameter (+inf if the data do not determine it,
        NaN if N <= k or the Jacobian is not finite).
    ci95 : ndarray, shape (k, 2)
        95 % confidence interval of each parameter.
    dof : int
        Degrees of freedom of sigma^2: N - k (equation error), N - 1 - k (output error).
    """

    t: NDArray[np.float64]
    measured: NDArray[np.float64]
    predicted: NDArray[np.float64]
    rmse: float
    nrmse: float
    r2: float
    stderr: NDArray[np.float64]
    ci95: NDArray[np.float64]
    dof: int

    def fit(self) -> dict[str, float]:
        """``{"rmse", "nrmse", "r2"}``, the ``fit`` of estimation.json."""
        return {"rmse": self.rmse, "nrmse": self.nrmse, "r2": self.r2}

    def uncertainty(self, names: tuple[str, ...]) -> dict[str, dict]:
        """``{name: {"stderr", "ci95": [lo, hi]}}``, the ``uncertainty`` of estimation.json."""
        return {k: {"stderr": float(s), "ci95": [float(lo), float(hi)]}
                for k, s, (lo, hi) in zip(names, self.stderr, self.ci95)}


def jacobian(crit: Criterion, theta: np.ndarray) -> np.ndarray:
    """d r_i / d theta_j at ``theta`` by central differences, shape (N, k).

    The step of parameter j is :data:`STEP` (x_j^U - x_j^L); all 2 k shifted
    parameter sets go through the criterion's residual function in one call.
    """
    theta = np.asarray(theta, dtype=float)
    steps = STEP * (crit.upper - crit.lower)
    shifted = np.concatenate([theta + np.diag(steps), theta - np.diag(steps)])
    with np.errstate(all="ignore"):
        r = crit.residual(shifted)
        k = len(theta)
        return ((r[:k] - r[k:]) / (2 * steps[:, None])).T


#: A parameter whose whole box moves the model output by less than this fraction of
#: the measured signal's range cannot be identified from the data.
FLAT = 1e-9


def unidentifiable(crit: Criterion, theta: np.ndarray, measured: np.ndarray
                   ) -> list[tuple[str, float, float]]:
    """Parameters the data do not determine: J is flat in them around the estimate.

    For each parameter, the largest change of the model output over its whole box
    (|d y_hat / d theta_j| x box width, from :func:`jacobian`) is compared with the
    range of the measured signal; below :data:`FLAT` of it the parameter is returned
    as (name, change, range).
    """
    jac = jacobian(crit, theta)
    scale = float(np.ptp(measured)) if np.ptp(measured) > 0 else float(np.max(np.abs(measured)))
    out = []
    for j, name in enumerate(crit.names):
        with np.errstate(all="ignore"):
            change = float(np.max(np.abs(jac[:, j]))) * float(crit.upper[j] - crit.lower[j])
        if not change > FLAT * max(scale, np.finfo(float).tiny):
            out.append((name, change, scale))
    return out


def fit_quality(crit: Criterion, theta: np.ndarray, t: np.ndarray) -> FitQuality:
    """Fit (rmse, nrmse, r2) and Gauss-Newton uncertainty of an estimate.

    Parameters
    ----------
    crit : Criterion
        A sum-of-squares criterion (with ``residual``).
    theta : ndarray, shape (k,)
        The estimate, in the order of ``crit.names``.
    t : ndarray, shape (N,)
        Sample times, for the figure.

    Returns
    -------
    FitQuality

    References
    ----------
    Eq. 10 (J = SSR / 2).

    Examples
    --------
    >>> import numpy as np, smcde
    >>> from smcde.estimation.criterion import build_criterion
    >>> from smcde.estimation.identification import run_experiment
    >>> sc = smcde.load_scenario("paper-motor").with_values({"estimation.noise": 0.05})
    >>> data = run_experiment(sc)
    >>> crit = build_criterion(sc, data)
    >>> theta = np.linalg.lstsq(crit.regressors, crit.target, rcond=None)[0]
    >>> q = fit_quality(crit, theta, data.t)
    >>> bool(q.r2 > 0.99), bool(q.ci95[0, 0] < 23.0 < q.ci95[0, 1])
    (True, True)
    """
    theta = np.asarray(theta, dtype=float)
    measured, predicted = crit.residuals(theta)
    residual = measured - predicted
    count, k = len(measured), len(theta)
    with np.errstate(all="ignore"):
        ssr = float(np.sum(residual**2))
        sst = float(np.sum((measured - np.mean(measured))**2))
        span = float(np.ptp(measured))
        rmse = float(np.sqrt(ssr / count))
        nrmse = rmse / span if span > 0 else float("nan")
        r2 = 1.0 - ssr / sst if sst > 0 else float("nan")
    start = _start_sensitivity(crit, theta)
    dof = count - k - (start is not None)
    stderr = _stderr(jacobian(crit, theta), start, ssr, dof)
    with np.errstate(invalid="ignore"):
        from scipy import stats  # here: importing scipy.stats costs 0.3 s at start-up

        half = (stats.t.ppf(0.975, dof) if dof > 0 else np.nan) * stderr
    return FitQuality(t=np.asarray(t, dtype=float), measured=measured, predicted=predicted,
                      rmse=rmse, nrmse=nrmse, r2=r2, stderr=stderr,
                      ci95=np.column_stack([theta - half, theta + half]), dof=dof)


def _start_sensitivity(crit: Criterion, theta: np.ndarray) -> np.ndarray | None:
    """d r / d x_1(0) at the logged y_0 (central differences), or None (equation error)."""
    if crit.residual_from_start is None:
        return None
    y0 = float(crit.measured[0])
    step = STEP * max(float(np.ptp(crit.measured)), abs(y0), 1e-300)
    rows = np.repeat(np.asarray(theta, dtype=float)[None, :], 2, axis=0)
    with np.errstate(all="ignore"):
        r = crit.residual_from_start(rows, np.array([y0 + step, y0 - step]))
        return (r[0] - r[1]) / (2 * step)


def _stderr(jac: np.ndarray, start: np.ndarray | None, ssr: float, dof: int) -> np.ndarray:
    """sqrt(diag(sigma^2 (A A^T + A g g^T A^T))), A = (J^T J)^-1 J^T through the SVD of J
    (no normal equations formed); the g term only for a start sensitivity g."""
    k = jac.shape[1]
    if dof <= 0 or not np.all(np.isfinite(jac)) or not np.isfinite(ssr) or (
            start is not None and not np.all(np.isfinite(start))):
        return np.full(k, np.nan)
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    if s[-1] <= s[0] * max(jac.shape) * np.finfo(float).eps:
        return np.full(k, np.inf)  # a direction of theta that does not change y_hat
    variance = np.sum((vt.T / s)**2, axis=1)  # diag(A A^T) = diag(V S^-2 V^T)
    if start is not None:
        variance = variance + (vt.T @ ((u.T @ start) / s))**2  # (A g)^2
    return np.sqrt(variance * (ssr / dof))


def milliseconds_evidence(data: EquationErrorData | OutputErrorData, plant: Plant
                          ) -> str | None:
    """Why t of an output-error log looks like milliseconds, or None if it does not.

    Parameters
    ----------
    data : EquationErrorData or OutputErrorData
    plant : Plant
        The model, at the scenario's parameter values.

    Returns
    -------
    str or None
        None unless the median step of t is >= :data:`MILLISECONDS_STEP` and the
        step times the spectral radius rho of the plant's Jacobian at x0 exceeds
        RK4's stability limit 2.785.

    Examples
    --------
    >>> import numpy as np, smcde
    >>> from smcde.estimation.identification import OutputErrorData
    >>> plant = Plant.from_scenario(smcde.load_scenario("liu-motor"))  # rho = a = 25
    >>> ms = OutputErrorData(t=np.arange(5.0), u=np.zeros(5), y=np.zeros(5),
    ...                      x0=np.zeros(2), assumed_zero=(), description="log")
    >>> print(milliseconds_evidence(ms, plant).split(":")[0])
    t steps by 1 s (median), 25 times the plant's fastest time constant 1/rho = 0.04 s
    """
    if not isinstance(data, OutputErrorData) or len(data.t) < 2:
        return None
    step = float(np.median(np.diff(data.t)))
    if step < MILLISECONDS_STEP:
        return None
    x0 = np.asarray(data.x0, dtype=float)
    states = np.zeros((1, plant.order + 1))
    states[0, :-1] = x0
    radius, _ = spectral_radius(plant.f_true, plant.order, states, np.zeros(1), x0)
    if step * radius <= RK4_STABILITY:
        return None
    return (f"t steps by {step:g} s (median), {step * radius:.3g} times the plant's fastest "
            f"time constant 1/rho = {1 / radius:.3g} s: no log samples a plant that coarsely; "
            "t is most likely in milliseconds (divide it by 1000: t must be in seconds)")


def likely_causes(data: EquationErrorData | OutputErrorData, crit: Criterion,
                  near: tuple[str, ...] = (), plant: Plant | None = None) -> list[str]:
    """What usually makes such a fit bad, with the evidence these data give.

    Parameters
    ----------
    data : EquationErrorData or OutputErrorData
    crit : Criterion
    near : tuple of str
        Parameters whose estimate lies at a bound.
    plant : Plant, optional
        For :func:`milliseconds_evidence`.

    Returns
    -------
    list of str
        One cause per item, most specific first.
    """
    causes = []
    evidence = milliseconds_evidence(data, plant) if plant is not None else None
    if evidence is not None:
        causes.append(evidence)
    elif isinstance(data, OutputErrorData):
        step = float(np.median(np.diff(data.t))) if len(data.t) > 1 else 0.0
        if step >= MILLISECONDS_STEP:
            causes.append(f"t steps by {step:g} (median): t must be in seconds; if it is in "
                          "milliseconds, divide it by 1000")
    if isinstance(data, OutputErrorData):
        if np.ptp(data.y) > 2 * np.pi:
            causes.append(f"y spans {np.min(data.y):.4g} .. {np.max(data.y):.4g}: if it is "
                          "an angle in degrees, convert it to radians (x pi/180)")
        if not causes:
            causes.append("t or y in other units than the model (t in s, angles in rad)")
    else:
        causes.append("x_n' (or Y) in other units than the model")
    bounds = ", ".join(f"{k} = [{lo:g}, {hi:g}]" for k, lo, hi in
                       zip(crit.names, crit.lower, crit.upper) if k in near or not near)
    causes.append(f"bounds of estimation.parameters ({bounds}) that exclude the optimum")
    if isinstance(data, OutputErrorData) and data.assumed_zero:
        causes.append(f"initial {', '.join(data.assumed_zero)} not logged and taken as 0")
    causes.append("a disturbance, noise or dynamics that the model of plant.f leaves out")
    return causes
