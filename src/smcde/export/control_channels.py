"""python-control interop of a multi-input scenario: the controller, the sampled plant and
their closed loop as ``control`` systems.

:func:`to_control_channels` (what :func:`smcde.to_control` returns for a multi-input
scenario) gives the controller as a discrete-time ``control.NonlinearIOSystem`` (dt = Ts,
inputs ``x_1..x_N``, outputs ``u_1..u_m``, states ``lambda_i_j`` in the order of x) whose
update and output call the controller sample the multi-input kernel inlines
(:func:`smcde.control.channels.channels_sample`), and the plant sampled with zero-order
hold at Ts whose update is one sample of the kernel's integration (:func:`channels_hold`:
``substeps`` RK4 steps with B(x) at every stage and d_i at the stage times, the
operations of :func:`smcde.engine.channels_kernel.run_channels`). Their closed loop over
the problem's grid gives ``smcde.simulate``'s x and u bit for bit (tested).

The controller runs on the resolved grid t_0..t_final (the reference table is the
problem's; a sample past it is refused); the plant evaluates d_i past it. A singular or
ill-conditioned B_hat(x_k) stops the response with the error ``smcde.simulate`` gives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from ..control.channels import RCOND_MIN, channels_sample
from ..engine.channels_kernel import plant_derivative
from ..errors import ScenarioError, SimulationError
from ..model.channels import ChannelsProblem, resolve_channels
from ..runtime.arguments import instance
from ..scenario.channels import ChannelsScenario
from ..scenario.expressions import evaluate_on_grid
from ..scenario.substitution import substitute
from .control_sensor import per_sample, sample_index

__all__ = ["ChannelsControlModels", "to_control_channels", "channels_hold"]

#: Hold intervals past the resolved grid whose d_i are evaluated at once.
BLOCK = 1000


@dataclass(frozen=True)
class ChannelsControlModels:
    """A multi-input scenario's loop as python-control systems.

    Attributes
    ----------
    controller : control.NonlinearIOSystem
        Discrete time (dt = Ts): inputs ``x_names``, outputs ``u_names``, states
        ``controller_states`` (lambda_i_1..lambda_i_{n_i} per channel, zero at t = 0).
    plant : control.NonlinearIOSystem
        The plant sampled with zero-order hold at Ts: inputs ``u_names``, states and
        outputs ``x_names``.
    closed_loop : control.InterconnectedSystem
        ``[plant, controller]`` connected by signal name; no input, outputs
        ``(*x_names, *u_names)``; its state is the plant's, then the controller's.
    x0 : ndarray
        The closed loop's initial state: ``plant.x0`` and zeros.
    problem : ChannelsProblem
        The resolved problem (``problem.t`` is the grid on which the closed loop
        reproduces ``smcde.simulate``).
    x_names, u_names, controller_states : tuple of str
    """

    controller: Any
    plant: Any
    closed_loop: Any
    x0: np.ndarray
    problem: ChannelsProblem
    x_names: tuple[str, ...]
    u_names: tuple[str, ...]
    controller_states: tuple[str, ...]

    def __iter__(self):
        """``controller, plant, closed_loop = smcde.to_control(...)`` also works."""
        return iter((self.controller, self.plant, self.closed_loop))


@njit(cache=True, error_model="numpy")
def channels_hold(config, p_true, x, k, u, d_fine, base, substeps, b, bu, stack, k1, k2, k3,
                  k4, xs):
    """Advance ``x`` in place over the hold interval [t_k, t_k+1) with u held.

    The operations of the integration of :func:`smcde.engine.channels_kernel.run_channels`
    for sample k: ``substeps`` classical RK4 steps of h = Ts / substeps from t_k = k Ts,
    d_i at the stage times (``d_fine`` columns ``base`` + 2 j .., ``base`` = 2 S k on the
    problem's stage grid), B(x) at every stage.
    ``x`` and ``xs`` have room for the definitions after the N states; ``k1..k4`` (N,),
    ``b`` (m, m), ``bu`` (m,) and ``stack`` are work space.
    """
    ts = config.ts
    nx = k1.shape[0]
    h = ts / substeps
    half = h / 2
    sixth = h / 6
    tk = k * ts
    for j in range(substeps):
        i0 = base + 2 * j
        tj = tk + j * h
        plant_derivative(config, p_true, x, tj, u, d_fine, i0, b, bu, stack, k1)
        for q in range(nx):
            xs[q] = x[q] + half * k1[q]
        plant_derivative(config, p_true, xs, tj + half, u, d_fine, i0 + 1, b, bu, stack, k2)
        for q in range(nx):
            xs[q] = x[q] + half * k2[q]
        plant_derivative(config, p_true, xs, tj + half, u, d_fine, i0 + 1, b, bu, stack, k3)
        for q in range(nx):
            xs[q] = x[q] + h * k3[q]
        plant_derivative(config, p_true, xs, tj + h, u, d_fine, i0 + 2, b, bu, stack, k4)
        for q in range(nx):
            x[q] = x[q] + sixth * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])


def _on_grid(k: int, last: int, system: str, ts: float) -> None:
    if k > last:
        raise ScenarioError(f"{system}: sample k = {k} (t = {k * ts:g} s) is past the "
                            f"resolved grid (t_final = {last * ts:g} s); the multi-input "
                            "systems run on ChannelsControlModels.problem.t (raise "
                            "simulation.t_final for a longer response)")


def _controller_system(control, problem: ChannelsProblem, names, states, u_names):
    sc, config, row = problem.scenario, problem.config, problem.row
    m, nx, ts = sc.outputs, sc.states, problem.sample_time
    last = len(problem.t) - 1
    longest = int(np.max(np.diff(config.starts)))
    stack = np.empty(longest + 1)
    work = [np.empty(m) for _ in range(7)]
    b_hat, lu = np.empty((m, m)), np.empty((m, m))
    perm, column, scratch = np.empty(m, dtype=np.int64), np.empty(2 * m), \
        np.empty(max(sc.order))
    blocks = list(zip(sc.order, sc.offsets, config.z_offsets))

    def compute(k, lam, x):
        _on_grid(k, last, "smcde controller", ts)
        z = np.zeros(nx + 2 * m)
        for n, o, zo in blocks:
            z[zo:zo + n] = lam[o:o + n]
        xe = np.empty(nx + config.definitions)
        xe[:nx] = x
        rcond = channels_sample(config, row, k * ts, problem.yd, k, xe, z, *work, b_hat, lu,
                                perm, column, scratch, stack)
        if not rcond >= RCOND_MIN:
            raise SimulationError(
                f"controller.b_hat: B_hat(x) is singular or ill-conditioned at t = "
                f"{k * ts:.6g} s: rcond_1 = {rcond:.3g} < {RCOND_MIN:g}; the controller "
                "solves B_hat(x_k) v = w at every sample (docs/many-inputs.md)")
        new = np.empty(nx)
        for n, o, zo in blocks:
            new[o:o + n] = z[zo:zo + n]
        return work[5].copy(), new  # u, the lambda after the sample

    signals = per_sample(compute, ts, "smcde controller")
    return control.NonlinearIOSystem(
        lambda t, z, x, params: signals(t, z, x)[1],
        lambda t, z, x, params: signals(t, z, x)[0],
        inputs=list(names), outputs=list(u_names), states=list(states), dt=ts,
        name="smcde_controller")


def _plant_system(control, problem: ChannelsProblem, names, u_names):
    sc, config = problem.scenario, problem.config
    m, nx, ts, substeps = sc.outputs, sc.states, problem.sample_time, problem.substeps
    last = len(problem.t) - 1
    longest = int(np.max(np.diff(config.starts)))
    stack = np.empty(longest + 1)
    b, bu = np.empty((m, m)), np.empty(m)
    stages = [np.empty(nx) for _ in range(4)]
    p_true = np.ascontiguousarray(problem.p_true, dtype=float)
    width, h = 2 * substeps, ts / substeps  # the kernel's step, not (t_k+1 - t_k) / S
    disturbances = [substitute(d, sc.params) for d in sc.parsed["disturbance"]]
    beyond: dict[int, np.ndarray] = {}

    def d_table(k: int) -> tuple[np.ndarray, int]:
        if k < last:
            return problem.d_fine, width * k
        # past the run (python-control updates the state at the last time too): d_i at
        # the stage times of BLOCK intervals at once, on the grid resolve tabulates
        block, first = divmod(k - last, BLOCK)
        if block not in beyond:
            grid = (width * (last + block * BLOCK) + np.arange(width * BLOCK + 1)) * (h / 2)
            table = np.array([np.broadcast_to(evaluate_on_grid(d, grid), grid.shape)
                              for d in disturbances], dtype=float)
            table.setflags(write=False)  # the type of d_fine: one compiled channels_hold
            beyond[block] = table
        return beyond[block], width * first

    def update(t, x, u, params):
        k = sample_index(t, ts, "smcde plant")
        table, base = d_table(k)
        state = np.empty(nx + config.definitions)
        state[:nx] = x
        xs = np.empty(nx + config.definitions)
        channels_hold(config, p_true, state, k, np.array(u, dtype=float).reshape(-1), table,
                      base, substeps, b, bu, stack, *stages, xs)
        return state[:nx]

    return control.NonlinearIOSystem(update, None, inputs=list(u_names), outputs=list(names),
                                     states=list(names), dt=ts, name="smcde_plant")


def to_control_channels(control, problem: ChannelsProblem | ChannelsScenario
                        ) -> ChannelsControlModels:
    """The multi-input controller, the sampled plant and their closed loop (module
    docstring); ``control`` is the imported python-control module.

    References
    ----------
    Eqs. 2, 11 and 14 per channel; docs/many-inputs.md.
    """
    instance("problem", problem, ChannelsScenario, ChannelsProblem,
             what="a multi-input scenario or its ChannelsProblem")
    problem = resolve_channels(problem) if isinstance(problem, ChannelsScenario) else problem
    sc = problem.scenario
    names = tuple(f"x_{q}" for q in range(1, sc.states + 1))
    u_names = tuple(f"u_{j}" for j in range(1, sc.outputs + 1))
    states = tuple(f"lambda_{i}_{j}" for i, n in enumerate(sc.order, start=1)
                   for j in range(1, n + 1))
    controller = _controller_system(control, problem, names, states, u_names)
    plant = _plant_system(control, problem, names, u_names)
    closed = control.interconnect([plant, controller], inplist=[],
                                  outlist=[*names, *u_names], outputs=[*names, *u_names],
                                  name="smcde_closed_loop")
    x0 = np.concatenate([np.asarray(sc.x0, dtype=float), np.zeros(len(states))])
    return ChannelsControlModels(controller=controller, plant=plant, closed_loop=closed,
                                 x0=x0, problem=problem, x_names=names, u_names=u_names,
                                 controller_states=states)
