"""A scenario resolved once: the problem every later layer works on.

:func:`smcde.resolve` turns a validated :class:`~smcde.scenario.spec.Scenario`
into a frozen :class:`Problem` (through :func:`build_problem`, once any estimate
is made): the true plant with its parsed f and d, y_d and its
derivatives, the controller's b_hat and f-hat parameters (and where each came
from), the disturbance bound D, and the time-only signals on the sample grid.
Simulation, batches, feasibility, metrics, identification and figures take a
Problem; nothing after it parses scenario text again.

``controller.b_hat = "estimate"`` needs an estimate first; that is orchestrated
above the model (:func:`smcde.resolve` runs the estimation, then calls
:func:`build_problem` with its result).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from ..control.laws import perturbation_rate, resolve_gains, used_gains
from ..control.noise_layer import layer_floor, layer_widens, noise_layer, stationary_s_std
from ..control.observers.extended_kalman import process_variance
from ..control.observers.registry import declaration
from ..control.sensing import ObserverValues, resolve_observer, used_observer_gains
from ..errors import ScenarioError
from ..scenario.compiled import numpy_function, on_uniform_grid
from ..scenario.expressions import T, state_symbols
from ..scenario.schema import MAX_STEPS
from ..scenario.spec import Scenario
from ..scenario.value_checks import MAX_GRID_SECONDS, MAX_POINTS, evaluation_time
from .plant import Plant
from .reference import Reference
from .stiffness import Stiffness, choose_substeps, spectral_radius

#: ``build_problem`` is not exported: it is the builder behind :func:`smcde.resolve`,
#: the one public resolver (which estimates first when ``b_hat = "estimate"``)
__all__ = ["Problem", "ControllerValues", "B_AT_PARAMS"]

#: The source of a b_hat computed from ``plant.b``'s expression at the controller's
#: parameter values (f-hat's): a batch that varies those values changes b_hat with them.
B_AT_PARAMS = "plant.b at the controller's parameters"


@dataclass(frozen=True)
class ControllerValues:
    """The numbers the controller uses for the unknowns, and where each came from.

    Attributes
    ----------
    b_hat : float
        The estimate of b in v = M / b_hat (Eq. 14) and in Eq. 11.
    params : dict of str to float
        f-hat: the controller's value of every parameter of ``plant.f``.
    sources : dict of str to str
        ``"b_hat"`` and each parameter name -> ``"controller.b_hat"`` /
        ``"controller.params"`` (given), ``"plant.b (default)"`` /
        :data:`B_AT_PARAMS` (``plant.b`` an expression, evaluated at ``params``, with
        `` (de)`` when they were estimated) /
        ``"plant.params (default)"`` (a perfect model, as in the paper), or
        ``"estimated (de)"`` (the method that produced it).
    estimation : object or None
        The :class:`~smcde.estimation.estimate.EstimationResult` the estimates came
        from, when they were estimated.
    gains : dict of str to float
        Every gain of :data:`smcde.scenario.codes.GAIN_KEYS` (k1, k2, antiwindup_gain,
        deadzone, aux_gain, aux_threshold): given, or defaulted
        (:func:`smcde.control.laws.resolve_gains`).
    gain_sources : dict of str to str
        For each gain, ``"controller.<name>"`` or the rule of its default.
    """

    b_hat: float
    params: dict[str, float]
    sources: dict[str, str]
    estimation: Any = field(default=None, repr=False)
    gains: dict[str, float] = field(default_factory=dict)
    gain_sources: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Problem:
    """One scenario, resolved: parsed, differentiated, defaulted and sampled once.

    Attributes
    ----------
    scenario : Scenario
        The scenario as it runs: numeric ``controller.b_hat`` and every f-hat value
        in ``controller.params`` (loading its TOML and resolving it again gives the
        same Problem).
    plant : Plant
    reference : Reference
    controller : ControllerValues
    f_hat : sympy.Expr
        The controller's model of f, f-hat parameters substituted.
    t : ndarray, shape (N,)
        Sample times t_k = k Ts.
    yd : ndarray, shape (N, n + 1)
        y_d^(0..n) at t_k.
    d_fine : ndarray, shape (2 S (N - 1) + 1,)
        d(t) at the RK4 stage times (spacing h / 2, h = Ts / S).
    disturbance_bound : float
        D: ``plant.disturbance_bound``, or max |d| over the run (on ``d_fine``).
    disturbance_bound_source : str
        ``"scenario"`` or ``"max |d| over the run"``.
    stiffness : Stiffness
        The plant's fastest mode and the RK4 steps per sample S chosen for it
        (``simulation.substeps``, :mod:`smcde.model.stiffness`).
    observer : ObserverValues
        The observer that runs (``controller.observer`` resolved) and its gains
        (:mod:`smcde.control.sensing`).
    """

    scenario: Scenario
    plant: Plant
    reference: Reference
    controller: ControllerValues
    f_hat: sp.Expr
    t: NDArray[np.float64] = field(repr=False)
    yd: NDArray[np.float64] = field(repr=False)
    d_fine: NDArray[np.float64] = field(repr=False)
    disturbance_bound: float
    disturbance_bound_source: str
    stiffness: Stiffness
    observer: ObserverValues = field(default=None, repr=False)

    @property
    def order(self) -> int:
        """n."""
        return self.plant.order

    def with_commands(self, commands: np.ndarray) -> Problem:
        """This problem with its reference filter fed ``commands`` (one per sample, e.g. a
        rig's logged setpoints) instead of the samples of ``reference.command``: y_d^(0..n)
        is the filter's output on them. Everything resolved from the scenario's own
        reference (default gains, the observer's settings, the stiffness) is kept.

        Raises
        ------
        ValueError
            See :meth:`Reference.with_commands`.
        """
        reference = self.reference.with_commands(commands)
        return replace(self, reference=reference, yd=reference.table)

    @property
    def sample_time(self) -> float:
        """Ts, seconds."""
        return float(self.scenario.simulation.sample_time)

    @property
    def substeps(self) -> int:
        """RK4 steps per sample, S (resolved from ``"auto"`` when so written)."""
        return self.stiffness.substeps

    @property
    def disturbance(self) -> NDArray[np.float64]:
        """d(t_k) at the sample times, shape (N,)."""
        return self.d_fine[:: 2 * self.substeps]

    @cached_property
    def p_true(self) -> NDArray[np.float64]:
        """True parameter values in the order of ``plant.parameters``."""
        return np.array([self.plant.values[k] for k in self.plant.parameters], dtype=float)

    @cached_property
    def p_hat(self) -> NDArray[np.float64]:
        """f-hat parameter values in the order of ``plant.parameters``."""
        return np.array([self.controller.params[k] for k in self.plant.parameters],
                        dtype=float)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _check_disturbance_cost(plant: Plant, stages: int, t_final: float) -> None:
    """Refuse a d(t) whose evaluation at every RK4 stage time would take too long.

    NumPy's time on :data:`~smcde.scenario.value_checks.MAX_POINTS` points, scaled to
    the stage grid, against :data:`~smcde.scenario.value_checks.MAX_GRID_SECONDS`.
    """
    if stages <= MAX_POINTS or plant.disturbance.is_number:
        return
    probe = np.linspace(0.0, t_final, MAX_POINTS)
    predicted = evaluation_time(plant.disturbance, probe) * stages / MAX_POINTS
    if predicted > MAX_GRID_SECONDS:
        raise ScenarioError(f"plant.disturbance: evaluating d(t) at the {stages} RK4 stage "
                            f"times of the run would take about {predicted:.0f} s, more than "
                            f"{MAX_GRID_SECONDS:g} s: shorten simulation.t_final, lengthen "
                            "simulation.sample_time, or simplify d")


def build_problem(scenario: Scenario, *, b_hat: float | None = None,
                  params_hat: dict[str, float] | None = None, estimation: Any = None,
                  method: str | None = None) -> Problem:
    """Build the :class:`Problem` of a validated scenario (the builder of :func:`smcde.resolve`).

    Use :func:`smcde.resolve`, which estimates first when ``controller.b_hat =
    "estimate"`` and calls this with the estimate.

    Parameters
    ----------
    scenario : Scenario
    b_hat : float, optional
        The estimate of b, required when ``controller.b_hat = "estimate"`` (and only
        then: a scenario's own b_hat is not overridden silently).
    params_hat : dict, optional
        Estimated f parameters; the others come from ``[controller.params]``, else
        the true ``[plant.params]``.
    estimation : EstimationResult, optional
        Where ``b_hat`` and ``params_hat`` came from (kept for reports).
    method : str, optional
        The method that estimated them, for the sources (default: ``estimation.method``).

    Returns
    -------
    Problem

    Raises
    ------
    ScenarioError
        ``b_hat = "estimate"`` without an estimate, or an estimate for a scenario
        with a fixed b_hat.

    Examples
    --------
    >>> from smcde import scenario_from_dict
    >>> problem = build_problem(scenario_from_dict({
    ...     "plant": {"order": 1, "b": 2.0, "u_max": 1.0},
    ...     "reference": {"y_d": "sin(t)"}, "controller": {"eta": 0.5}}))
    >>> problem.controller.b_hat, problem.controller.sources["b_hat"]
    (2.0, 'plant.b (default)')
    >>> problem.scenario.controller.b_hat   # the scenario as it runs: b_hat written out
    2.0
    """
    c, p = scenario.controller, scenario.plant
    # with b an expression of the parameters, estimating them estimates b_hat too
    through = c.b_hat == "estimate" and b_hat is None and p.b_expression != "" and \
        bool(set(params_hat or {}) & set(Plant.from_scenario(scenario).b_parameters))
    if (c.b_hat == "estimate") != (b_hat is not None or through):
        raise ScenarioError(
            "controller.b_hat = 'estimate': an estimate of b is needed first "
            "(smcde.resolve and smcde.simulate run the estimation)" if b_hat is None else
            f"controller.b_hat = {c.b_hat:g} is fixed: an estimate cannot replace it; set "
            "controller.b_hat = \"estimate\" to use one")
    written = scenario.raw.get("controller", {}) if isinstance(scenario.raw, dict) else {}
    est_method = method or getattr(estimation, "method", None) or "estimate"
    sources = {}
    params_hat = dict(params_hat or {})
    params = {}
    for name in sorted(p.params):
        if name in params_hat:
            params[name], sources[name] = float(params_hat[name]), f"estimated ({est_method})"
        elif name in c.params:
            params[name], sources[name] = float(c.params[name]), "controller.params"
        else:
            params[name], sources[name] = float(p.params[name]), "plant.params (default)"
    if through:  # the expression of b at the estimated (and the controller's) values
        b_hat = Plant.from_scenario(scenario).b_at(params)
        sources["b_hat"] = f"{B_AT_PARAMS} ({est_method})"
    elif b_hat is None:
        b_hat = float(c.b_hat)
        sources["b_hat"] = "controller.b_hat" if "b_hat" in written else \
            B_AT_PARAMS if p.b_expression else "plant.b (default)"
    else:
        sources["b_hat"] = f"estimated ({est_method})"
    ran = scenario.with_controller(b_hat, params)
    plant, reference = Plant.from_scenario(ran), Reference.from_scenario(ran)
    sim = ran.simulation
    count, ts = sim.n_samples, float(sim.sample_time)
    t = np.arange(count) * ts
    # y_d^(0..n) and d on their grids are kept across calls (an unchanged expression is
    # not evaluated again: scenario/compiled.py)
    yd = reference.table if reference.commanded else \
        on_uniform_grid(("y_d", reference.derivatives), count, ts, reference.evaluate)
    radius, at_time = spectral_radius(plant.f_true, plant.order, yd, t, plant.x0)
    stiffness = choose_substeps(sim.substeps, ts, radius, at_time,
                                allow_unstable=sim.allow_unstable_step)
    substeps = stiffness.substeps
    if (count - 1) * substeps > MAX_STEPS:
        raise ScenarioError(f"simulation.t_final = {sim.t_final:g}: {count - 1} samples x "
                            f"{substeps} RK4 steps (chosen for the stiffness, rho = "
                            f"{radius:.4g} 1/s) exceed {MAX_STEPS:.0e} integration steps")
    h = ts / substeps
    stages = 2 * substeps * (count - 1) + 1
    _check_disturbance_cost(plant, stages, t[-1])
    d_fine = on_uniform_grid(("d", plant.disturbance), stages, h / 2,
                             plant.disturbance_on_grid)
    bad = np.flatnonzero(~np.isfinite(d_fine))
    if bad.size:
        raise ScenarioError(f"plant.disturbance = {p.disturbance!r} is not finite at "
                            f"t = {bad[0] * h / 2:g} s (and {bad.size - 1} more stage times of "
                            "the run): d(t) must be defined over the whole run")
    if p.disturbance_bound is not None:
        bound, source = float(p.disturbance_bound), "scenario"
    else:
        bound, source = float(np.max(np.abs(d_fine))), "max |d| over the run"
    rate = perturbation_rate(d_fine, h / 2)
    rate2 = perturbation_rate(np.diff(d_fine) / (h / 2), h / 2) if d_fine.size > 2 else 0.0
    gains, gain_sources = resolve_gains(
        ran.controller, disturbance_bound=bound, rate=rate, b_hat=float(b_hat),
        sample_time=ts, mu=float(ran.reference.mu), input_span=plant.u_max - plant.u_min)
    ran = ran.with_gains({name: gains[name] for name in
                          used_gains(ran.controller.law, ran.controller.compensation)})
    observer = resolve_observer(ran, yd=yd, f_hat_max=lambda: _max_on_reference(
        plant.f_at(params), plant.order, yd, t), b_hat=float(b_hat), disturbance_bound=bound,
        rate=rate, rate2=rate2)
    if ran.sensor.present:  # the scenario as it ran names its observer and its settings
        pinned = {name: observer.gains[name] for name in used_observer_gains(observer.kind)}
        if "observer_measurement_noise" in pinned and \
                np.ptp(observer.measurement_noise) > 0:  # channels differ: each its own
            pinned["observer_measurement_noise"] = tuple(observer.measurement_noise.tolist())
        ran = ran.with_observer(observer.kind, pinned,
                                _observer_settings(ran, observer, plant.f_at(params), yd, t))
    return Problem(
        scenario=ran, plant=plant, reference=reference,
        controller=ControllerValues(b_hat=float(b_hat), params=params, sources=sources,
                                    estimation=estimation, gains=gains,
                                    gain_sources=gain_sources),
        f_hat=plant.f_at(params), t=_readonly(t), yd=_readonly(yd),
        d_fine=_readonly(d_fine), disturbance_bound=bound, disturbance_bound_source=source,
        stiffness=stiffness, observer=observer)


def _observer_settings(ran: Scenario, observer: ObserverValues, f_hat: sp.Expr,
                       yd: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """The Kalman filter's disturbance order and d_hat setting, and the boundary layer a
    noisy sensor needs when the scenario leaves it out (:mod:`smcde.control.noise_layer`).
    A layer left out is pinned even where the rule does not apply, so that a variant
    whose sensor or filter gains change (``BatchResult.scenario_of``) keeps it."""
    c = ran.controller
    out: dict[str, Any] = {}
    if c.boundary_layer_default:
        out["boundary_layer"] = float(c.boundary_layer)
        observer.gain_sources["boundary_layer"] = "default: 0.05"
    if not declaration(observer.code).estimates_disturbance:
        return out
    out.update(observer_disturbance_order=observer.disturbance_order,
               disturbance_feedforward=observer.feedforward)
    if layer_widens(ran, observer.code):
        ts = float(ran.simulation.sample_time)
        q = float(process_variance(observer.gains["observer_process_noise"], ts))
        sigma_s = stationary_s_std(f_hat, c.c, ran.sensor.measured,
                                   observer.disturbance_order, ts, q,
                                   np.square(observer.measurement_noise), yd, t)
        phi, rule = noise_layer(sigma_s, layer_floor(c.c, float(ran.reference.mu)))
        observer.gain_sources["boundary_layer"] = rule
        out["boundary_layer"] = float(phi)
    return out


def _max_on_reference(expr: sp.Expr, n: int, yd: np.ndarray, t: np.ndarray) -> float:
    """max |expr| at x = (y_d, ..., y_d^(n-1)), over the finite values (0 if none)."""
    fn = numpy_function(expr, (*state_symbols(n), T))
    with np.errstate(all="ignore"):
        values = np.broadcast_to(np.asarray(fn(*yd[:, :n].T, t), dtype=float), t.shape)
    finite = np.abs(values[np.isfinite(values)])
    return float(finite.max()) if finite.size else 0.0
