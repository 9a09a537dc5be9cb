"""The identification experiment and the data the criterion J is computed on (Eq. 9).

The experiment drives the *true* plant of a scenario open loop with an excitation
inside the actuator limits (multisine by default, PRBS, or an expression of t),
samples N points and records, for the equation-error form of Eq. 9,

    x_n'(t_i) = f(x(t_i), t_i) + b u_i (+ d(t_i) if the disturbance is on),

optionally with Gaussian measurement noise on x_n'. With clean data and no
disturbance, Y_i = x_n'(t_i) - f(x(t_i), t_i) = b u_i exactly, so J -> 0 at the
true parameters: that is the paper's setting (its Figure 3 reaches J = 0).

The same open-loop integrator, vectorised over a population of parameter sets,
serves the output-error form (a model simulated under a logged input).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from ..engine.integrate import open_loop
from ..model.plant import Plant
from ..model.stiffness import choose_substeps, spectral_radius
from ..scenario.compiled import numpy_function
from ..scenario.expressions import T, evaluate_on_grid, parse_expression, state_symbols
from ..scenario.program import compile_program
from ..scenario.spec import Scenario

__all__ = [
    "EquationErrorData",
    "OutputErrorData",
    "excitation_signal",
    "run_experiment",
    "model_function",
    "stage_times",
    "Integrator",
    "experiment_model",
]


@dataclass(frozen=True)
class EquationErrorData:
    """Samples for the equation-error criterion (Eq. 9).

    Attributes
    ----------
    t, u : ndarray, shape (N,)
        Sample times and applied input.
    x : ndarray, shape (N, n) or None
        Measured state; None when the file gave Y = x_n' - f directly.
    target : ndarray, shape (N,)
        Measured x_n'(t_i) when ``x`` is given (model f(x, t) + b u), otherwise
        Y_i = x_n'(t_i) - f(x(t_i), t_i) (model b u, Eq. 9 as printed).
    description : str
        Where the data came from (experiment settings or file), for reports.
    """

    t: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64] | None
    target: NDArray[np.float64]
    description: str


@dataclass(frozen=True)
class OutputErrorData:
    """A logged run for the output-error criterion: input u, output y, initial state.

    Attributes
    ----------
    t, u, y : ndarray, shape (N,)
    x0 : ndarray, shape (n,)
        Initial state of the model: x_1(0) = y[0], the others from the logged
        columns x_2..x_n when present, else 0 (listed in ``assumed_zero``).
    assumed_zero : tuple of str
        Initial states not in the log and taken as 0.
    description : str
    states : ndarray, shape (N, n), or None
        The logged state at every sample (column 0 is y, the others ``x_2..x_n``)
        when the log has every ``x_k``, else None; multiple shooting starts each
        segment from it.
    """

    t: NDArray[np.float64]
    u: NDArray[np.float64]
    y: NDArray[np.float64]
    x0: NDArray[np.float64]
    assumed_zero: tuple[str, ...]
    description: str
    states: NDArray[np.float64] | None = None


def excitation_signal(kind: str | sp.Expr, t: np.ndarray, amplitude: float,
                      rng: np.random.Generator) -> np.ndarray:
    """The excitation input on the sample grid, |u| <= amplitude.

    Parameters
    ----------
    kind : str
        ``"multisine"`` (six sines at multiples of 1/T with random phases, scaled so
        max |u| = amplitude), ``"prbs"`` (a random binary sequence +-amplitude,
        each level held for N/40 samples, at least one), or an expression of t
        (used as written: ``amplitude`` does not apply, the actuator clips it), also
        as the parsed SymPy expression.
    t : ndarray, shape (N,)
    amplitude : float
    rng : numpy.random.Generator
        Phases or switching; the same generator state gives the same signal.
    """
    count = len(t)
    span = (t[-1] - t[0]) + (t[1] - t[0] if count > 1 else 1.0)
    if kind == "multisine":
        harmonics = np.array([1, 2, 3, 5, 8, 13])
        phases = rng.uniform(0, 2 * np.pi, size=len(harmonics))
        u = np.sin(2 * np.pi * np.outer(t - t[0], harmonics) / span + phases).sum(axis=1)
        peak = np.max(np.abs(u))
        return amplitude * u / peak if peak > 0 else u
    if kind == "prbs":
        hold = max(1, count // 40)
        levels = rng.choice([-1.0, 1.0], size=count // hold + 1)
        return amplitude * np.repeat(levels, hold)[:count]
    expr = kind if isinstance(kind, sp.Expr) else parse_expression(
        kind, key="estimation.excitation", allow_state=False).expr
    return evaluate_on_grid(expr, t)


def model_function(expr: sp.Expr, order: int, free: list[str]) -> Callable[..., np.ndarray]:
    """f as a NumPy callable ``f(x1, ..., xn, t, *free_params)``, broadcasting."""
    syms = [sp.Symbol(name, real=True) for name in free]
    return numpy_function(expr, (*state_symbols(order), T, *syms))


def stage_times(t: np.ndarray, substeps: int) -> np.ndarray:
    """The RK4 stage times of every interval of ``t`` (layout of :mod:`smcde.engine.integrate`)."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return t.copy()
    h = np.diff(t) / substeps
    offsets = np.arange(2 * substeps) * 0.5
    inner = (t[:-1, None] + offsets[None, :] * h[:, None]).ravel()
    return np.append(inner, t[-1])


class Integrator:
    """Open-loop integration of a plant's f for a population of parameter sets.

    The stack program of f is compiled once; :meth:`run` integrates P members with
    the one RK4 routine of the closed loop (:func:`smcde.engine.integrate.open_loop`).

    Parameters
    ----------
    plant : Plant
    """

    def __init__(self, plant: Plant):
        self.plant = plant
        self.program = compile_program(plant.f, state_symbols(plant.order), plant.parameters)

    def run(self, params: Mapping[str, np.ndarray] | np.ndarray, b: np.ndarray, t: np.ndarray,
            u: np.ndarray, x0: np.ndarray, *, substeps: int | str = 1,
            disturbance: bool = False, sample_time: float | None = None) -> np.ndarray:
        """Integrate x_n' = f(x, t; p) + b u (+ d(t)) under a zero-order-held input.

        Parameters
        ----------
        params : mapping of name to ndarray (P,), or ndarray (P, k)
            Parameter values per member; names not given take the true values.
        b : ndarray, shape (P,)
        t, u : ndarray, shape (N,)
            Sample times and inputs; u[i] is held on [t_i, t_{i+1}).
        x0 : ndarray, shape (n,) or (P, n)
        substeps : int or "auto"
            RK4 steps per sample interval; ``"auto"`` chooses them from the plant's
            stiffness for the longest interval of ``t`` (:mod:`smcde.model.stiffness`).
        disturbance : bool
            Include the plant's d(t).
        sample_time : float, optional
            Ts of a uniform grid t_i = i Ts (steps of Ts / S, as the closed loop);
            default: each interval's own length.

        Returns
        -------
        ndarray, shape (P, N, n)
            The state at every t_i.
        """
        b = np.ascontiguousarray(b, dtype=float)
        members, n = b.shape[0], self.plant.order
        names = self.plant.parameters
        if isinstance(params, np.ndarray):
            matrix = np.ascontiguousarray(params, dtype=float).reshape(members, len(names))
        else:
            matrix = np.empty((members, len(names)))
            for j, name in enumerate(names):
                matrix[:, j] = params.get(name, self.plant.values[name])
        t = np.ascontiguousarray(t, dtype=float)
        if substeps == "auto":
            substeps = self.substeps_for(t, x0)
        d_fine = (self.plant.disturbance_on_grid(stage_times(t, substeps)) if disturbance
                  else np.zeros(2 * substeps * max(len(t) - 1, 0) + 1))
        out = np.empty((members, len(t), n))
        start = np.ascontiguousarray(np.broadcast_to(np.asarray(x0, dtype=float), (members, n)))
        open_loop(self.program.code, self.program.consts, matrix, b, t,
                  np.ascontiguousarray(u, dtype=float), start, int(substeps),
                  float(sample_time or 0.0), d_fine, out)
        return out


    def substeps_for(self, t: np.ndarray, x0: np.ndarray) -> int:
        """RK4 steps per interval for ``t``, as ``simulation.substeps = "auto"`` chooses."""
        x0 = np.broadcast_to(np.asarray(x0, dtype=float), (self.plant.order,))
        states = np.zeros((1, self.plant.order + 1))
        states[0, :-1] = x0
        radius, at = spectral_radius(self.plant.f_true, self.plant.order, states,
                                     np.zeros(1), x0)
        longest = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
        return choose_substeps("auto", longest, radius, at).substeps


def run_experiment(scenario: Scenario, rng: np.random.Generator | int | None = None
                   ) -> EquationErrorData:
    """Run the identification experiment of ``[estimation]`` on the true plant.

    Parameters
    ----------
    scenario : Scenario
    rng : Generator or int, optional
        Excitation phases and measurement noise; default ``estimation.seed``.

    Returns
    -------
    EquationErrorData
        With the measured state and x_n' (the target of the f(x, t) + b u model).

    References
    ----------
    Eq. 9 (Y = b u), Section 3.2.
    """
    spec = scenario.estimation
    if rng is None:  # the experiment stream of estimation.seed, as smcde.estimate uses
        rng = np.random.default_rng(np.random.SeedSequence(spec.seed).spawn(2)[0])
    rng = np.random.default_rng(rng)
    plant = Plant.from_scenario(scenario)
    n = plant.order
    t = np.arange(spec.samples) * spec.sample_time
    limit = min(plant.u_max, -plant.u_min)
    excitation = scenario.parsed.get("estimation.excitation")
    raw = excitation_signal(spec.excitation if excitation is None else excitation.expr, t,
                            spec.amplitude * limit, rng)
    u = np.clip(raw, plant.u_min, plant.u_max)  # the actuator saturates a user signal
    clipped = float(np.mean(u != raw))
    x = Integrator(plant).run({}, np.array([plant.b]), t, u, plant.x0,
                              substeps=scenario.simulation.substeps,
                              disturbance=spec.disturbance, sample_time=spec.sample_time)[0]
    f = model_function(plant.f_true, n, [])
    d = plant.disturbance_on_grid(t) if spec.disturbance else np.zeros_like(t)
    xn_dot = np.broadcast_to(f(*x.T, t), t.shape) + plant.b * u + d
    noise = rng.normal(0.0, spec.noise, size=t.shape) if spec.noise > 0 else 0.0
    parts = [f"{spec.excitation} excitation, {spec.samples} samples every "
             f"{spec.sample_time:g} s, amplitude {spec.amplitude:g} x limit",
             "disturbance on" if spec.disturbance else "disturbance off",
             *([f"excitation clipped by the actuator in {100 * clipped:.0f} % of the samples"]
               if clipped else []),
             f"noise std {spec.noise:g}" if spec.noise > 0 else "noise-free"]
    return EquationErrorData(t=t, u=u, x=x, target=xn_dot + noise,
                             description=", ".join(parts))


def experiment_model(plant: Plant, free: list[str]) -> Callable[..., np.ndarray]:
    """f(x, t; free params) with the other parameters at their true values (NumPy)."""
    known = {k: v for k, v in plant.values.items() if k not in free}
    return model_function(plant.f_at(known), plant.order, free)
