"""The optimisation criterion J of Eq. 10, for a whole population at once.

J(theta) = 1/2 sum_i (y_i - y_hat_i(theta))^2, with

* equation-error data (Eq. 9): y_i the measured x_n'(t_i) and
  y_hat_i = f(x(t_i), t_i; theta) + b u_i; or, when the file gives
  Y = x_n' - f directly, y_i = Y_i and y_hat_i = b u_i (Eq. 9 as printed);
* output-error data: y_i the logged output and y_hat_i the output of the model
  simulated under the logged input (zero-order hold) from the logged initial state;
  or, with ``estimation.formulation = "multiple-shooting"``, restarted from the
  logged state at the start of every segment (:mod:`smcde.estimation.shooting`).

``estimation.formulation = "auto"`` lets the data decide (a ``t, u, y`` log: output
error; the experiment or a ``u, Y`` file: equation error); a named form must fit the
data, or :class:`~smcde.errors.ScenarioError` says what it needs.

The disturbance is unknown to the model (as in the paper) unless
``estimation.known_disturbance = true``: then the scenario's d(t) is part of the
model (subtracted from the equation-error target, added in the output-error
simulation).

theta holds b and/or named parameters of f. The parameters that are not estimated
take the controller's knowledge, the values its f-hat uses: ``[controller.params]``
where given, else ``[plant.params]`` (a scenario without a controller value says the
controller knows the true one); :func:`~smcde.estimation.knowledge.model_knowledge`
says which came from where, and the result records it (``fixed`` of
estimation.json). When ``plant.b`` is an expression of the parameters
(b = kt / (Rm Jr)), estimating a parameter b depends on moves b with it: b(theta) is
the expression with the estimated values and the others at those known values, as f
takes them (:mod:`smcde.estimation.gain`); b itself and a parameter of its
expression cannot both be estimated. Where y_hat is linear in theta (the
equation-error form with f linear in its unknown parameters), the criterion also
carries the regressors, so least squares gives the exact minimiser.

One function per form computes the residuals y_i - y_hat_i(theta) of a population;
J (:attr:`Criterion.evaluate`) and the fit at one theta (:meth:`Criterion.residuals`,
for the fit quality and the uncertainty of :mod:`smcde.estimation.fit_quality`) are
both built on it, so the model is written once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from ..errors import DataError, ScenarioError
from ..model.plant import Plant, substitute
from ..scenario.spec import Scenario
from .gain import input_gain, linear_gain
from .identification import (
    EquationErrorData,
    Integrator,
    OutputErrorData,
    experiment_model,
    model_function,
)
from .knowledge import model_knowledge
from .optimizers import Objective
from .shooting import shooting_residual

__all__ = ["Criterion", "build_criterion"]



@dataclass(frozen=True)
class Criterion(Objective):
    """J of Eq. 10 over a box of parameters: an :class:`~smcde.estimation.optimizers.Objective`
    with the residuals behind it.

    Attributes
    ----------
    names, lower, upper, evaluate, regressors, offset, target
        As for :class:`~smcde.estimation.optimizers.Objective`: the parameters of
        ``[estimation.parameters]``, their bounds, J, and the linear model when y_hat
        = offset + regressors @ theta.
    form : str
        ``"equation-error"``, ``"output-error"`` or ``"multiple-shooting"``.
    residual : callable or None
        ``residual(theta) -> r`` with theta (P, k) and r = y - y_hat(theta) of shape
        (P, N); ``evaluate`` is 1/2 sum r^2 (Eq. 10).
    measured : ndarray, shape (N,), or None
        The measured y_i that ``residual`` subtracts the model from.
    residual_from_start : callable or None
        Output error only: ``residual_from_start(theta, y0)`` with y0 of shape (P,), the
        residuals of the model started from x_1(0) = y0 instead of the logged y_0 (a
        measured sample too: its noise enters every y_hat_i, see
        :mod:`smcde.estimation.fit_quality`).
    fixed : dict of str to dict
        The model's values of what is not estimated, ``{name: {"value", "source"}}``
        (:func:`model_knowledge`).
    """

    residual: Callable[[np.ndarray], np.ndarray] | None = None
    measured: NDArray[np.float64] | None = None
    residual_from_start: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    fixed: dict = dataclasses.field(default_factory=dict)

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured y and the model's y_hat at one parameter vector.

        Parameters
        ----------
        theta : ndarray, shape (k,)
            In the order of :attr:`names`.

        Returns
        -------
        measured, predicted : ndarray, shape (N,)
            y_i and y_hat_i(theta): the logged output and the simulated one (output
            error), or x_n' (or Y) and f + b u (or b u) (equation error). Their
            difference is the residual of J (Eq. 10); non-finite where the model diverged.

        Raises
        ------
        ValueError
            If this criterion is not a sum of squares (no ``residual``).

        Examples
        --------
        >>> import numpy as np, smcde
        >>> from smcde.estimation.identification import run_experiment
        >>> sc = smcde.load_scenario("paper-motor")
        >>> crit = build_criterion(sc, run_experiment(sc))
        >>> y, y_hat = crit.residuals(np.array([23.0]))
        >>> float(np.max(np.abs(y - y_hat)))
        0.0
        """
        if self.residual is None or self.measured is None:
            raise ValueError(f"this {self.form} criterion is not a sum of squared residuals")
        theta = np.asarray(theta, dtype=float).reshape(1, len(self.names))
        with np.errstate(all="ignore"):
            return self.measured.copy(), self.measured - self.residual(theta)[0]


def _half_sse(residual: Callable[[np.ndarray], np.ndarray]
              ) -> Callable[[np.ndarray], np.ndarray]:
    """J = 1/2 sum_i r_i^2 (Eq. 10) of a residual function, +inf where not finite."""
    def evaluate(theta: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            value = 0.5 * np.sum(np.square(residual(theta)), axis=-1)
        return np.where(np.isfinite(value), value, np.inf)
    return evaluate


def build_criterion(scenario: Scenario, data: EquationErrorData | OutputErrorData
                    ) -> Criterion:
    """J for the parameters of ``[estimation.parameters]`` on the given data.

    Raises
    ------
    ScenarioError
        If no parameter is to be estimated, or a parameter other than b is asked
        for on data that give Y = x_n' - f directly.

    References
    ----------
    Eqs. 9 and 10.

    Examples
    --------
    >>> import numpy as np, smcde
    >>> from smcde.estimation.identification import run_experiment
    >>> sc = smcde.load_scenario("paper-motor")
    >>> crit = build_criterion(sc, run_experiment(sc))
    >>> crit.names, crit.form, float(crit.evaluate(np.array([[23.0]]))[0])
    (('b',), 'equation-error', 0.0)
    """
    bounds = scenario.estimation.parameters
    if not bounds:
        raise ScenarioError("estimation.parameters: no parameter to estimate; give bounds, "
                            "e.g. b = [1.0, 50.0]")
    names = tuple(bounds)
    _check_formulation(scenario.estimation.formulation, data)
    _check_well_posed(data, names)
    lower = np.array([bounds[k][0] for k in names])
    upper = np.array([bounds[k][1] for k in names])
    free = [k for k in names if k != "b"]
    plant, fixed = model_knowledge(scenario, names)
    b_known = _known_b(scenario, names, plant)
    gain = input_gain(plant, names, b_known)
    known_d = scenario.estimation.known_disturbance
    if isinstance(data, OutputErrorData) and \
            scenario.estimation.formulation == "multiple-shooting":
        integrator = Integrator(plant)
        substeps = scenario.simulation.substeps
        if substeps == "auto":
            substeps = integrator.substeps_for(data.t, data.x0)
        shooting = shooting_residual(integrator, substeps, known_d, data, names, gain,
                                     scenario.estimation.segment_samples)
        return Criterion(names, lower, upper, _half_sse(shooting), "multiple-shooting",
                         residual=shooting, measured=data.y, fixed=fixed)
    if isinstance(data, OutputErrorData):
        from_start = _output_error(plant, scenario.simulation.substeps, known_d, data, names,
                                   gain)

        def residual(theta: np.ndarray) -> np.ndarray:
            return from_start(theta, None)

        return Criterion(names, lower, upper, _half_sse(residual), "output-error",
                         residual=residual, measured=data.y, residual_from_start=from_start,
                         fixed=fixed)
    if data.x is None:
        if free:
            raise ScenarioError(f"estimation.parameters: {', '.join(free)} cannot be estimated "
                                "from a file with columns u, Y (Y = x_n' - f already has f "
                                "subtracted); give t, u and the state, or estimate b only")
        target, offset, regressors = data.target, np.zeros_like(data.u), data.u[:, None]
    else:
        target = data.target
        if known_d:  # the model knows d(t): take it out of the target
            target = target - plant.disturbance_on_grid(data.t)
        offset, regressors = _linear_parts(plant, data, names, free, b_known)

    def residual_linear(theta: np.ndarray) -> np.ndarray:
        return target[None, :] - offset[None, :] - theta @ regressors.T

    if regressors is not None:
        rank = np.linalg.matrix_rank(regressors)
        if rank < len(names):
            raise DataError("identification data", f"the regressors of {', '.join(names)} have "
                            f"rank {rank} < {len(names)}: the parameters cannot be told apart "
                            "from these data (a constant or proportional input?); excite the "
                            "plant differently")
        return Criterion(names, lower, upper, _half_sse(residual_linear), "equation-error",
                         regressors, offset, target, residual=residual_linear, measured=target,
                         fixed=fixed)
    f = experiment_model(plant, free)
    x_cols = list(data.x.T)
    f_cols = [names.index(k) for k in free]

    def residual_nonlinear(theta: np.ndarray) -> np.ndarray:
        b = gain(theta)
        params = [theta[:, j][:, None] for j in f_cols]
        with np.errstate(all="ignore"):
            pred = f(*[c[None, :] for c in x_cols], data.t[None, :], *params) \
                + b[:, None] * data.u[None, :]
            return target[None, :] - pred

    return Criterion(names, lower, upper, _half_sse(residual_nonlinear), "equation-error",
                     residual=residual_nonlinear, measured=target, fixed=fixed)


def _check_formulation(formulation: str, data: EquationErrorData | OutputErrorData) -> None:
    """Refuse a named formulation that these data cannot be fitted by."""
    logged_run = isinstance(data, OutputErrorData)
    if formulation == "equation-error" and logged_run:
        raise ScenarioError("estimation.formulation = 'equation-error' needs x_n' (or Y) at "
                            f"every sample; {data.description} gives t, u, y: use "
                            "output-error or multiple-shooting")
    if formulation in ("output-error", "multiple-shooting") and not logged_run:
        raise ScenarioError(f"estimation.formulation = {formulation!r} needs a logged run "
                            f"with columns t, u, y (--data FILE); {data.description} is "
                            "equation-error data: use equation-error or auto")


def _check_well_posed(data: EquationErrorData | OutputErrorData,
                      names: tuple[str, ...]) -> None:
    """Refuse data from which the parameters cannot be identified, before any optimiser."""
    u = data.u
    if len(u) < len(names):
        raise DataError("identification data", f"{len(u)} samples for {len(names)} unknowns "
                        f"({', '.join(names)}): need at least as many samples as unknowns")
    if "b" in names and np.all(u == 0):
        raise DataError("identification data", "the input u is identically 0: b cannot be "
                        "identified; use an excitation that moves the input")
    if len(names) > 1 and np.ptp(u) == 0:
        raise DataError("identification data", f"the input is constant ({u[0]:g}) with "
                        f"{len(names)} unknowns: they cannot be told apart; use a varying "
                        "excitation")


def _known_b(scenario: Scenario, names: tuple[str, ...], plant: Plant) -> float:
    if "b" in names:
        return float("nan")
    if scenario.plant.b_expression:  # b = the expression, at the model's values as f's
        return float(plant.b)
    b_hat = scenario.controller.b_hat
    if b_hat == "estimate":
        raise ScenarioError("estimation.parameters: controller.b_hat = 'estimate' but b has no "
                            "bounds; add b = [lower, upper]")
    return float(b_hat)


def _linear_parts(plant: Plant, data: EquationErrorData, names: tuple[str, ...],
                  free: list[str], b_known: float
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """Offset and regressors if f(x, t; theta) + b u is linear in theta, else (.., None)
    (b included: an expression of ``plant.b`` linear in theta adds its slopes times u).

    The test is bounded in time (no ``sp.simplify`` of user input, which never ends on
    e.g. sin(a*x1 + cos(a*x2 + ...))). f is linear in theta iff every first derivative
    df/dtheta_k is free of theta. SymPy's automatic canonical form decides most cases
    by the free symbols alone; when a derivative still contains theta symbolically
    (a cancellation SymPy did not make), it is evaluated on (at most 200 of) the data
    at three pseudo-random theta around the declared values (fixed seed): equal
    columns (relative 1e-9) mean linear. A nonlinearity below that tolerance over the
    data is treated as linear.
    """
    known = {k: v for k, v in plant.values.items() if k not in free}
    expr = plant.f_at(known)
    syms = {k: sp.Symbol(k, real=True) for k in free}
    theta = set(syms.values())

    def on_data(e: sp.Expr, rows: slice = slice(None), params: tuple[float, ...] = ()
                ) -> np.ndarray:
        fn = model_function(e, plant.order, free if params else [])
        with np.errstate(all="ignore"):
            return np.broadcast_to(np.asarray(fn(*data.x[rows].T, data.t[rows], *params),
                                              dtype=float), data.t[rows].shape).astype(float)

    firsts = {k: sp.diff(expr, syms[k]) for k in free}
    if any(d.free_symbols & theta for d in firsts.values()):
        rng = np.random.default_rng(0)
        centre = np.array([plant.values.get(k, 1.0) for k in free], dtype=float)
        points = [centre * rng.uniform(0.5, 1.5, len(free)) + rng.uniform(-1, 1, len(free))
                  for _ in range(3)]
        rows = slice(None, None, max(1, len(data.t) // 200))
        for d in firsts.values():
            if not d.free_symbols & theta:
                continue
            cols = [on_data(d, rows, tuple(p)) for p in points]
            scale = max(1.0, *(float(np.max(np.abs(c), initial=0.0)) for c in cols))
            if not all(np.all(np.isfinite(c)) for c in cols) or any(
                    np.max(np.abs(c - cols[0]), initial=0.0) > 1e-9 * scale for c in cols):
                return np.zeros_like(data.u), None
        mid = dict(zip(free, (float(v) for v in points[0])))
        firsts = {k: substitute(d, mid) for k, d in firsts.items()}

    gain = linear_gain(plant, free, known, syms)
    if gain is None:
        return np.zeros_like(data.u), None
    b_offset, b_slopes = gain
    offset = on_data(substitute(expr, dict.fromkeys(free, 0.0)))
    columns = []
    for name in names:
        columns.append(data.u if name == "b" else
                       on_data(firsts[name]) + b_slopes.get(name, 0.0) * data.u)
    if "b" not in names:
        offset = offset + (b_known if b_offset is None else b_offset) * data.u
    return offset, np.column_stack(columns)


def _output_error(plant: Plant, substeps: int | str, known_d: bool, data: OutputErrorData,
                  names: tuple[str, ...], gain: Callable[[np.ndarray], np.ndarray]
                  ) -> Callable[[np.ndarray, np.ndarray | None], np.ndarray]:
    """Residuals y_i - x_1(t_i; theta) of the model simulated under the logged input,
    from the logged initial state or (``y0`` not None) with x_1(0) = y0."""
    integrator = Integrator(plant)
    if substeps == "auto":  # chosen once for the log, not again at every evaluation
        substeps = integrator.substeps_for(data.t, data.x0)
    f_cols = {k: names.index(k) for k in names if k != "b"}

    def residual(theta: np.ndarray, y0: np.ndarray | None) -> np.ndarray:
        b = gain(theta)
        x0 = data.x0
        if y0 is not None:
            x0 = np.tile(np.asarray(data.x0, dtype=float), (len(theta), 1))
            x0[:, 0] = y0
        x = integrator.run({k: theta[:, j] for k, j in f_cols.items()}, b, data.t, data.u,
                           x0, substeps=substeps, disturbance=known_d)
        with np.errstate(all="ignore"):
            return data.y[None, :] - x[:, :, 0]

    return residual
