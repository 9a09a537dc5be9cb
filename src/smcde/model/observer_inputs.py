"""The observer's inputs to the controller sample, built once per problem.

:func:`observer_config` gives the :class:`~smcde.control.controller.ControllerConfig`
fields of the observer (its code, the measured states, the model's RK4 steps, Levant's
lambdas, f-hat's gradient as stack programs for the Kalman filter's Jacobian);
:func:`observer_row` the :class:`~smcde.control.controller.ControllerRow` fields (the
high-gain vector K, Levant's L, the Kalman filter's Q, R and initial covariance) from
the resolved gains of :mod:`smcde.control.sensing` and the observers' declarations
(:mod:`smcde.control.observers.registry`), and :func:`observer_columns` the same
for a batch, where each gain may vary per variant.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..control.observers.extended_kalman import process_variance
from ..control.observers.high_gain import high_gain_vector
from ..control.observers.levant import LEVANT_LAMBDAS
from ..control.observers.registry import declaration
from ..scenario.codes import Observer
from ..scenario.expressions import state_gradient, state_symbols
from ..scenario.program import CONST, compile_program
from .problem import Problem

__all__ = ["observer_config", "observer_row", "observer_columns", "OBSERVER_ROW_FIELDS"]

#: the ControllerRow fields of the observer
OBSERVER_ROW_FIELDS = ("obs_gain", "obs_lipschitz", "obs_q", "obs_r", "obs_p0")


def _gradient_programs(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """df/dx_1..df/dx_n as one concatenated stack program (constants re-indexed)."""
    states = state_symbols(problem.order)
    codes, consts, starts = [], [], [0]
    for symbol in states:
        program = compile_program(state_gradient(problem.plant.f, symbol), states,
                                  problem.plant.parameters)
        code = program.code.copy()
        code[code[:, 0] == CONST, 1] += sum(len(c) for c in consts)
        codes.append(code)
        consts.append(program.consts)
        starts.append(starts[-1] + len(code))
    return (np.ascontiguousarray(np.concatenate(codes)), np.concatenate(consts),
            np.array(starts, dtype=np.int64))


def observer_config(problem: Problem) -> dict:
    """The observer's fields of the ControllerConfig."""
    kind = problem.observer.code
    own = declaration(kind)
    n = problem.order
    if own.uses_gradient:
        jac_code, jac_consts, jac_starts = _gradient_programs(problem)
    else:
        jac_code, jac_consts = np.zeros((0, 2), dtype=np.int64), np.zeros(0)
        jac_starts = np.zeros(n + 1, dtype=np.int64)
    measured = np.array([i - 1 for i in problem.scenario.sensor.measured], dtype=np.int64)
    return {"observer": None if kind == Observer.NONE else int(kind), "measured": measured,
            "obs_substeps": problem.substeps, "levant_lambdas": np.array(LEVANT_LAMBDAS),
            "jac_code": jac_code, "jac_consts": jac_consts, "jac_starts": jac_starts,
            "feedforward": bool(problem.observer.feedforward) and own.estimates_disturbance}


def observer_row(problem: Problem) -> dict:
    """The observer's fields of the ControllerRow (one controller, no batch axis)."""
    obs, n, ts = problem.observer, problem.order, problem.sample_time
    gains = obs.gains
    vector = declaration(obs.code).gain_vector
    gain = np.zeros(n) if vector is None else vector(n, ts, gains["observer_epsilon"])
    r = np.square(obs.measurement_noise)
    p0 = obs.initial_variance
    return {"obs_gain": np.ascontiguousarray(gain, dtype=float),
            "obs_lipschitz": np.float64(gains["observer_lipschitz"]),
            "obs_q": np.float64(process_variance(gains["observer_process_noise"], ts)),
            "obs_r": np.ascontiguousarray(r, dtype=float),
            "obs_p0": np.ascontiguousarray(p0, dtype=float)}


def observer_columns(problem: Problem, given: Mapping[str, np.ndarray], size: int) -> dict:
    """The observer's ControllerRow fields for ``size`` variants (leading axis).

    ``given`` maps ``controller.observer_*`` keys to their (size,) values; every other
    gain keeps its resolved value. Each field follows from its gains by the rules of
    :func:`observer_row`: K = the observer's ``gain_vector`` of epsilon
    (:func:`~smcde.control.observers.high_gain.high_gain_vector`),
    Q = (process noise Ts)^2, R = the measurement noise squared on every channel (which
    is also the initial variance of a measured state).
    """
    nominal = observer_row(problem)
    out = {name: np.array(np.broadcast_to(value, (size, *np.shape(value))), order="C")
           for name, value in nominal.items()}
    n, ts = problem.order, problem.sample_time
    if "controller.observer_epsilon" in given:
        eps, inverse = np.unique(given["controller.observer_epsilon"], return_inverse=True)
        vectors = np.array([high_gain_vector(n, ts, float(e)) for e in eps])
        out["obs_gain"] = np.ascontiguousarray(vectors[inverse.reshape(-1)])
    if "controller.observer_lipschitz" in given:
        out["obs_lipschitz"] = np.array(given["controller.observer_lipschitz"], dtype=float)
    if "controller.observer_process_noise" in given:
        out["obs_q"] = process_variance(given["controller.observer_process_noise"], ts)
    if "controller.observer_measurement_noise" in given:
        m = len(problem.scenario.sensor.measured)
        r = np.repeat(np.square(np.asarray(given["controller.observer_measurement_noise"],
                                           dtype=float))[:, None], m, axis=1)
        out["obs_r"] = np.ascontiguousarray(r)
        for c, i in enumerate(problem.scenario.sensor.measured):
            out["obs_p0"][:, i - 1] = r[:, c]
    return out
