"""Residual analysis of an estimate: is what the model leaves over noise?

A least-squares interval (:mod:`smcde.estimation.fit_quality`) holds only when the
residuals r_i = y_i - y_hat_i(theta_hat) are white noise, independent of the input.
A model that is wrong (a disturbance it does not have, linear drag for quadratic,
t or y in other units, an output-error run that left the data) leaves structure in
them, and the estimate is then biased by more than its interval says: the multiple
shooting fit of a closed-loop pendulum log with an unmodelled d(t) = 0.5 sin 3t gave
beta = 3e-6 with ci95 [-0.086, 0.086] for a true 0.2, r2 = 0.99999.

The checks are those of system-identification practice (L. Ljung, *System
Identification: Theory for the User*, 2nd ed., 1999, Section 16.6; MATLAB's
``resid``), on the residuals without the samples that are zero by construction
(output error: r_0; multiple shooting: every segment start):

* **whiteness**: the normalised autocorrelation rho(tau) = R(tau) / R(0),
  R(tau) = 1/N sum r_{t+tau} r_t, for tau = 1 .. M, M = :data:`LAGS` (``resid``'s
  default 25, at most N / 5). For white r, sqrt(N) rho(tau) are asymptotically
  independent N(0, 1), so the Ljung-Box statistic Q = N (N + 2) sum rho(tau)^2 /
  (N - tau) is chi-square with M degrees of freedom; Q above its
  (1 - :data:`SIGNIFICANCE`) quantile (``resid``'s 99 % confidence) says r is not
  white. The lags outside +-z_{0.995} / sqrt(N) are counted for the message.
* **independence of the input**: rho_ru(tau) = R_ru(tau) / sqrt(R(0) R_u(0)),
  R_ru(tau) = 1/N sum r_{t+tau} u_t; for white r independent of u, sqrt(N) rho_ru(tau)
  is asymptotically N(0, 1) whatever the colour of u (Ljung, Eq. 16.61 with white r).
  The lags are tau = 0 .. M for the open-loop experiment and tau = 1 .. M for a log
  (in a closed loop u_t depends on y_t, so rho_ru(0) is not zero even for a right
  model; r_{t+tau}, tau >= 1, does not enter u_t). The band is the Bonferroni bound
  z_{1 - a / (2 L)} / sqrt(N) over the L lags tested, a = :data:`SIGNIFICANCE`, so
  that a right model is flagged at most 1 % of the time.

Residuals at the resolution of the data (rms at most :data:`RESOLUTION` of the range
of y, the floor of :func:`smcde.estimation.diagnostics.ssr_floor`: the rounding of a
noise-free fit) are not tested: they carry no structure that matters.

:func:`model_checks` adds what the fit itself says: the condition number of the
residuals' Jacobian (:data:`~smcde.estimation.fit_quality.CONDITION_LIMIT`), r2 < 0
(the model's output farther from the data than their mean: the model run left the
data) and r2 < 0.9, which warns only when the residual is not explained as noise (at
the declared noise level, :func:`~smcde.estimation.fit_quality.noise_explains`, or,
with no level declared, white and independent of u).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .criterion import Criterion
from .fit_quality import (
    CONDITION_LIMIT,
    R2_WARNING,
    FitQuality,
    condition_number,
    noise_explains,
)
from .shooting import segment_starts

__all__ = ["ResidualTests", "ModelChecks", "residual_tests", "model_checks", "LAGS",
           "SIGNIFICANCE", "RESOLUTION"]

#: Lags of the autocorrelation and cross-correlation (MATLAB ``resid``'s default M).
LAGS = 25
#: Significance of both tests (``resid`` draws the 99 % confidence band).
SIGNIFICANCE = 0.01
#: Residuals whose rms is at most this fraction of the range of y are rounding.
RESOLUTION = 1e-8


@dataclass(frozen=True)
class ResidualTests:
    """What :func:`residual_tests` computed.

    Attributes
    ----------
    tested : bool
        False when the residual is at the data's resolution (nothing to test).
    samples : int
        N, the residuals tested.
    lags : int
        M.
    autocorrelation : ndarray, shape (M,)
        rho(1) .. rho(M).
    ljung_box, ljung_box_limit, ljung_box_p : float
        Q, its chi-square (M) quantile at 1 - :data:`SIGNIFICANCE`, and its p-value.
    band : float
        z_{1 - SIGNIFICANCE / 2} / sqrt(N), the per-lag band of the autocorrelation.
    cross_correlation : ndarray, shape (L,)
        rho_ru at the lags ``cross_lags``.
    cross_lags : ndarray of int, shape (L,)
    cross_band : float
        The Bonferroni band of rho_ru (NaN when u is constant: not tested).
    white, independent : bool
    """

    tested: bool
    samples: int
    lags: int
    autocorrelation: np.ndarray
    ljung_box: float
    ljung_box_limit: float
    ljung_box_p: float
    band: float
    cross_correlation: np.ndarray
    cross_lags: np.ndarray
    cross_band: float
    white: bool
    independent: bool

    def diagnostics(self) -> dict:
        """The ``residuals`` entry of estimation.json's ``diagnostics``."""
        cross = np.abs(self.cross_correlation)
        worst = int(np.argmax(cross)) if cross.size else 0
        auto = np.abs(self.autocorrelation)
        return {
            "tested": self.tested, "samples": self.samples, "lags": self.lags,
            "white": self.white, "ljung_box": self.ljung_box,
            "ljung_box_limit": self.ljung_box_limit, "ljung_box_p": self.ljung_box_p,
            "autocorrelation_band": self.band,
            "autocorrelation_max": float(np.max(auto)) if auto.size else 0.0,
            "lags_outside_band": int(np.sum(auto > self.band)),
            "independent_of_input": self.independent,
            "cross_correlation_max": float(cross[worst]) if cross.size else 0.0,
            "cross_correlation_lag": int(self.cross_lags[worst]) if cross.size else 0,
            "cross_correlation_band": self.cross_band,
        }

    def warnings(self) -> list[str]:
        """One sentence per failed test, with its numbers."""
        out = []
        if not self.white:
            auto = np.abs(self.autocorrelation)
            lag = int(np.argmax(auto)) + 1
            out.append(
                f"the residuals are not white: Ljung-Box Q = {self.ljung_box:.4g} over "
                f"{self.lags} lags > {self.ljung_box_limit:.4g} (chi-square, 99 %; p = "
                f"{self.ljung_box_p:.2g}), {int(np.sum(auto > self.band))} of {self.lags} "
                f"autocorrelations outside +-{self.band:.3g} (99 %, N = {self.samples}), "
                f"the largest {self.autocorrelation[lag - 1]:.3g} at lag {lag}: the model "
                "leaves structure in the data (a disturbance, dynamics or a nonlinearity "
                "it does not have, or t, y in other units), so the estimate is biased and "
                "its interval, which assumes white residuals, is too narrow")
        if not self.independent:
            cross = np.abs(self.cross_correlation)
            worst = int(np.argmax(cross))
            out.append(
                f"the residuals are correlated with the input: rho_ru = "
                f"{self.cross_correlation[worst]:.3g} at lag {int(self.cross_lags[worst])} "
                f"outside +-{self.cross_band:.3g} (99 % over {len(cross)} lags, N = "
                f"{self.samples}): the model's response to u is not the data's")
        return out


def _kept(crit: Criterion, count: int, segment: int) -> np.ndarray:
    """Indices of the residuals that are not zero by construction."""
    keep = np.ones(count, dtype=bool)
    if crit.form == "output-error":
        keep[0] = False
    elif crit.form == "multiple-shooting":
        keep[segment_starts(count, segment)] = False
    return np.flatnonzero(keep)


def residual_tests(crit: Criterion, residual: np.ndarray, u: np.ndarray, *,
                   segment: int = 1, closed_loop: bool = True) -> ResidualTests:
    """Whiteness of the residuals and their independence of the input.

    Parameters
    ----------
    crit : Criterion
        The criterion the residuals are of (its form and measured y).
    residual : ndarray, shape (N,)
        r = y - y_hat at the estimate.
    u : ndarray, shape (N,)
        The input of the data.
    segment : int
        ``estimation.segment_samples`` (multiple shooting).
    closed_loop : bool
        True for a log (lag 0 of the cross-correlation is not tested).

    Returns
    -------
    ResidualTests

    References
    ----------
    Eq. 10 (the residuals of J); Ljung (1999), Section 16.6.

    Examples
    --------
    >>> import numpy as np
    >>> crit = type("C", (), {"form": "equation-error", "measured": np.arange(400.0)})()
    >>> rng = np.random.default_rng(0)
    >>> white = residual_tests(crit, rng.standard_normal(400), rng.standard_normal(400))
    >>> white.white, white.independent
    (True, True)
    >>> drift = residual_tests(crit, np.sin(np.arange(400) / 20), rng.standard_normal(400))
    >>> drift.white
    False
    """
    from scipy import stats

    r_all = np.asarray(residual, dtype=float)
    idx = _kept(crit, len(r_all), segment)
    r, u = r_all[idx], np.asarray(u, dtype=float)[idx]
    count = len(r)
    lags = int(min(LAGS, max(1, count // 5)))
    y = np.asarray(crit.measured, dtype=float)
    scale = float(np.ptp(y)) or float(np.max(np.abs(y), initial=0.0)) or 1.0
    empty = np.zeros(0)
    rms = float(np.sqrt(np.mean(r ** 2))) if count else 0.0
    if count < 10 or not np.isfinite(rms) or rms <= RESOLUTION * scale:
        return ResidualTests(False, count, lags, empty, 0.0, np.inf, 1.0, np.nan, empty,
                             np.zeros(0, dtype=int), np.nan, True, True)
    r0 = float(r @ r) / count
    auto = np.array([float(r[k:] @ r[:-k]) / count for k in range(1, lags + 1)]) / r0
    q = float(count * (count + 2) * np.sum(auto ** 2 / (count - np.arange(1, lags + 1))))
    limit = float(stats.chi2.ppf(1 - SIGNIFICANCE, lags))
    p = float(stats.chi2.sf(q, lags))
    band = float(stats.norm.ppf(1 - SIGNIFICANCE / 2)) / np.sqrt(count)
    first = 1 if closed_loop else 0
    cross_lags = np.arange(first, lags + 1)
    u0 = float(u @ u) / count
    if u0 > 0 and np.ptp(u) > 0:
        cross = np.array([float(r[k:] @ u[:count - k]) / count for k in cross_lags]) \
            / np.sqrt(r0 * u0)
        cross_band = float(stats.norm.ppf(1 - SIGNIFICANCE / (2 * len(cross_lags)))) \
            / np.sqrt(count)
        independent = bool(np.all(np.abs(cross) <= cross_band))
    else:
        cross, cross_band, independent = np.zeros(len(cross_lags)), float("nan"), True
    return ResidualTests(True, count, lags, auto, q, limit, p, band, cross, cross_lags,
                         cross_band, bool(q <= limit), independent)


@dataclass(frozen=True)
class ModelChecks:
    """What :func:`model_checks` found.

    Attributes
    ----------
    warnings, notes : tuple of str
    determined : bool
        False when a check fails (a warning says which).
    diagnostics : dict
        ``residuals`` (:meth:`ResidualTests.diagnostics`), ``condition_number`` and
        ``condition_limit`` for estimation.json.
    """

    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    determined: bool
    diagnostics: dict


def model_checks(crit: Criterion, quality: FitQuality, data, jac: np.ndarray, *,
                 noise: float | None, segment: int, closed_loop: bool,
                 causes: Callable[[], list[str]]) -> ModelChecks:
    """The residual tests, the conditioning and the r2 checks of an estimate.

    Parameters
    ----------
    crit : Criterion
    quality : FitQuality
        The fit at the estimate.
    data : EquationErrorData or OutputErrorData
    jac : ndarray, shape (N, k)
        d r / d theta at the estimate.
    noise : float or None
        The declared noise std of the measured signal (``estimation.noise`` of the
        experiment), None when not known (a log).
    segment : int
        ``estimation.segment_samples``.
    closed_loop : bool
        The data are a log (see :func:`residual_tests`).
    causes : callable
        The likely causes of a bad fit, for the r2 < 0.9 warning.
    """
    tests = residual_tests(crit, quality.measured - quality.predicted, data.u,
                           segment=segment, closed_loop=closed_loop)
    warnings, notes = list(tests.warnings()), []
    determined = not warnings
    condition = condition_number(jac, crit.upper - crit.lower)
    if not condition <= CONDITION_LIMIT:
        determined = False
        warnings.append(f"the data condition the parameters badly: the Jacobian of the "
                        f"residuals (columns scaled by the bounds' widths) has condition "
                        f"number {condition:.3g} > {CONDITION_LIMIT:.3g} = 1/sqrt(eps), so "
                        "(J_r^T J_r)^-1 and the interval have no correct digit; the input "
                        "does not excite the parameters apart (a closed loop that makes u "
                        "follow the state?): excite the plant, or estimate fewer parameters")
    ssr = float(np.sum((quality.measured - quality.predicted) ** 2))
    at_noise = noise_explains(ssr, noise, quality.dof)
    noise_like = at_noise if noise is not None else (tests.tested and tests.white and
                                                     tests.independent)
    if quality.r2 < 0 and not at_noise:
        determined = False
        warnings.append(f"r2 = {quality.r2:.4g} < 0: the model's output is farther from the "
                        f"data than their mean (rmse {quality.rmse:.4g}, range of y "
                        f"{float(np.ptp(quality.measured)):.4g}); the model run left the data "
                        "(output error on an open-loop unstable plant diverges) and the "
                        "estimate says nothing about the parameters")
    elif not quality.r2 >= R2_WARNING and not noise_like:  # NaN (constant y) warns too
        warnings.append(f"r2 = {quality.r2:.4g} < {R2_WARNING:g}: the model explains the "
                        "data poorly and the estimate is not to be trusted; likely causes: "
                        + "; ".join(causes()))
    elif not quality.r2 >= R2_WARNING:
        notes.append(f"r2 = {quality.r2:.4g} < {R2_WARNING:g}, but the residual is "
                     + (f"at the noise level (rmse {quality.rmse:.4g}, estimation.noise "
                        f"{noise:g})" if noise is not None else
                        "white and independent of the input, as noise is")
                     + ": the data are noisy, the interval says how much that costs")
    return ModelChecks(tuple(warnings), tuple(notes), determined,
                       {"residuals": tests.diagnostics(), "condition_number": condition,
                        "condition_limit": CONDITION_LIMIT})
