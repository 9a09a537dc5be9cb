"""The controller of a multi-input scenario, one sample at a time, for the user's own loop.

``ctrl = smcde.DiscreteController(problem)`` with a multi-input scenario (or its resolved
problem) gives a :class:`ChannelsController`; at every t_k = k Ts,
``u = ctrl.step(t, x)`` computes u_k = sat(v_k) (an array of the m inputs) from the
measured state x(t_k) = x_1..x_N and advances every channel's Eq. 11 states. It calls
the controller sample that the multi-input kernel inlines
(:func:`smcde.control.channels.channels_sample`) with the resolved problem's tables, so
it is the controller ``smcde.simulate`` ran: fed simulate's states it returns simulate's
u bit for bit (tested on the arm).

A bad sample does not poison it, as in the single-input controller
(:mod:`smcde.export.stepping`): a reading that is NaN, inf or beyond
+-``simulation.state_limit`` is a fault, and the step uses that state's last good
reading instead (y_d's value, y_d_i^(j) for the state y_i^(j), before any); a sample
whose result would not be finite, or whose B_hat(x_k) is singular or ill-conditioned
(rcond_1 below :data:`~smcde.control.channels.RCOND_MIN`: the law cannot be applied),
keeps the states it had and returns the last u (sat(0) at the start).
:attr:`ChannelsController.faults` counts the samples with a fault; the returned u is
always finite and within [u_min, u_max]. (``smcde.simulate`` stops the run with an
error at a singular B_hat instead: a simulation can stop, a controller in a loop must
return a command.)

Not built for m > 1: the stream log (``log=``), ``evaluate`` (the stateless form) and
sensors and observers (refused by the scenario).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.channels import RCOND_MIN, channels_sample
from ..errors import ArgumentError, ScenarioError
from ..model.channels import ChannelsProblem, resolve_channels
from ..model.reference import Reference
from ..runtime.arguments import instance, number, real_array
from ..scenario.channels import ChannelsScenario

__all__ = ["ChannelsController", "ChannelsControllerState"]


@dataclass(frozen=True)
class ChannelsControllerState:
    """A read-only snapshot of the multi-input stepping controller.

    Attributes
    ----------
    samples : int
        Steps taken; the next step must be at t = samples * Ts.
    lambda_ : ndarray, shape (N,)
        The Eq. 11 states, lambda_i1..lambda_in_i of each channel in the order of x
        (a copy).
    u, v, s, e, delta_u : ndarray, shape (m,)
        Of the last step (NaN before the first, and at a sample with a fault).
    rcond : float
        rcond_1 of B_hat(x_k) at the last step (NaN before the first).
    """

    samples: int
    lambda_: NDArray[np.float64]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    s: NDArray[np.float64]
    e: NDArray[np.float64]
    delta_u: NDArray[np.float64]
    rcond: float


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class ChannelsController:
    """The sampled controller of a multi-input scenario or problem, stepped by the caller.

    Made by :class:`smcde.DiscreteController` when it is given a multi-input scenario.

    Parameters
    ----------
    problem : ChannelsProblem or ChannelsScenario
        A scenario is resolved first.
    log : None
        The stream log of the single-input controller is not built for m > 1: a path is
        refused (log the returned u and :attr:`state` yourself).

    References
    ----------
    Eqs. 2, 11 and 14 per channel, B_hat(x_k) v = w; docs/many-inputs.md.

    Examples
    --------
    >>> import smcde
    >>> from smcde.scenario.channels import channels_from_dict
    >>> ctrl = smcde.DiscreteController(channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["2", "0.5"], ["0", "1"]],
    ...               "u_max": [1.0, 1.0]}, "reference": {"y_d": ["1", "0"]},
    ...     "controller": {"eta": [0.5, 0.5]}, "simulation": {"t_final": 1.0}}))
    >>> ctrl.step(0.0, [0.0, 0.0]).tolist()  # w = (eta_1, 0): v = B_hat^-1 w
    [0.25, 0.0]
    >>> ctrl.outputs, ctrl.state.samples
    (2, 1)
    """

    def __init__(self, problem: ChannelsProblem | ChannelsScenario, *, log: None = None):
        instance("problem", problem, ChannelsScenario, ChannelsProblem,
                 what="a multi-input scenario or its ChannelsProblem")
        if isinstance(problem, ChannelsScenario):
            problem = resolve_channels(problem)
        if log is not None:
            raise ScenarioError(f"log = {_shown(str(log))}: the stream log of "
                                "smcde.DiscreteController is not built for multi-input "
                                f"scenarios (plant.outputs = {problem.outputs}); log the "
                                "returned u and the controller's state yourself")
        self.problem = problem
        sc = problem.scenario
        self._config, self._row = problem.config, problem.row
        self._m, self._nx = sc.outputs, sc.states
        self._order, self._offsets = tuple(sc.order), tuple(sc.offsets)
        self._limit = float(sc.simulation.state_limit)
        longest = int(np.max(np.diff(self._config.starts)))
        self._stack = np.empty(longest + 1)
        self._x = np.empty(self._nx + self._config.definitions)
        m = self._m
        self._e, self._s, self._sigma, self._w, self._v, self._u, self._du = \
            (np.empty(m) for _ in range(7))
        self._b_hat, self._lu = np.empty((m, m)), np.empty((m, m))
        self._perm = np.empty(m, dtype=np.int64)
        self._column = np.empty(2 * m)
        self._scratch = np.empty(max(self._order))
        self._references = None  # past t_final: y_d_i^(0..n_i) of each channel
        self._zero = np.clip(np.zeros(m), self._row.u_min, self._row.u_max)
        self.reset()

    @property
    def sample_time(self) -> float:
        """Ts, seconds."""
        return self.problem.sample_time

    @property
    def outputs(self) -> int:
        """m: the outputs and the inputs."""
        return self._m

    @property
    def order(self) -> tuple[int, ...]:
        """n_i per channel; :meth:`step` receives N = sum n_i states."""
        return self._order

    @property
    def faults(self) -> int:
        """Samples with a fault so far (a bad reading, a singular B_hat, or a result that
        was not finite)."""
        return self._faults

    @property
    def state(self) -> ChannelsControllerState:
        """A snapshot of the controller's state (changing it changes nothing)."""
        lam = np.empty(self._nx)
        for n, o, zo in zip(self._order, self._offsets, self._config.z_offsets):
            lam[o:o + n] = self._z[zo:zo + n]
        return ChannelsControllerState(samples=self._k, lambda_=_frozen(lam),
                                       **{k: _frozen(v) for k, v in self._last.items()},
                                       rcond=self._rcond)

    def reset(self) -> None:
        """Back to t = 0: every lambda_i = 0."""
        self._k = 0
        self._z = np.zeros(self._nx + 2 * self._m)  # [lambda_i, w_i, xi_i] per channel
        nan = np.full(self._m, math.nan)
        self._last = dict.fromkeys(("u", "v", "s", "e", "delta_u"), nan)
        self._rcond = math.nan
        self._good = np.full(self._nx, math.nan)  # each state's last good reading
        self._good_u = self._zero.copy()
        self._faults = 0

    def _reference(self, k: int, t: float) -> tuple[np.ndarray, int]:
        yd = self.problem.yd
        if k < yd.shape[1]:
            return yd, k
        # past t_final: y_d_i^(0..n_i) from the derivatives the grid's table was made of
        if self._references is None:
            derivatives = self.problem.scenario.parsed["derivatives"]
            self._references = [Reference(tuple(d)) for d in derivatives]
        table = np.zeros((self._m, 1, yd.shape[2]))
        for i, (n, ref) in enumerate(zip(self._order, self._references)):
            table[i, 0, :n + 1] = ref.evaluate(np.array([t]))[0, :n + 1]
        return table, 0

    def _reference_states(self, yd: np.ndarray, row: int) -> np.ndarray:
        """y_d_i^(j) at the place of y_i^(j) in x."""
        out = np.empty(self._nx)
        for i, (n, o) in enumerate(zip(self._order, self._offsets)):
            out[o:o + n] = yd[i, row, :n]
        return out

    def step(self, t: float, measurement: ArrayLike) -> NDArray[np.float64]:
        """u_k = sat(v_k) at t = t_k from the state measured at t_k; advances the states.

        Parameters
        ----------
        t : float
            The sample time; must be the next sample, k Ts, k = steps taken so far.
        measurement : array_like, shape (N,)
            x_1..x_N, channel by channel (y_1, y_1', .., y_2, ..).

        Returns
        -------
        ndarray, shape (m,)
            The inputs u_k to hold until the next sample.

        Raises
        ------
        ScenarioError
            t is not the next sample time, or the measurement has the wrong length or is
            not numbers (a NaN, inf or implausible value is a fault, not an error: see
            the module docstring).
        """
        k, ts = self._k, self.sample_time
        expected = k * ts
        if not abs(number("t", t) - expected) <= 1e-9 * max(ts, abs(expected)):
            raise ScenarioError(f"DiscreteController.step: t = {t!r} is not the next sample "
                                f"t_k = k Ts = {expected:.12g} s (k = {k}, Ts = {ts:g}); "
                                "call step once per sample, in order, or reset()")
        try:
            meas = real_array("measurement", measurement)
        except ArgumentError:
            meas = None
        if meas is None or meas.shape != (self._nx,):
            raise ScenarioError(f"DiscreteController.step: measurement = {_shown(measurement)}"
                                f" must be {self._nx} numbers (x_1..x_{self._nx}, channel by "
                                "channel)")
        tk = k * ts  # as the kernel computes it
        yd, row = self._reference(k, tk)
        with np.errstate(invalid="ignore"):
            good = np.abs(meas) <= self._limit  # NaN and inf fail it
        fault = not good.all()
        if fault:
            held = np.where(np.isnan(self._good), self._reference_states(yd, row), self._good)
            meas = np.where(good, meas, held)
        self._good = np.where(good, meas, self._good)
        before = self._z.copy()
        self._x[:self._nx] = meas
        rcond = channels_sample(self._config, self._row, tk, yd, row, self._x, self._z,
                                self._e, self._s, self._sigma, self._w, self._v, self._u,
                                self._du, self._b_hat, self._lu, self._perm, self._column,
                                self._scratch, self._stack)
        self._rcond = float(rcond)
        if not (rcond >= RCOND_MIN and np.isfinite(self._v).all()
                and np.isfinite(self._z).all()):  # never into the states
            self._z, fault = before, True
            u = self._good_u.copy()
            nan = np.full(self._m, math.nan)
            self._last = {"u": u, "v": nan, "s": nan, "e": nan, "delta_u": nan}
        else:
            u = self._u.copy()
            self._last = {"u": u, "v": self._v.copy(), "s": self._s.copy(),
                          "e": self._e.copy(), "delta_u": self._du.copy()}
        self._good_u = u
        self._faults += fault
        self._k = k + 1
        return u.copy()


def _shown(value: object) -> str:
    """At most 80 characters of ``value``'s repr ("?" if its repr fails)."""
    try:
        return f"{value!r:.80}"
    except Exception:  # noqa: BLE001 - a caller's repr
        return "?"
