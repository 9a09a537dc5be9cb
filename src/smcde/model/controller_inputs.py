"""The controller's inputs, built in one place from a resolved :class:`~smcde.model.Problem`.

:func:`controller_config` gives the :class:`~smcde.control.controller.ControllerConfig`
every variant of a problem shares (the codes, Ts, the stack program of f), once per
problem. :func:`nominal_values` is the value of every batch key in the problem, and
:func:`controller_columns` turns values of those keys into the fields of
:class:`~smcde.control.controller.ControllerRow` with a leading variant axis: the
engine's batch inputs (:func:`smcde.engine.inputs.variant_inputs`) and the nominal
controller (:func:`nominal_row`, used by the feasibility report and the stepping
controller) are both made by it.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Container

import numpy as np

from ..control.auxiliary import discretize
from ..control.controller import (
    LAMBDA_COMPENSATIONS,
    ControllerConfig,
    ControllerRow,
    controller_sample,
    scratch_size,
    state_size,
)
from ..control.implicit import prediction_tables
from ..scenario.codes import (
    GAIN_KEYS,
    OBSERVER_GAINS,
    Compensation,
    Discretization,
    DisturbanceEstimate,
    Law,
    Switching,
)
from ..scenario.expressions import state_symbols
from ..scenario.program import compile_program, constant_value
from .observer_inputs import observer_columns, observer_config
from .problem import Problem

__all__ = ["controller_config", "nominal_values", "controller_columns", "nominal_row",
           "row_of", "uses_lambda", "first_sample", "controller_state_size",
           "controller_scratch_size", "sample_input"]

_CONFIG: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

#: ControllerRow field -> the batch key its value comes from (the ZOH fields come from
#: ``controller.m`` and ``p_hat`` from ``controller.params.*``)
_FIELD_KEYS = {"b_hat": "controller.b_hat", "u_min": "plant.u_min", "u_max": "plant.u_max",
               "eta": "controller.eta", "k": "controller.k", "c": "controller.c",
               "phi_bl": "controller.boundary_layer", "k1": "controller.k1",
               "k2": "controller.k2", "k_aw": "controller.antiwindup_gain",
               "deadzone": "controller.deadzone", "aux_gain": "controller.aux_gain",
               "aux_threshold": "controller.aux_threshold"}


def uses_lambda(problem: Problem) -> bool:
    """Whether the compensation runs the lambda chain of Eq. 11."""
    return Compensation.of(problem.scenario.controller.compensation) in LAMBDA_COMPENSATIONS


def controller_state_size(problem: Problem) -> int:
    """Length of the controller state z of ``problem`` (the reference filter's block last
    with ``reference.source = "command"``)."""
    config = controller_config(problem)
    return state_size(problem.order, config.observer, len(problem.scenario.sensor.measured),
                      problem.observer.disturbance_order, config.estimate,
                      filtered=config.ref_filter is not None)


def controller_scratch_size(problem: Problem) -> int:
    """Length of the controller sample's work space for ``problem``."""
    return scratch_size(problem.order, len(problem.scenario.sensor.measured),
                        filtered=problem.reference.commanded)


def sample_input(problem: Problem) -> np.ndarray:
    """What the controller sample reads as ``yd`` on the run's grid: the table y_d^(0..n)
    (N, n + 1), or with a command the command samples as a column (N, 1)."""
    if not problem.reference.commanded:
        return problem.yd
    commands = np.ascontiguousarray(problem.reference.commands.reshape(-1, 1))
    commands.setflags(write=False)
    return commands


def controller_config(problem: Problem) -> ControllerConfig:
    """The codes, Ts and the stack program of f of ``problem`` (made once per problem)."""
    config = _CONFIG.get(problem)
    if config is None:
        cs = problem.scenario.controller
        program = compile_program(problem.plant.f, state_symbols(problem.order),
                                  problem.plant.parameters)
        observer = observer_config(problem)
        config = ControllerConfig(law=int(Law.of(cs.law)),
                                  comp=int(Compensation.of(cs.compensation)),
                                  switching=int(Switching.of(cs.switching)),
                                  ts=problem.sample_time,
                                  code=program.code, consts=program.consts,
                                  f_const=constant_value(program), **observer,
                                  disc=int(Discretization.of(cs.discretization)),
                                  estimate=int(DisturbanceEstimate.of(cs.disturbance_estimate)),
                                  estimate_at=state_size(
                                      problem.order, observer["observer"],
                                      len(problem.scenario.sensor.measured),
                                      problem.observer.disturbance_order),
                                  estimate_gain=float(cs.disturbance_estimate_gain),
                                  ref_filter=_filter(problem))
        _CONFIG[problem] = config
    return config


def _filter(problem: Problem):
    """The reference filter with its offset in z (after every other state), or None."""
    filt = problem.reference.filter
    if filt is None:
        return None
    estimate = DisturbanceEstimate.of(problem.scenario.controller.disturbance_estimate)
    offset = state_size(problem.order, int(problem.observer.code),
                        len(problem.scenario.sensor.measured),
                        problem.observer.disturbance_order, int(estimate))
    return filt._replace(offset=offset)


def nominal_values(problem: Problem) -> dict[str, np.ndarray]:
    """The value of every batch key in the problem itself (what a variant starts from)."""
    p, c = problem.plant, problem.scenario.controller
    return {
        "plant.b": np.float64(p.b), "controller.b_hat": np.float64(problem.controller.b_hat),
        "plant.u_max": np.float64(p.u_max), "plant.u_min": np.float64(p.u_min),
        "controller.eta": np.float64(c.eta), "controller.k": np.float64(c.k),
        "controller.c": np.array(c.c, dtype=float), "controller.m": np.array(c.m, dtype=float),
        "controller.boundary_layer": np.float64(c.boundary_layer),
        "plant.disturbance_scale": np.float64(1.0), "plant.x0": p.x0.astype(float),
        **{f"controller.{name}": np.float64(problem.controller.gains[name])
           for name in GAIN_KEYS},
        **{f"controller.{name}": np.float64(problem.observer.gains[name])
           for name in OBSERVER_GAINS},
        **{f"sensor.{name}": np.array(getattr(problem.scenario.sensor, name), dtype=float)
           for name in ("noise_std", "quantization", "bias")},
        **{f"plant.params.{name}": np.float64(p.values[name]) for name in p.parameters},
        **{f"controller.params.{name}": np.float64(problem.controller.params[name])
           for name in p.parameters},
    }


def controller_columns(problem: Problem, get: Callable[[str], np.ndarray],
                       discretized: tuple[np.ndarray, np.ndarray, np.ndarray],
                       p_hat: np.ndarray, given: Container[str] = ()
                       ) -> dict[str, np.ndarray]:
    """The fields of :class:`ControllerRow`, each with a leading variant axis.

    Parameters
    ----------
    get : callable
        ``get(key)`` is the (B, ...) array of a batch key.
    discretized : (rows, phi_m, gamma)
        The Eq. 11 tables of ``get("controller.m")`` (:func:`~smcde.control.auxiliary.discretize`).
    p_hat : ndarray, shape (B, P)
        f-hat's parameter vectors.
    given : container of str
        The batch keys given as columns (an observer gain not given keeps its resolved
        value, per channel where it has one).
    """
    rows, phi_m, gamma = discretized
    columns = {name: get(key) for name, key in _FIELD_KEYS.items()}
    pred_p, pred_g = prediction_tables(columns["c"], problem.sample_time)
    columns.update(rows=rows, phi_m=phi_m, gamma=gamma, p_hat=p_hat, pred_p=pred_p,
                   pred_g=pred_g)
    gains = {f"controller.{name}": get(f"controller.{name}") for name in OBSERVER_GAINS
             if f"controller.{name}" in given}
    columns.update(observer_columns(problem, gains, len(p_hat)))
    return {name: columns[name] for name in ControllerRow._fields}


def row_of(columns, i: int) -> ControllerRow:
    """Variant ``i`` of a tuple with the :class:`ControllerRow` fields (leading axis)."""
    return ControllerRow(*(getattr(columns, name)[i] for name in ControllerRow._fields))


def nominal_row(problem: Problem) -> ControllerRow:
    """The controller of the problem itself (no batch column), as one row."""
    nominal = nominal_values(problem)

    def get(key: str) -> np.ndarray:
        return np.array(np.asarray(nominal[key], dtype=float)[None, ...], order="C")

    tables = discretize(get("controller.m"), problem.sample_time, active=uses_lambda(problem))
    columns = controller_columns(problem, get, tables, np.array(problem.p_hat[None, :]))
    return ControllerRow(*(np.float64(v[0]) if v.ndim == 1 else np.ascontiguousarray(v[0])
                           for v in columns.values()))


def first_sample(problem: Problem) -> tuple[float, float, float, float, float]:
    """e, s, v, u, delta_u of the controller's first sample: t = 0, states 0, the measured
    states of x(0) = x0 measured exactly (no noise: the report predicts the law's demand).

    The compiled :func:`~smcde.control.controller.controller_sample` itself, as the
    kernel runs it at k = 0 (the feasibility report's v(0)).
    """
    config, n = controller_config(problem), problem.order
    meas = np.ascontiguousarray(problem.plant.x0[config.measured], dtype=float)
    z = np.zeros(controller_state_size(problem))
    stack = np.empty(max(config.code.shape[0], config.jac_code.shape[0]) + 1)
    values = controller_sample(config, nominal_row(problem), 0.0, sample_input(problem), 0,
                               meas, z, np.empty(n), np.empty(controller_scratch_size(problem)),
                               stack)
    return tuple(float(v) for v in values)
