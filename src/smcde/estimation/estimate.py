"""Parameter estimation: DE (Section 3.2, Eqs. 5-8), PSO, and least squares.

``smcde.estimate`` runs the identification experiment of ``[estimation]`` on the
scenario's true plant (or reads a logged file), builds J (Eq. 10) and minimises it.

The optimisers (DE/rand/1/bin through SciPy, PSO through pymoo, least squares)
are in :mod:`smcde.estimation.optimizers`; ``[estimation]`` gives their
:class:`~smcde.estimation.optimizers.DESettings`.

Every estimate reports its quality (:mod:`smcde.estimation.fit_quality`): the fit
of the measured y against the model's y_hat (rmse, nrmse, r2) and a standard
error and 95 % interval per parameter. An estimate whose J is not finite (the
model failed for every candidate) raises :class:`~smcde.errors.EstimationError`
naming the likely cause; r2 < 0.9 and an estimate at a bound add a
``WARNING:`` line to ``message``.

Then :mod:`smcde.estimation.diagnostics` checks that the estimate is the minimum
of J (least squares, slices, local refinements from several starts), replaces it by
the refined minimum when DE stopped outside that minimum's 95 % region, uses the
profile interval where the Jacobian's is not trustworthy, and sets ``determined``
to False when distinct minima fit equally or a parameter's profile spans its
whole bounds; each finding is a ``WARNING:`` line with its numbers.

Then the estimate is checked for a wrong model or an untrustworthy log: the
residuals' whiteness and their independence of the input
(:mod:`smcde.estimation.residual_tests`), the condition number of the residuals'
Jacobian (columns scaled by the bounds' widths) against 1/sqrt(eps), r2 < 0 (the
model's output farther from the data than their mean) and an estimate at a bound;
each failure is a warning and makes ``determined`` False (``smcde estimate`` exits
4). r2 < 0.9 warns only when the residual is not explained as noise: at the declared
noise level (``estimation.noise``, experiment), or white and independent of u (a
log). The parameters not estimated take the controller's knowledge
(:func:`~smcde.estimation.criterion.model_knowledge`), recorded in ``fixed``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import EstimationError, ScenarioError
from ..model.plant import Plant
from ..runtime.arguments import SCENARIO, instance, options, text
from ..runtime.resources import check_memory, estimation_bytes
from ..runtime.timing import check_time, nested
from ..scenario.channels import ChannelsScenario
from ..scenario.spec import Scenario
from .channels import ChannelsEstimationResult, estimate_channels
from .criterion import Criterion, build_criterion
from .datafile import read_log
from .diagnostics import advice, check_minimum, intervals, region, ssr_floor
from .fit_quality import (
    R2_WARNING,
    UNCERTAINTY_METHOD,
    fit_quality,
    jacobian,
    likely_causes,
    milliseconds_evidence,
    unidentifiable,
)
from .identification import EquationErrorData, OutputErrorData, run_experiment
from .knowledge import model_knowledge
from .optimizers import DESettings, OptimizerRun, at_bound, minimize, predict_searches, streams
from .residual_tests import model_checks

__all__ = ["EstimationResult", "estimate"]


@dataclass(frozen=True)
class EstimationResult:
    """The result of one estimation, with SciPy's field names where they fit.

    Attributes
    ----------
    x : dict of str to float
        Estimate of each parameter.
    fun : float
        Best J (Eq. 10).
    nfev : int
        Candidates evaluated (not calls).
    nit : int
        Generations run (0 for least squares).
    method : str
        ``de``, ``pso`` or ``lstsq``.
    success : bool
        True: J is finite (otherwise :func:`estimate` raises).
    message : str
        Why the optimiser stopped and notes, then one line per warning, each
        starting with ``WARNING:`` (r2 below 0.9, an estimate at a bound).
    history : ndarray, shape (nit + 1,)
        Best J after each generation, generation 0 (the initial population) first.
    form : str
        ``equation-error`` or ``output-error``.
    bounds : dict of str to (float, float)
    true_values : dict of str to float
        The scenario's true values of the estimated parameters (what the
        experiment was run with); empty for a logged CSV, whose true values are
        unknown.
    at_bound : tuple of str
        Parameters whose estimate lies within 1e-6 of the box width of a bound.
    determined : bool
        False when the estimate cannot be trusted: the checks of
        :mod:`smcde.estimation.diagnostics` find that these data do not determine the
        parameters (distinct minima that fit equally, a profile within the 95 %
        threshold over a whole box, a profile point below the estimate's region), the
        residuals are not white or are correlated with the input
        (:mod:`smcde.estimation.residual_tests`), the scaled Jacobian's condition
        number exceeds 1/sqrt(eps), r2 < 0 (the model run left the data), or an
        estimate lies at or outside a bound; ``smcde estimate`` then exits 4.
    diagnostics : dict
        What the checks computed: ``optimizer_x`` and ``optimizer_fun`` (the optimiser's
        own best), ``replaced``, ``minima`` (the local refinements' ends: ``x``,
        ``fun``), ``nfev`` (evaluations of the slices and refinements), ``growth`` and
        ``max_real_eigenvalue`` (output error and multiple shooting: the model's
        open-loop error amplification along the data), ``residuals`` (the whiteness
        and input tests, :meth:`~smcde.estimation.residual_tests.ResidualTests.diagnostics`),
        ``condition_number`` and ``condition_limit``.
    fixed : dict of str to dict
        What the model takes as known, ``{name: {"value", "source"}}``: each parameter
        of f not estimated (``controller.params`` where given, else ``plant.params``)
        and b when not estimated (:func:`smcde.estimation.criterion.model_knowledge`).
    data : str
        Where the data came from.
    settings : dict
        F, CR, NP, G, seed, tol as used.
    wall_time : float
        Seconds spent in the optimiser.
    fit : dict of str to float
        ``rmse``, ``nrmse`` (rmse over max - min of the measured y) and ``r2``
        (1 - SSR / SST) of the measured y against the model's y_hat at ``x``.
    uncertainty : dict of str to dict
        Per parameter, ``stderr``, ``ci95`` = [lo, hi] and ``method``.
    uncertainty_method : str
        ``"jacobian"``: Gauss-Newton covariance sigma^2 (J_r^T J_r)^-1 from central
        differences of the residuals, Student t interval, for every parameter;
        ``"profile"`` when the interval of at least one parameter is its profile
        interval (widened to hold the Jacobian's), see the ``method`` of each.
    t, measured, predicted : ndarray, shape (N,)
        Sample times, measured y and the model's y_hat at ``x`` (for the figure).
    """

    x: dict[str, float]
    fun: float
    nfev: int
    nit: int
    method: str
    success: bool
    message: str
    history: NDArray[np.float64]
    form: str
    bounds: dict[str, tuple[float, float]]
    true_values: dict[str, float]
    at_bound: tuple[str, ...]
    data: str
    settings: dict = field(default_factory=dict)
    wall_time: float = 0.0
    fit: dict[str, float] = field(default_factory=dict)
    uncertainty: dict[str, dict] = field(default_factory=dict)
    uncertainty_method: str = UNCERTAINTY_METHOD
    t: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    measured: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    predicted: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    determined: bool = True
    diagnostics: dict = field(default_factory=dict)
    fixed: dict[str, dict] = field(default_factory=dict)

    @property
    def warnings(self) -> list[str]:
        """The ``WARNING:`` lines of ``message``."""
        return [line for line in self.message.splitlines() if line.startswith("WARNING:")]

    def to_dataframe(self):
        """The convergence history as a DataFrame: ``generation``, ``best_J``
        (the content of ``history.csv``)."""
        from ..runtime.frames import dataframe

        return dataframe({"generation": np.arange(len(self.history)),
                          "best_J": np.asarray(self.history, dtype=float)})

    def _repr_html_(self) -> str:
        from ..runtime.frames import html_table

        return html_table(f"EstimationResult ({self.method}, {self.form})", [
            *self.x.items(), ("J", self.fun), ("generations", self.nit),
            ("evaluations", self.nfev), ("success", self.success), ("data", self.data)])

    def __repr__(self) -> str:
        values = ", ".join(f"{k} = {v:.6g}" for k, v in self.x.items())
        return (f"EstimationResult({self.method}: {values}; J = {self.fun:.4g}, "
                f"{self.nit} generations, {self.nfev} evaluations, success {self.success})")

    def to_dict(self) -> dict:
        """The ``estimation.json`` content (history left to ``history.csv``, the
        measured and model outputs to the figure)."""
        out = {
            "x": dict(self.x), "fun": self.fun, "nfev": self.nfev, "nit": self.nit,
            "method": self.method, "success": self.success, "message": self.message,
            "form": self.form, "bounds": {k: list(v) for k, v in self.bounds.items()},
            "true_values": dict(self.true_values), "at_bound": list(self.at_bound),
            "data": self.data, "settings": dict(self.settings), "wall_time": self.wall_time,
            "fit": dict(self.fit),
            "uncertainty": {k: {"stderr": v["stderr"], "ci95": list(v["ci95"]),
                                "method": v.get("method", "jacobian")}
                            for k, v in self.uncertainty.items()},
            "uncertainty_method": self.uncertainty_method,
            "warnings": [w.removeprefix("WARNING: ") for w in self.warnings],
            "determined": self.determined, "diagnostics": dict(self.diagnostics),
            "fixed": {k: dict(v) for k, v in self.fixed.items()},
        }
        if not self.true_values:  # a logged CSV: the true values are unknown
            del out["true_values"]
        return out


def estimate(scenario: Scenario, *, data: str | Path | EquationErrorData | OutputErrorData
             | None = None, method: str | None = None,
             rng: int | np.random.Generator | None = None,
             progress: Callable[[int, int], None] | None = None
             ) -> EstimationResult | ChannelsEstimationResult:
    """Estimate the parameters of ``[estimation.parameters]``.

    A multi-input scenario (``plant.outputs = m``) is estimated by
    :func:`smcde.estimation.channels.estimate_channels` (DE or PSO on J of the stacked,
    normalised channels; docs/many-inputs.md) and returns a
    :class:`~smcde.estimation.channels.ChannelsEstimationResult`.

    Parameters
    ----------
    scenario : Scenario
    data : path or data object, optional
        A CSV log (columns ``t, u, y`` [``x_2..x_n``] for output error, or ``u, Y``
        for equation error), or data from :func:`smcde.identification.run_experiment`.
        Default: run the identification experiment on the scenario's true plant.
    method : {"de", "pso", "lstsq"}, optional
        Default ``estimation.method``.
    rng : int or Generator, optional
        Randomness of the optimiser; default derived from ``estimation.seed``. The
        experiment always uses ``estimation.seed``, so the data depend on the
        scenario alone.
    progress : callable, optional
        ``progress(generation, generations)`` after each generation (DE, PSO).

    Returns
    -------
    EstimationResult

    Raises
    ------
    ScenarioError, DataError
    EstimationError
        If J is not finite at the best candidate (the model diverged or overflowed for
        every candidate); the message names the likely causes.

    References
    ----------
    Eqs. 5-10.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("paper-motor").with_values(
    ...     {"estimation.parameters": {"b": [1.0, 50.0]}})
    >>> round(smcde.estimate(sc).x["b"], 6)
    23.0
    """
    if isinstance(scenario, ChannelsScenario):
        return estimate_channels(scenario, data=data, method=method, rng=rng,
                                 progress=progress)
    instance("scenario", scenario, Scenario, what=SCENARIO)
    instance("data", data, str, Path, EquationErrorData, OutputErrorData,
             what="a path of a CSV log or identification data (run_experiment)", none=True)
    text("method", method, none=True)
    options(rng=rng, progress=progress)
    spec = scenario.estimation
    method = method or spec.method
    if method not in ("de", "pso", "lstsq"):
        raise ScenarioError(f"method = {method!r}: expected de, pso or lstsq")
    exp_rng, opt_rng = streams(spec.seed)
    if rng is not None:
        opt_rng = np.random.default_rng(rng)
    logged = isinstance(data, (str, Path))
    if data is None:
        data = run_experiment(scenario, exp_rng)
    elif logged:
        data = read_log(data, order=scenario.plant.order)
    check_memory(estimation_bytes(scenario, data))  # population x samples, before J runs
    crit = build_criterion(scenario, data)
    settings = DESettings(F=spec.F, CR=spec.CR, population=spec.population,
                          generations=spec.generations, tol=spec.tol)
    if method != "lstsq" and not nested():  # stated, or refused above --max-time
        check_time(predict_searches(crit, settings, {method: 1}, len(data.t),
                                    ("estimation.generations", "estimation.population")))
    start = time.perf_counter()
    run = minimize(crit, settings, method, opt_rng, progress=progress)
    elapsed = time.perf_counter() - start
    return _result(scenario, crit, run, method, data, elapsed, logged=logged, rng=opt_rng)


def _result(scenario: Scenario, crit: Criterion, run: OptimizerRun, method: str,
            data: EquationErrorData | OutputErrorData, elapsed: float, *, logged: bool = False,
            rng: np.random.Generator | None = None) -> EstimationResult:
    spec = scenario.estimation
    plant = Plant.from_scenario(scenario)
    if not np.isfinite(run.fun):
        raise EstimationError(
            f"{method.upper()} on {data.description}: J (Eq. 10) is not finite for any of "
            f"the {run.nfev} candidates evaluated: the model diverged or overflowed "
            "everywhere in the bounds; likely causes: "
            + "; ".join(likely_causes(data, crit, plant=plant)))
    model, _ = model_knowledge(scenario, crit.names)
    checks = check_minimum(crit, run, method, data, model, segment=spec.segment_samples,
                           rng=np.random.default_rng(0) if rng is None else rng,
                           chunk=spec.population)
    theta, fun = checks.x, checks.fun
    x = {k: float(v) for k, v in zip(crit.names, theta)}
    message = run.message
    outside = [k for k, v, lo, hi in zip(crit.names, theta, crit.lower, crit.upper)
               if not lo <= v <= hi]
    near = tuple(k for k in at_bound(crit.names, theta, crit.lower, crit.upper)
                 if k not in outside)
    if crit.form == "output-error" and not scenario.estimation.known_disturbance and \
            scenario.plant.disturbance.strip() not in ("0", "0.0"):
        message += ("; note: the scenario's d(t) is not in the model; if the log was "
                    "recorded with it, set estimation.known_disturbance = true")
    quality = fit_quality(crit, theta, data.t)
    flat = unidentifiable(crit, theta, quality.measured)
    if flat:
        shown = "; ".join(f"{k}: over its bounds the model output changes by at most "
                          f"{change:.3g}, the data span {scale:.3g}" for k, change, scale in flat)
        raise EstimationError(f"{method.upper()} on {data.description}: "
                              f"{', '.join(k for k, _, _ in flat)} cannot be identified from "
                              f"these data, J is flat in it ({shown}); check that the input "
                              "moves the output (an input only on the last row never acts) "
                              "and the units of t")
    milliseconds = milliseconds_evidence(data, plant)
    if milliseconds is not None and not quality.r2 >= R2_WARNING:
        raise EstimationError(f"{method.upper()} on {data.description}: r2 = "
                              f"{quality.r2:.4g} < {R2_WARNING:g} (J = {fun:.4g}) and "
                              f"{milliseconds}")
    warnings = list(checks.warnings)
    jac = jacobian(crit, theta)
    ci95, methods, more, determined, lower = intervals(crit, theta, 2 * fun, quality.ci95,
                                                       quality.dof, jac)
    warnings += more
    determined = determined and checks.determined
    if lower is not None and 2 * fun > region(lower.ssr, len(theta), quality.dof,
                                               ssr_floor(crit)):
        determined = False
        warnings.append(f"the profile found J = {lower.ssr / 2:.4g} at "
                        f"{_shown(crit.names, lower.x)}, below the 95 % region of the "
                        f"estimate (J = {fun:.4g}): the estimate is not the minimum of J")
    if outside:
        determined = False
        warnings.append(f"{', '.join(outside)} outside the bounds of estimation.parameters")
    if near:
        determined = False
        shown = ", ".join(f"{k} = {x[k]:.6g} in [{lo:g}, {hi:g}]" for k, lo, hi in
                          zip(crit.names, crit.lower, crit.upper) if k in near)
        warnings.append(f"{shown}: at a bound of estimation.parameters: the optimum may lie "
                        "outside, widen the bounds")
    noise = None if logged or crit.form != "equation-error" else spec.noise or None
    found = model_checks(crit, quality, data, jac, noise=noise, segment=spec.segment_samples,
                         closed_loop=logged or isinstance(data, OutputErrorData),
                         causes=lambda: likely_causes(data, crit, near, plant))
    warnings += found.warnings
    message += "".join(f"; note: {note}" for note in found.notes)
    determined = determined and found.determined
    unstable = advice(checks, crit.form)
    if checks.replaced and determined:
        message += f"; note: {checks.replacement}"
    elif checks.replaced:
        warnings.insert(0, checks.replacement)
    if unstable is not None and determined:
        message += f"; note: {unstable}"
    elif unstable is not None:
        warnings.append(unstable)
    message = "\n".join([message, *(f"WARNING: {w}" for w in warnings)])
    truth = {"b": scenario.plant.b, **scenario.plant.params}
    uncertainty = quality.uncertainty(crit.names)
    for entry, (lo, hi), how in zip(uncertainty.values(), ci95, methods):
        entry.update(ci95=[float(lo), float(hi)], method=how)
    return EstimationResult(
        x=x, fun=fun, nfev=run.nfev, nit=run.nit, method=method,
        success=bool(np.isfinite(fun)),
        message=message, history=run.history, form=crit.form,
        bounds={k: (float(lo), float(hi)) for k, lo, hi in zip(crit.names, crit.lower,
                                                               crit.upper)},
        true_values={} if logged else {k: float(truth[k]) for k in crit.names},
        at_bound=near, data=data.description,
        settings={"F": spec.F, "CR": spec.CR, "NP": spec.population, "G": spec.generations,
                  "seed": spec.seed, "tol": spec.tol},
        wall_time=elapsed, fit=quality.fit(), uncertainty=uncertainty,
        uncertainty_method="profile" if "profile" in methods else UNCERTAINTY_METHOD,
        t=quality.t, measured=quality.measured, predicted=quality.predicted,
        determined=determined,
        diagnostics={**checks.diagnostics, **found.diagnostics},
        fixed={k: dict(v) for k, v in crit.fixed.items()})


def _shown(names: tuple[str, ...], x: np.ndarray) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x))
