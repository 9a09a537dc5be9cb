"""python-control interop: the scenario's loop as ``control`` systems, and plants from them.

:func:`to_control` returns the controller as a discrete-time
``control.NonlinearIOSystem`` whose update and output call
:meth:`smcde.export.stepping.DiscreteController.evaluate` (the kernel's compiled law,
no second implementation), the plant sampled with zero-order hold at Ts whose update
is :func:`smcde.engine.integrate.rk4_hold` (the kernel's RK4 substeps with d at the
stage times), and their closed loop by ``control.interconnect``. Simulating that
closed loop with ``control.input_output_response`` over the problem's grid gives
``smcde.simulate``'s trajectory (tested). :func:`plant_from_control` goes the other
way: a SISO transfer function without finite zeros becomes the plant of a scenario.

With ``reference.source = "command"`` the command is an input: the controller's last
input ``command_1`` (after the measurements), and the closed loop's only input, so
``control.input_output_response(m.closed_loop, T=m.problem.t, U=commands, X0=m.x0)``
runs the loop on any command sequence (the scenario's own: ``m.problem.reference.commands``);
the reference filter's states are the controller's last states.

python-control is an optional dependency (``pip install "smcde[control]"``),
imported only inside these functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.controller import state_size
from ..engine.inputs import shared_inputs
from ..engine.integrate import rk4_hold
from ..errors import DependencyError, ScenarioError
from ..estimation.pipeline import resolve
from ..model.channels import ChannelsProblem
from ..model.controller_inputs import controller_config
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO_OR_PROBLEM, instance, number, real_array
from ..scenario.channels import ChannelsScenario
from ..scenario.spec import Scenario
from .control_channels import ChannelsControlModels, to_control_channels
from .control_sensor import measurement_names, per_sample, sample_index, sensor_system
from .stepping import DiscreteController

__all__ = ["ControlModels", "to_control", "plant_from_control"]

#: Numerator coefficients of a converted state-space system below this fraction of
#: the largest are the round-off of ``control.ss2tf``, not zeros of the plant.
SS_ROUNDOFF = 1e-9

#: Hold intervals past the resolved grid whose d is evaluated at once.
BLOCK = 1000


def _import_control():
    try:
        import control
    except ModuleNotFoundError as exc:
        raise DependencyError("python-control is not installed: the python-control interop "
                              "needs it; install it with pip install \"smcde[control]\" "
                              "(control>=0.10)") from exc
    return control


@dataclass(frozen=True)
class ControlModels:
    """The scenario's loop as python-control systems.

    Attributes
    ----------
    controller : control.NonlinearIOSystem
        Discrete time (dt = Ts): inputs ``x_names`` (with a ``[sensor]``:
        ``measurement_names``), output ``u_name``, states ``controller_states``
        (lambda_1..lambda_n, w, xi, and with an observer u_prev, samples and its own
        states ``observer_1..``, then with ``controller.disturbance_estimate`` its
        ``disturbance_estimate``, ``predicted_s``, ``estimate_primed``; zero at t = 0).
    plant : control.NonlinearIOSystem
        Eq. 1 sampled with zero-order hold at Ts: input ``u_name``, states and outputs
        ``x_names``.
    closed_loop : control.InterconnectedSystem
        ``[plant, controller]`` (with a ``[sensor]`` ``[plant, sensor, controller]``)
        connected by signal name; no input, outputs ``(*x_names, u_name)``; its state is
        the plant's, then the sensor's, then the controller's.
    x0 : ndarray
        The closed loop's initial state: ``plant.x0`` and zeros.
    problem : Problem
        The resolved problem the systems were built from (``problem.t`` is the grid
        on which the closed loop reproduces ``smcde.simulate``).
    x_names, u_name, controller_states
        The signal and state names used.
    sensor : control.NonlinearIOSystem or None
        With a ``[sensor]``: from ``x_names`` to ``measurement_names`` (``meas_1..``),
        the run's noise, quantisation, bias and delay
        (:mod:`smcde.export.control_sensor`); None without one.
    measurement_names : tuple of str
        The controller's inputs with a ``[sensor]``; empty without one.
    command_names : tuple of str
        ``("command_1",)`` with ``reference.source = "command"`` (the controller's last
        input and the closed loop's input), else empty.
    """

    controller: Any
    plant: Any
    closed_loop: Any
    x0: np.ndarray
    problem: Problem
    x_names: tuple[str, ...]
    u_name: str
    controller_states: tuple[str, ...]
    sensor: Any = None
    measurement_names: tuple[str, ...] = ()
    command_names: tuple[str, ...] = ()

    def __iter__(self):
        """``controller, plant, closed_loop = smcde.to_control(...)`` also works."""
        return iter((self.controller, self.plant, self.closed_loop))


def _controller_system(control, problem: Problem, names: tuple[str, ...],
                       states: tuple[str, ...], commands: tuple[str, ...] = ()):
    stepper = DiscreteController(problem)
    ts = stepper.sample_time
    m = len(names)
    if commands:  # the last input is the command r_k
        signals = per_sample(lambda k, z, x: stepper.evaluate(k, x[:m], z, command=x[m]), ts,
                             "smcde controller")
    else:
        signals = per_sample(lambda k, z, x: stepper.evaluate(k, x, z), ts, "smcde controller")
    return control.NonlinearIOSystem(
        lambda t, z, x, params: signals(t, z, x)[1],
        lambda t, z, x, params: np.array([signals(t, z, x)[0]["u"]]),
        inputs=[*names, *commands], outputs=["u"], states=list(states), dt=ts,
        name="smcde_controller")


def _plant_system(control, problem: Problem, names: tuple[str, ...]):
    sh = shared_inputs(problem)
    code, consts = sh.code, sh.consts
    ts, substeps = sh.ts, sh.substeps
    h = ts / substeps  # the kernel's step, not (t_{k+1} - t_k) / S
    n = problem.order
    is_const = sh.f_const is not None
    f_const = sh.f_const if is_const else 0.0
    p_true = np.ascontiguousarray(problem.p_true, dtype=float)
    b = float(problem.plant.b)
    stack = np.empty(code.shape[0] + 1)
    scratch = [np.empty(n) for _ in range(5)]
    last_interval = len(problem.t) - 1
    width = 2 * substeps
    beyond: dict[int, np.ndarray] = {}

    def d_table(k: int) -> tuple[np.ndarray, int]:
        if k < last_interval:
            return problem.d_fine, width * k
        # beyond the run: d at the stage times of BLOCK intervals, as resolve tabulates
        # it (evaluating d costs about 1 ms per call, so not once per sample)
        block, first = divmod(k - last_interval, BLOCK)
        if block not in beyond:
            start = width * (last_interval + block * BLOCK)
            table = problem.plant.disturbance_on_grid(
                (start + np.arange(width * BLOCK + 1)) * (h / 2))
            table.setflags(write=False)  # the type of d_fine: one compiled rk4_hold
            beyond[block] = table
        return beyond[block], width * first

    def update(t, x, u, params):
        k = sample_index(t, ts, "smcde plant")
        table, base = d_table(k)
        state = np.array(x, dtype=float)
        rk4_hold(state, b * float(np.asarray(u).reshape(-1)[0]), table, base, 1.0,
                 substeps, h, k * ts, code, consts, p_true, is_const, f_const, stack,
                 *scratch)
        return state

    return control.NonlinearIOSystem(update, None, inputs=["u"], outputs=list(names),
                                     states=list(names), dt=ts, name="smcde_plant")


def to_control(scenario_or_problem: Scenario | Problem | ChannelsScenario | ChannelsProblem
               ) -> ControlModels | ChannelsControlModels:
    """The controller, the sampled plant and their closed loop as python-control systems.

    Parameters
    ----------
    scenario_or_problem : Scenario or Problem
        A scenario is resolved first (estimating b_hat when it says "estimate"). A
        multi-input scenario or its ``ChannelsProblem`` gives
        :class:`~smcde.export.control_channels.ChannelsControlModels` (inputs of the
        controller x_1..x_N, outputs u_1..u_m; :mod:`smcde.export.control_channels`).

    Returns
    -------
    ControlModels or ChannelsControlModels

    Raises
    ------
    DependencyError
        python-control is not installed.

    Notes
    -----
    The sample index of a call at time t is round(t / Ts); the systems refuse times
    that are not multiples of Ts. The plant holds u over each sample and integrates
    ``problem.substeps`` RK4 steps with d at the stage times, the operations of the
    kernel, so ``control.input_output_response(m.closed_loop, T=m.problem.t,
    X0=m.x0)`` reproduces ``smcde.simulate`` (python-control runs it in Python, at
    roughly 0.1-0.3 ms per sample). The state limit of ``simulate`` is not applied.

    Examples
    --------
    >>> import control, smcde
    >>> sc = smcde.load_scenario("paper-motor-feasible").with_values(
    ...     {"controller.b_hat": 23.0, "simulation.t_final": 0.01})
    >>> m = smcde.to_control(sc)
    >>> m.controller.dt, m.controller.input_labels, m.controller.state_labels
    (0.001, ['x_1', 'x_2'], ['lambda_1', 'lambda_2', 'w', 'xi'])
    >>> out = control.input_output_response(m.closed_loop, T=m.problem.t, X0=m.x0)
    >>> out.outputs.shape   # x_1, x_2, u at each t_k
    (3, 11)
    """
    control = _import_control()
    if isinstance(scenario_or_problem, (ChannelsScenario, ChannelsProblem)):
        return to_control_channels(control, scenario_or_problem)  # u_1..u_m
    instance("scenario_or_problem", scenario_or_problem, Scenario, Problem,
             what=SCENARIO_OR_PROBLEM)
    problem = resolve(scenario_or_problem)
    act = problem.scenario.actuator
    if act.time_constant or act.dead_zone or act.rate_limit != float("inf"):
        raise ScenarioError("actuator: to_control's plant has the ideal actuator (u reaches "
                            "Eq. 1 as it is); this scenario's [actuator] (time_constant "
                            f"{act.time_constant:g}, rate_limit {act.rate_limit:g}, dead_zone "
                            f"{act.dead_zone:g}) runs in smcde.simulate only")
    n = problem.order
    names = tuple(f"x_{i}" for i in range(1, n + 1))
    states = (*(f"lambda_{i}" for i in range(1, n + 1)), "w", "xi")
    measurements, sensor = (), None
    if problem.scenario.sensor.present:
        measurements = measurement_names(problem)
        sensor = sensor_system(control, problem, names)
        size = state_size(n, controller_config(problem).observer, len(measurements),
                          problem.observer.disturbance_order)
        if size > n + 2:
            states = (*states, "u_prev", "samples",
                      *(f"observer_{j}" for j in range(1, size - n - 3)))
    if controller_config(problem).estimate:  # the implicit law's, after the observer's
        states = (*states, "disturbance_estimate", "predicted_s", "estimate_primed")
    commands = ("command_1",) if problem.reference.commanded else ()
    if commands:  # the reference filter's block, last in z (control/reference_filter.py)
        states = (*states, "y_d", *(f"y_d_{i}" for i in range(1, n + 1)), "command_held",
                  "command_faults", "filter_started", "limiter_p", "limiter_q")
    controller = _controller_system(control, problem, measurements or names, states, commands)
    plant = _plant_system(control, problem, names)
    systems = [plant, controller] if sensor is None else [plant, sensor, controller]
    given = {"inputs": list(commands)} if commands else {}  # the command enters here
    closed = control.interconnect(systems, inplist=list(commands), outlist=[*names, "u"],
                                  outputs=[*names, "u"], name="smcde_closed_loop", **given)
    x0 = np.concatenate([np.asarray(problem.plant.x0, dtype=float),
                         np.zeros(0 if sensor is None else sensor.nstates),
                         np.zeros(len(states))])
    return ControlModels(controller=controller, plant=plant, closed_loop=closed, x0=x0,
                         problem=problem, x_names=names, u_name="u",
                         controller_states=states, sensor=sensor,
                         measurement_names=measurements, command_names=commands)


def _coefficients(control, sys) -> tuple[np.ndarray, np.ndarray, bool]:
    """Numerator and denominator of a SISO continuous-time system, leading zeros trimmed."""
    kind = type(sys).__name__
    if not isinstance(sys, (control.TransferFunction, control.StateSpace)):
        raise ScenarioError(f"plant_from_control: sys is a {kind}; expected a "
                            "control.TransferFunction or control.StateSpace (a linear "
                            "system with a transfer function)")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ScenarioError(f"plant_from_control: sys has {sys.ninputs} inputs and "
                            f"{sys.noutputs} outputs; expected a SISO system (1 input, "
                            "1 output): the plant of Eq. 1 has one input u and output y = x1")
    if sys.isdtime(strict=True):
        raise ScenarioError(f"plant_from_control: sys is discrete-time (dt = {sys.dt}); "
                            "expected a continuous-time system (dt = 0): smcde samples "
                            "the plant itself")
    converted = isinstance(sys, control.StateSpace)
    if converted:  # NaN or inf in A, B, C, D: the conversion's LinAlgError, named here
        for matrix in "ABCD":
            real_array(f"sys.{matrix}", getattr(sys, matrix), finite=True)
    tf = control.tf(sys) if converted else sys
    num = np.trim_zeros(np.atleast_1d(real_array("sys numerator", tf.num[0][0], finite=True)),
                        "f")
    den = np.trim_zeros(np.atleast_1d(real_array("sys denominator", tf.den[0][0],
                                                 finite=True)), "f")
    if converted and num.size:
        small = np.abs(num) <= SS_ROUNDOFF * np.max(np.abs(num))
        lead = int(np.argmin(small)) if not small.all() else num.size
        num = num[lead:]
    return num, den, converted


def plant_from_control(sys, *, u_max: float, u_min: float | None = None,
                       **plant_keys) -> dict:
    """The plant of a scenario from a SISO transfer function without finite zeros.

    G(s) = b0 / (s^n + a_{n-1} s^{n-1} + ... + a_0) is Eq. 1 with y = x1:
    x_i' = x_{i+1}, x_n' = f(x) + b u, f = -(a_0 x1 + a_1 x2 + ... + a_{n-1} xn),
    b = b0 (after dividing by the leading denominator coefficient).

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous time, one input, one output, a constant numerator (a state-space
        system is converted with ``control.tf``; numerator coefficients below
        ``SS_ROUNDOFF`` times the largest are the conversion's round-off).
    u_max, u_min : float
        The input limits (``plant.u_max``, ``plant.u_min``; u_min defaults to
        -u_max in the scenario).
    **plant_keys
        Further keys of the plant table (``x0``, ``disturbance``,
        ``disturbance_bound``, ...); not order, f or b, which come from sys.

    Returns
    -------
    dict
        The ``[plant]`` table of a scenario (not yet validated): put it under ``"plant"``
        of the mapping given to :func:`smcde.scenario_from_dict`.

    Raises
    ------
    ScenarioError
        sys is not a SISO continuous-time transfer function / state-space system,
        has finite zeros, is improper, has a zero numerator or no dynamics; or
        ``plant_keys`` repeats a key derived from sys.

    Examples
    --------
    >>> import control, smcde
    >>> plant = plant_from_control(control.tf([133], [1, 25, 0]), u_max=0.43)
    >>> plant
    {'order': 2, 'f': '-25.0*x2', 'b': 133.0, 'u_max': 0.43}
    >>> smcde.scenario_from_dict({"plant": plant, "reference": {"y_d": "sin(t)"},
    ...                           "controller": {"eta": 1.0}}).plant.order
    2
    """
    control = _import_control()
    number("u_max", u_max)
    number("u_min", u_min, none=True)
    num, den, converted = _coefficients(control, sys)
    if num.size == 0:
        raise ScenarioError("plant_from_control: sys has a zero numerator (G(s) = 0); "
                            "expected b0 != 0: u must act on the plant")
    if den.size == 0:
        raise ScenarioError("plant_from_control: sys has a zero denominator; expected "
                            "s^n + a_{n-1} s^{n-1} + ... + a_0")
    order = den.size - 1
    if num.size - 1 > order:
        raise ScenarioError(f"plant_from_control: sys is improper (numerator of degree "
                            f"{num.size - 1} > denominator of degree {order}); expected "
                            "b0 / (s^n + ... + a_0)")
    if num.size > 1:
        zeros = ", ".join(f"{z:.6g}" for z in np.roots(num))
        hint = " (a state-space realization that is not minimal: try control.minreal)" \
            if converted else ""
        raise ScenarioError(f"plant_from_control: sys has finite zeros at s = {zeros} "
                            f"(numerator {num.tolist()} of degree {num.size - 1}){hint}; "
                            "expected a constant numerator b0: Eq. 1 has no zeros")
    if order == 0:
        raise ScenarioError(f"plant_from_control: sys = {num[0] / den[0]:g} is a static "
                            "gain; expected a plant of order n >= 1")
    a = den[1:][::-1] / den[0]  # a_0, a_1, ..., a_{n-1}
    terms = [f"{float(-coef)!r}*x{i}" for i, coef in enumerate(a, start=1) if coef != 0]
    f = " + ".join(terms).replace("+ -", "- ") if terms else "0"
    plant = {"order": order, "f": f, "b": float(num[0] / den[0]), "u_max": float(u_max)}
    if u_min is not None:
        plant["u_min"] = float(u_min)
    clash = sorted(set(plant_keys) & {"order", "f", "b"})
    if clash:
        raise ScenarioError(f"plant_from_control: {', '.join(clash)} come from sys; give "
                            "only other plant keys (x0, disturbance, ...)")
    return {**plant, **plant_keys}
