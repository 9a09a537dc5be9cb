"""Estimation for square multi-input plants: DE and PSO on J (Eq. 10) of the stacked outputs.

``smcde.estimate(scenario)`` with a multi-input scenario (``plant.outputs = m``) estimates
the parameters of ``[estimation.parameters]``, names of ``[plant.params]``: physical
parameters inside f_i and B (an arm's payload m2), or entries of B written as named
parameters (``b = [["g1", "0"], ["0", "g2"]]``). Every channel's residuals enter one J:

    J(theta) = 1/2 sum_i sum_k ((y_ik - y_hat_ik(theta)) / sigma_i)^2,

* equation error (the experiment, :func:`~smcde.estimation.channels_data.run_channels_experiment`):
  y_ik = y_i^(n_i)(t_k) measured, y_hat_ik = f_i(x_k, t_k; theta) + (B(x_k; theta) u_k)_i;
* output error (a logged run, ``--data``): y_ik the logged y_i, y_hat_ik the model's y_i
  simulated under the logged inputs (zero-order hold) from the logged x(0).

**Normalisation.** Channels may have different units (an angle and a position, rad/s^2
and m/s^2): sigma_i is the standard deviation of channel i's measured signal over the
data (y_i^(n_i) for equation error, y_i for output error), so each channel's residuals
count relative to its own spread and J is dimensionless. For m = 1 this multiplies the
single-input J by the constant 1 / sigma_1^2: DE's and PSO's selections are comparisons
of J only, so the same seed gives the same estimates as the single-input path (tested).
A channel whose measured signal is constant (sigma_i = 0) is an error.

The parameters not estimated take the controller's knowledge (``[controller.params]``
where given, else ``[plant.params]``), recorded in ``fixed``, as for one input.

After the optimiser, one bounded least-squares refinement from its best
(:func:`smcde.estimation.profile.refine`, trust region, in the box) polishes the estimate;
it is kept when it lowers J (``diagnostics``: ``optimizer_x``, ``optimizer_fun``,
``refined``, ``nfev``).

What the single-input result reports and this one does not compute (listed in
``not_computed`` of the result): the other checks of the minimum (slices, refinements
from other starts, the test that DE stopped inside the minimum's 95 % region), the
profile intervals, the residual tests (whiteness, independence of the input,
conditioning), the open-loop growth and the figure. Computed: the estimate, J, the
history, the fit per channel (rmse, nrmse, r2), a Gauss-Newton 95 % interval per
parameter from the stacked normalised residuals (for output error the logged x(0) is
taken as exact), the bounds check. Refused in one line: ``method =
"lstsq"``, ``formulation = "multiple-shooting"``, a ``u, Y`` file, an excitation that is
an expression of t.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import DataError, EstimationError, ScenarioError
from ..model.channels import resolve_channels
from ..runtime.resources import MemoryEstimate, check_memory
from ..scenario.channels import ChannelsScenario
from .channels_data import (
    ChannelsEquationErrorData,
    ChannelsModel,
    ChannelsOutputErrorData,
    read_channels_log,
    run_channels_experiment,
)
from .fit_quality import R2_WARNING, STEP
from .identification import stage_times
from .knowledge import CONTROLLER_SOURCE, PLANT_SOURCE
from .optimizers import DESettings, Objective, at_bound, minimize, streams
from .profile import refine

__all__ = ["ChannelsCriterion", "ChannelsEstimationResult", "build_channels_criterion",
           "estimate_channels", "with_estimates", "NOT_COMPUTED"]

#: What the single-input result computes and a multi-input one does not (yet).
NOT_COMPUTED = ("checks of the minimum beyond one refinement (slices, refinements from "
                "other starts, the 95 % region test)", "profile intervals",
                "residual tests (whiteness, input independence, conditioning)",
                "open-loop error growth", "the running-time prediction (--max-time)",
                "the figure estimation.png")

Data = ChannelsEquationErrorData | ChannelsOutputErrorData


@dataclass(frozen=True)
class ChannelsCriterion(Objective):
    """J of the stacked, normalised channels over the box of ``[estimation.parameters]``.

    Attributes
    ----------
    names, lower, upper, evaluate, form
        As for :class:`~smcde.estimation.optimizers.Objective`.
    predict : callable
        ``predict(theta) -> y_hat`` with theta (P, k), y_hat (P, N, m).
    measured : ndarray, shape (N, m)
    scales : ndarray, shape (m,)
        sigma_i, the standard deviation of each channel's measured signal.
    fixed : dict
        ``{name: {"value", "source"}}`` of the parameters not estimated.
    start_samples : int
        Samples at the start whose residual is 0 by construction (1 for output error).
    """

    predict: Callable[[np.ndarray], np.ndarray] | None = None
    measured: NDArray[np.float64] | None = None
    scales: NDArray[np.float64] | None = None
    fixed: dict = field(default_factory=dict)
    start_samples: int = 0

    def residual(self, theta: np.ndarray) -> np.ndarray:
        """(y - y_hat(theta)) / sigma of every channel, stacked channel by channel,
        shape (P, m N)."""
        with np.errstate(all="ignore"):
            r = (self.measured[None] - self.predict(np.atleast_2d(theta))) / self.scales
        return np.swapaxes(r, 1, 2).reshape(r.shape[0], -1)


def build_channels_criterion(scenario: ChannelsScenario, data: Data,
                             model: ChannelsModel | None = None) -> ChannelsCriterion:
    """J (Eq. 10 on the stacked, normalised channels) for ``[estimation.parameters]``.

    Raises
    ------
    ScenarioError
        No parameter to estimate, or a formulation the data cannot give.
    DataError
        A channel whose measured signal is constant, fewer samples than unknowns.

    References
    ----------
    Eqs. 9 and 10, per channel.
    """
    spec = scenario.estimation
    if not spec.parameters:
        raise ScenarioError("estimation.parameters: no parameter to estimate; give bounds of "
                            "names of [plant.params], e.g. m2 = [0.5, 3.0]")
    logged = isinstance(data, ChannelsOutputErrorData)
    if spec.formulation == "multiple-shooting":
        raise ScenarioError("estimation.formulation = 'multiple-shooting' is not built for "
                            "multi-input scenarios; use auto, output-error or equation-error")
    if spec.formulation == "equation-error" and logged:
        raise ScenarioError(f"estimation.formulation = 'equation-error' needs every channel's "
                            f"y_i^(n_i); {data.description} gives t, u, y: use output-error")
    if spec.formulation == "output-error" and not logged:
        raise ScenarioError("estimation.formulation = 'output-error' needs a logged run "
                            "(--data FILE); the experiment gives equation-error data")
    model = model or ChannelsModel(resolve_channels(scenario))
    names = tuple(spec.parameters)
    lower = np.array([spec.parameters[k][0] for k in names])
    upper = np.array([spec.parameters[k][1] for k in names])
    order = model.parameters
    base = np.array([scenario.controller_params.get(k, scenario.params[k]) for k in order])
    fixed = {k: {"value": float(base[i]), "source": CONTROLLER_SOURCE
                 if k in scenario.controller_params else PLANT_SOURCE}
             for i, k in enumerate(order) if k not in names}
    columns = [order.index(k) for k in names]

    def params(theta: np.ndarray) -> np.ndarray:
        out = np.tile(base, (len(theta), 1))
        out[:, columns] = theta
        return out

    measured = data.y if logged else data.target
    count = len(data.t) - (1 if logged else 0)
    if count * scenario.outputs < len(names):
        raise DataError("identification data", f"{count} samples of {scenario.outputs} "
                        f"channels for {len(names)} unknowns: need at least as many residuals "
                        "as unknowns")
    scales = np.std(measured, axis=0)
    flat = [i for i, s in enumerate(scales) if not s > 0]
    if flat:
        what = "y" if logged else "y^(n)"
        raise DataError("identification data", "; ".join(
            f"channel {i + 1}'s measured {what}_{i + 1} is constant ({measured[0, i]:g}): "
            "J normalises each channel by its data's standard deviation, which is 0" for i
            in flat) + "; excite that channel or leave it out of the data")
    if logged:
        substeps = model.substeps(scenario.simulation.substeps, float(np.max(np.diff(data.t))))
        ts = float(data.t[1] - data.t[0])
        uniform = ts if np.array_equal(data.t, np.arange(len(data.t)) * ts) else 0.0
        d_fine = model.disturbance(stage_times(data.t, substeps)) \
            if spec.known_disturbance else None
        offsets = list(scenario.offsets)

        def predict(theta: np.ndarray) -> np.ndarray:
            x = model.simulate(params(theta), data.t, data.u, data.x0, substeps=substeps,
                               sample_time=uniform, d_fine=d_fine)
            return x[:, :, offsets]
        form = "output-error"
    else:
        target_d = model.disturbance(data.t) if spec.known_disturbance else None

        def predict(theta: np.ndarray) -> np.ndarray:
            return model.rates(params(theta), data.x, data.t, data.u, target_d)
        form = "equation-error"

    def evaluate(theta: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            r = (measured[None] - predict(theta)) / scales
            value = 0.5 * np.sum(r * r, axis=(1, 2))
        return np.where(np.isfinite(value), value, np.inf)

    return ChannelsCriterion(names, lower, upper, evaluate, form, predict=predict,
                             measured=measured, scales=scales, fixed=fixed,
                             start_samples=1 if logged else 0)


@dataclass(frozen=True)
class ChannelsEstimationResult:
    """The result of a multi-input estimation; the fields of
    :class:`~smcde.estimation.estimate.EstimationResult` where they apply.

    Attributes
    ----------
    x : dict of str to float
        Estimate of each parameter.
    fun : float
        Best J (normalised, see the module docstring).
    nfev, nit, method, success, message, history, form
        As for one input (:class:`~smcde.estimation.estimate.EstimationResult`).
    bounds, true_values, at_bound, data, settings, wall_time, fixed
        As for one input; ``true_values`` is empty for a log.
    determined : bool
        False for an estimate at or outside a bound or a channel fitted worse than its
        mean (r2 < 0); the other checks of one input are not made (``not_computed``).
    fun_channels : ndarray, shape (m,)
        1/2 sum_k (y_ik - y_hat_ik)^2 of each channel at the estimate, in its own units.
    scales : ndarray, shape (m,)
        sigma_i that J divides channel i's residuals by.
    fit : list of dict
        Per channel ``rmse``, ``nrmse`` (rmse / range of the measured signal) and ``r2``.
    uncertainty : dict of str to dict
        Per parameter ``stderr`` and ``ci95`` = [lo, hi] (Gauss-Newton covariance of the
        stacked normalised residuals, Student t with m N - k dof; ``method`` "jacobian").
    uncertainty_method : str
        ``"jacobian"``.
    diagnostics : dict
        ``optimizer_x`` and ``optimizer_fun`` (the optimiser's own best), ``refined``
        (the least-squares refinement from it lowered J and gave ``x``), ``nfev`` (its
        evaluations).
    not_computed : tuple of str
        What the single-input result holds that this one does not compute.
    t : ndarray, shape (N,)
    measured, predicted : ndarray, shape (N, m)
        Each channel's measured signal and the model's at ``x``.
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
    settings: dict
    wall_time: float
    fun_channels: NDArray[np.float64]
    scales: NDArray[np.float64]
    fit: list[dict[str, float]]
    uncertainty: dict[str, dict]
    determined: bool
    fixed: dict[str, dict]
    t: NDArray[np.float64] = field(repr=False)
    diagnostics: dict = field(repr=False)
    measured: NDArray[np.float64] = field(repr=False)
    predicted: NDArray[np.float64] = field(repr=False)
    uncertainty_method: str = "jacobian"
    not_computed: tuple[str, ...] = NOT_COMPUTED

    @property
    def warnings(self) -> list[str]:
        """The ``WARNING:`` lines of ``message``."""
        return [line for line in self.message.splitlines() if line.startswith("WARNING:")]

    def to_dataframe(self):
        """The convergence history as a DataFrame: ``generation``, ``best_J`` (the content
        of ``history.csv``)."""
        from ..runtime.frames import dataframe

        return dataframe({"generation": np.arange(len(self.history)),
                          "best_J": np.asarray(self.history, dtype=float)})

    def __repr__(self) -> str:
        values = ", ".join(f"{k} = {v:.6g}" for k, v in self.x.items())
        return (f"ChannelsEstimationResult({self.method}: {values}; J = {self.fun:.4g}, "
                f"{self.nit} generations, {self.nfev} evaluations, success {self.success})")

    def to_dict(self) -> dict:
        """The ``estimation.json`` content (the history goes to ``history.csv``)."""
        out = {
            "x": dict(self.x), "fun": self.fun, "nfev": self.nfev, "nit": self.nit,
            "method": self.method, "success": self.success, "message": self.message,
            "form": self.form, "bounds": {k: list(v) for k, v in self.bounds.items()},
            "true_values": dict(self.true_values), "at_bound": list(self.at_bound),
            "data": self.data, "settings": dict(self.settings), "wall_time": self.wall_time,
            "fun_channels": [float(v) for v in self.fun_channels],
            "scales": [float(v) for v in self.scales],
            "fit": [dict(f) for f in self.fit],
            "uncertainty": {k: {"stderr": v["stderr"], "ci95": list(v["ci95"]),
                                "method": v["method"]} for k, v in self.uncertainty.items()},
            "uncertainty_method": self.uncertainty_method,
            "warnings": [w.removeprefix("WARNING: ") for w in self.warnings],
            "determined": self.determined, "diagnostics": dict(self.diagnostics),
            "fixed": {k: dict(v) for k, v in self.fixed.items()},
            "not_computed": list(self.not_computed),
        }
        if not self.true_values:
            del out["true_values"]
        return out


def estimate_channels(scenario: ChannelsScenario, *, data: str | Path | Data | None = None,
                      method: str | None = None,
                      rng: int | np.random.Generator | None = None,
                      progress: Callable[[int, int], None] | None = None
                      ) -> ChannelsEstimationResult:
    """Estimate ``[estimation.parameters]`` of a multi-input scenario by DE or PSO.

    Parameters
    ----------
    scenario : ChannelsScenario
    data : path or data object, optional
        A logged run (CSV: ``t``, ``y_1..y_m``, ``u_1..u_m`` [``x_1..x_N``]), or data from
        :func:`~smcde.estimation.channels_data.run_channels_experiment` or
        :func:`~smcde.estimation.channels_data.read_channels_log`. Default: the
        identification experiment on the true plant.
    method : {"de", "pso"}, optional
        Default ``estimation.method``.
    rng : int or Generator, optional
        The optimiser's randomness; default the optimiser stream of ``estimation.seed``
        (the experiment always uses its own stream of that seed).
    progress : callable, optional
        ``progress(generation, generations)``.

    Returns
    -------
    ChannelsEstimationResult

    Raises
    ------
    ScenarioError
        ``lstsq``, multiple shooting or an expression excitation (not built for m > 1).
    EstimationError
        J not finite for every candidate.

    References
    ----------
    Eqs. 5-10, per channel; docs/many-inputs.md.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.scenario_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "f": ["-x1", "0"],
    ...               "b": [["g", "0.5"], ["0", "2"]], "u_max": [1.0, 1.0],
    ...               "params": {"g": 3.0}},
    ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]},
    ...     "estimation": {"parameters": {"g": [0.5, 5.0]}, "population": 6,
    ...                    "generations": 10, "samples": 50}})
    >>> res = smcde.estimate(sc)
    >>> round(res.x["g"], 9), res.form, [round(f["r2"], 9) for f in res.fit]
    (3.0, 'equation-error', [1.0, 1.0])
    """
    spec = scenario.estimation
    method = method or spec.method
    if method == "lstsq":
        raise ScenarioError("method = 'lstsq' is not built for multi-input scenarios "
                            "(J is not written as a linear model there): use de or pso")
    if method not in ("de", "pso"):
        raise ScenarioError(f"method = {method!r}: expected de or pso")
    exp_rng, opt_rng = streams(spec.seed)
    if rng is not None:
        opt_rng = np.random.default_rng(rng)
    logged = isinstance(data, (str, Path))
    model = ChannelsModel(resolve_channels(scenario))
    if data is None:
        data = run_channels_experiment(scenario, exp_rng, model)
    elif logged:
        data = read_channels_log(data, scenario)
    elif not isinstance(data, (ChannelsEquationErrorData, ChannelsOutputErrorData)):
        raise TypeError(f"data = {type(data).__name__}: expected a path of a CSV log or "
                        "multi-input data (run_channels_experiment, read_channels_log)")
    values = len(data.t) * (scenario.states + 2 * scenario.outputs)  # x, y_hat, r per member
    check_memory(MemoryEstimate(
        int(spec.population * values * 8), f"estimate: {spec.population} candidates x "
        f"{len(data.t)} samples x {scenario.states + 2 * scenario.outputs} values x 8 bytes",
        ("estimation.population", "estimation.samples")))
    crit = build_channels_criterion(scenario, data, model)
    settings = DESettings.of(spec)
    start = time.perf_counter()
    run = minimize(crit, settings, method, opt_rng, progress=progress)
    elapsed = time.perf_counter() - start
    if not np.isfinite(run.fun):
        raise EstimationError(f"{method.upper()} on {data.description}: J (Eq. 10) is not "
                              f"finite for any of the {run.nfev} candidates evaluated: the "
                              "model diverged or overflowed everywhere in the bounds; check "
                              "estimation.parameters and the units of the log")
    optimizer_x = np.asarray(run.x, dtype=float)
    local = refine(crit, optimizer_x)
    refined = bool(local.ssr / 2 < run.fun)
    theta, fun = (local.x, local.ssr / 2) if refined else (optimizer_x, float(run.fun))
    predicted = crit.predict(theta[None])[0]
    residual = crit.measured - predicted
    fit = []
    for i in range(scenario.outputs):
        r, y = residual[crit.start_samples:, i], crit.measured[crit.start_samples:, i]
        ssr, sst = float(np.sum(r * r)), float(np.sum((y - np.mean(y)) ** 2))
        span = float(np.ptp(y))
        rmse = float(np.sqrt(ssr / len(r)))
        fit.append({"rmse": rmse, "nrmse": rmse / span if span > 0 else float("nan"),
                    "r2": 1.0 - ssr / sst if sst > 0 else float("nan")})
    uncertainty = _uncertainty(crit, theta, 2 * fun,
                               crit.measured[crit.start_samples:].size - len(theta))
    x = {k: float(v) for k, v in zip(crit.names, theta)}
    warnings, determined = [], True
    near = at_bound(crit.names, theta, crit.lower, crit.upper)
    if near:
        determined = False
        shown = ", ".join(f"{k} = {x[k]:.6g} in [{lo:g}, {hi:g}]" for k, lo, hi in
                          zip(crit.names, crit.lower, crit.upper) if k in near)
        warnings.append(f"{shown}: at a bound of estimation.parameters: the optimum may lie "
                        "outside, widen the bounds")
    for i, f in enumerate(fit):
        if f["r2"] < 0:
            determined = False
            warnings.append(f"channel {i + 1}: r2 = {f['r2']:.4g} < 0, the model's output is "
                            "farther from the data than their mean")
        elif f["r2"] < R2_WARNING:
            warnings.append(f"channel {i + 1}: r2 = {f['r2']:.4g} < {R2_WARNING:g} (J = "
                            f"{fun:.4g}): a poor fit; check the bounds, the model and "
                            "the units of the data")
    message = run.message
    if refined:
        message += (f"; note: least squares from the {method.upper()} best lowered J from "
                    f"{run.fun:.4g} to {fun:.4g}")
    if isinstance(data, ChannelsOutputErrorData) and data.assumed_zero:
        message += f"; note: {', '.join(data.assumed_zero)} not logged, started from 0"
    message = "\n".join([message, *(f"WARNING: {w}" for w in warnings)])
    return ChannelsEstimationResult(
        x=x, fun=float(fun), nfev=run.nfev, nit=run.nit, method=method,
        success=bool(np.isfinite(run.fun)), message=message, history=run.history,
        form=crit.form,
        bounds={k: (float(lo), float(hi)) for k, lo, hi in zip(crit.names, crit.lower,
                                                               crit.upper)},
        true_values={k: float(scenario.params[k]) for k in crit.names}
        if isinstance(data, ChannelsEquationErrorData) else {},
        at_bound=near, data=data.description,
        settings={"F": spec.F, "CR": spec.CR, "NP": spec.population, "G": spec.generations,
                  "seed": spec.seed, "tol": spec.tol},
        wall_time=elapsed, fun_channels=0.5 * np.sum(residual ** 2, axis=0),
        scales=crit.scales, fit=fit, uncertainty=uncertainty, determined=determined,
        fixed={k: dict(v) for k, v in crit.fixed.items()}, t=np.asarray(data.t),
        measured=crit.measured, predicted=predicted,
        diagnostics={"optimizer_x": {k: float(v) for k, v in zip(crit.names, optimizer_x)},
                     "optimizer_fun": float(run.fun), "refined": refined,
                     "nfev": int(local.nfev)})


def _uncertainty(crit: ChannelsCriterion, theta: np.ndarray, ssr: float, dof: int
                 ) -> dict[str, dict]:
    """Gauss-Newton standard errors and 95 % intervals from the stacked normalised
    residuals: cov = sigma^2 (J_r^T J_r)^-1, sigma^2 = SSR / dof, J_r by central
    differences (step :data:`~smcde.estimation.fit_quality.STEP` of each box width)."""
    from scipy import stats

    steps = STEP * (crit.upper - crit.lower)
    shifted = np.concatenate([theta + np.diag(steps), theta - np.diag(steps)])
    k = len(theta)
    r = crit.residual(shifted)
    with np.errstate(all="ignore"):
        jac = ((r[:k] - r[k:]) / (2 * steps[:, None])).T
    if dof <= 0 or not np.all(np.isfinite(jac)) or not np.isfinite(ssr):
        stderr = np.full(k, np.nan)
    else:
        _, s, vt = np.linalg.svd(jac, full_matrices=False)
        if s[-1] <= s[0] * max(jac.shape) * np.finfo(float).eps:
            stderr = np.full(k, np.inf)
        else:
            stderr = np.sqrt(np.sum((vt.T / s) ** 2, axis=1) * (ssr / dof))
    with np.errstate(invalid="ignore"):
        half = (stats.t.ppf(0.975, dof) if dof > 0 else np.nan) * stderr
    return {name: {"stderr": float(se), "ci95": [float(v - h), float(v + h)],
                   "method": "jacobian"}
            for name, v, se, h in zip(crit.names, theta, stderr, half)}


def with_estimates(scenario: ChannelsScenario, result: ChannelsEstimationResult
                   ) -> ChannelsScenario:
    """The scenario whose controller uses the estimates: ``[controller.params]`` gets each
    estimated value, so f_hat and B_hat (``controller.b_hat``, by default ``plant.b`` at
    those parameters) are evaluated at them; the plant keeps its own values.

    This is what ``controller.b_hat = "estimate"`` does for one input; for many inputs that
    key is not built, this function is the way.

    Raises
    ------
    ScenarioError
        An estimated name that is not a parameter of the scenario.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.scenario_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["g", "0"], ["0", "2"]],
    ...               "u_max": [1.0, 1.0], "params": {"g": 3.0}},
    ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5],
    ...                                                     "params": {"g": 1.0}},
    ...     "estimation": {"parameters": {"g": [0.5, 5.0]}, "population": 6,
    ...                    "generations": 10, "samples": 50}})
    >>> round(with_estimates(sc, smcde.estimate(sc)).controller_params["g"], 9)
    3.0
    """
    unknown = [k for k in result.x if k not in scenario.params]
    if unknown:
        raise ScenarioError(f"with_estimates: {', '.join(unknown)} not in [plant.params] of "
                            f"{scenario.name!r}; the estimate belongs to another scenario")
    given = dict(scenario.controller_params)
    given.update(result.x)
    return scenario.with_values({"controller.params": given})

