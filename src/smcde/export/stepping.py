"""The controller of a scenario, one sample at a time, for the user's own loop.

``ctrl = DiscreteController(scenario)``; at every t_k = k Ts, ``u = ctrl.step(t, x)``
computes u_k = sat(v_k) from the measured state and advances the compensation
states. It calls the controller sample that the closed-loop kernel inlines
(:func:`smcde.control.controller.controller_sample`), with the kernel's own inputs
(:func:`smcde.engine.inputs.loop_inputs`), so it is the controller that
``smcde.simulate`` ran: a replay of a logged run reproduces u, v, s and every state
(tested against a loop written in the tests from the update rules). With
``log=path`` it writes the ``trajectory.csv`` columns of ``simulate`` as it runs, for
``smcde estimate --data``.

A bad sample does not poison it (as in the generated C): a reading that is NaN, inf or
beyond +-``simulation.state_limit`` is a fault, and the step uses that channel's last
good reading instead (y_d's value at the start); a sample whose result would be NaN or
inf (v, or any state) keeps the states it had and returns the last u (0 within the
limits at the start). :attr:`DiscreteController.faults` counts the samples with a
fault; the returned u is always finite and within [u_min, u_max].

With ``reference.source = "command"`` the reference comes from the caller at run time:
``ctrl.step(t, x, command=r)`` passes the command r_k, and the controller's reference
filter turns it into y_d^(0..n) (:mod:`smcde.control.reference_filter`), as in
``simulate``; a command that is NaN, inf or outside the scenario's range is a fault
too: the last good command is held (:attr:`DiscreteController.command_faults` counts
those). A caller that already has y_d and its derivatives passes them instead,
``ctrl.step(t, x, reference=(y_d, y_d', ..., y_d^(n)))``: the law uses them as they are
and the filter neither runs nor moves (for either source; with ``source =
"expression"`` they replace the scenario's y_d at that sample). A reference with an
entry that is NaN or inf is a fault like a bad command: the last good reference (every
entry; zeros before any) is used instead (:attr:`DiscreteController.reference_faults`
counts those). The C export's ``smcde_step_reference`` is the same step.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import controller_sample
from ..engine.inputs import loop_inputs
from ..engine.simulate import csv_columns, extra_columns
from ..errors import ArgumentError, ScenarioError
from ..estimation.pipeline import resolve
from ..model.controller_inputs import (
    controller_config,
    controller_scratch_size,
    controller_state_size,
    row_of,
)
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO_OR_PROBLEM, instance, number, path, real_array
from ..scenario.channels import ChannelsScenario, refuse_many_inputs
from ..scenario.spec import Scenario

__all__ = ["DiscreteController", "ControllerState"]


@dataclass(frozen=True)
class ControllerState:
    """A read-only snapshot of the stepping controller.

    Attributes
    ----------
    samples : int
        Steps taken; the next step must be at t = samples * Ts.
    lambda_ : ndarray, shape (n,)
        Eq. 11 state (a copy).
    w, xi : float
        Super-twisting integral and ``chen-ge-ren`` state (0 when unused).
    u, v, s, e, delta_u : float
        Of the last step (NaN before the first).
    disturbance_estimate : float or None
        d_k of the implicit law's one-sample disturbance estimate after the last step
        (``controller.disturbance_estimate``; 0 before the first), None without it.
    reference : ndarray, shape (n + 1,), or None
        y_d^(0..n) the last step's law used (None before the first).
    """

    samples: int
    lambda_: NDArray[np.float64]
    w: float
    xi: float
    u: float
    v: float
    s: float
    e: float
    delta_u: float
    disturbance_estimate: float | None = None
    reference: NDArray[np.float64] | None = None


class DiscreteController:
    """The sampled controller of a scenario or resolved problem, stepped by the caller.

    Parameters
    ----------
    problem : Problem or Scenario
        A scenario is resolved first (estimating b_hat when it says "estimate"). A
        multi-input scenario or its ChannelsProblem gives the multi-input controller
        instead (:class:`~smcde.export.stepping_channels.ChannelsController`).
    log : path, optional
        Write ``trajectory.csv`` rows (the columns of ``simulate``) while stepping:
        to ``<log>.partial``, flushed every row, renamed to ``log`` by :meth:`close`.

    Examples
    --------
    >>> import smcde
    >>> ctrl = DiscreteController(smcde.load_scenario("paper-motor").with_values(
    ...     {"controller.b_hat": 23.0}))
    >>> round(ctrl.step(0.0, [0.0, 0.0]), 4)   # v(0) = 0.8913 > u_max: saturated
    0.43
    >>> ctrl.state.samples, ctrl.sample_time
    (1, 0.001)
    """

    def __new__(cls, problem: Problem | Scenario, *, log: str | os.PathLike | None = None):
        # a multi-input scenario or problem: its own controller (export/stepping_channels.py)
        if isinstance(getattr(problem, "scenario", problem), ChannelsScenario):
            from .stepping_channels import ChannelsController
            return ChannelsController(problem, log=log)
        return super().__new__(cls)

    def __init__(self, problem: Problem | Scenario, *, log: str | os.PathLike | None = None):
        refuse_many_inputs(problem, "smcde.DiscreteController")
        instance("problem", problem, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
        log = path("log", log, none=True)
        if isinstance(problem, Scenario):
            problem = resolve(problem)
        self.problem = problem
        self._shared, va = loop_inputs(problem)
        self._config = controller_config(problem)
        self._row = row_of(va, 0)
        self._n = problem.order
        self._measured = problem.scenario.sensor.measured
        self._m = len(self._measured)
        self._stack = np.empty(max(self._config.code.shape[0],
                                   self._config.jac_code.shape[0]) + 1)
        self._scratch = np.empty(controller_scratch_size(problem))
        self._xhat = np.zeros(self._n)
        self._size = controller_state_size(problem)
        self._filter = self._config.ref_filter  # None unless reference.source = "command"
        self._given = self._config._replace(ref_filter=None)  # for reference=(...)
        self._limit = float(problem.scenario.simulation.state_limit)  # of a good reading
        self._channel = np.array([i - 1 for i in self._measured], dtype=np.int64)
        self._log_path = Path(log) if log is not None else None
        self._log = None
        self.reset()

    @property
    def sample_time(self) -> float:
        """Ts, seconds."""
        return float(self._shared.ts)

    @property
    def order(self) -> int:
        """n: the plant's order (the length of x_hat)."""
        return self._n

    @property
    def measured(self) -> tuple[int, ...]:
        """The 1-based states :meth:`step` receives, in order (``sensor.measured``)."""
        return self._measured

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """The state the law used at the last step (the observer's estimate; a copy)."""
        return self._xhat.copy()

    @property
    def faults(self) -> int:
        """Samples with a fault so far (a bad reading or command, or a result that was
        not finite)."""
        return self._faults

    @property
    def commanded(self) -> bool:
        """Whether :meth:`step` takes a command (``reference.source = "command"``)."""
        return self._filter is not None

    @property
    def command_faults(self) -> int:
        """Commands that were NaN, inf or outside the range so far (each held)."""
        if self._filter is None:
            return 0
        return int(self._z[self._filter.offset + self._n + 2])

    @property
    def reference_faults(self) -> int:
        """References passed to :meth:`step` with an entry NaN or inf so far (each
        replaced by the last good reference)."""
        return self._reference_faults

    @property
    def state(self) -> ControllerState:
        """A snapshot of the controller's state (changing it changes nothing)."""
        n = self._n
        lam = self._z[:n].copy()
        lam.setflags(write=False)
        estimate = float(self._z[self._config.estimate_at]) if self._config.estimate else None
        reference = None if self._used is None else self._used.copy()
        if reference is not None:
            reference.setflags(write=False)
        return ControllerState(samples=self._k, lambda_=lam, w=float(self._z[n]),
                               xi=float(self._z[n + 1]), **self._last,
                               disturbance_estimate=estimate, reference=reference)

    def reset(self) -> None:
        """Back to t = 0: lambda = 0, w = 0, xi = 0; a running log starts again."""
        self._k = 0
        self._z = np.zeros(self._size)  # [lambda_1..lambda_n, w, xi, the observer's]
        self._last = dict.fromkeys(("u", "v", "s", "e", "delta_u"), math.nan)
        self._good = np.full(self._m, math.nan)  # each channel's last good reading
        self._good_u = math.nan
        self._faults = 0
        self._good_reference = None  # the last good reference=(...) (zeros before any)
        self._reference_faults = 0
        self._used = None  # y_d^(0..n) of the last step
        if self._log_path is not None:
            self._open_log()

    def _reference(self, k: int, t: float) -> tuple[np.ndarray, int]:
        yd = self._shared.yd
        if k < yd.shape[0]:
            return yd, k
        # past t_final: y_d^(0..n) by the programs that made the grid's table (and that
        # the C export prints), so the values are those of the C controller
        table = np.ascontiguousarray(self.problem.reference.evaluate(np.array([t])))
        table.setflags(write=False)  # the type of the grid's table: one compiled sample
        return table, 0

    # -- stateless form (for python-control and other simulators) ---------------------
    def evaluate(self, k: int, x: ArrayLike, states: ArrayLike, command: ArrayLike = None
                 ) -> tuple[dict, np.ndarray]:
        """The law at sample k from x and a state vector, without changing the controller.

        Parameters
        ----------
        k : int
            Sample index (t_k = k Ts).
        x : array_like, shape (n,)
        states : array_like, shape (n + 2,)
            [lambda_1..lambda_n, w, xi] before the sample (zeros at k = 0); then the
            observer's states, the disturbance estimate's (d, s^, primed) and, with
            ``reference.source = "command"``, the reference filter's
            (:mod:`smcde.control.reference_filter`), when the scenario has them.
        command : float, optional
            The command r_k (``reference.source = "command"`` only, and then required).

        Returns
        -------
        signals : dict
            ``u``, ``v``, ``s``, ``e``, ``delta_u`` of the sample.
        new_states : ndarray, shape (n + 2,)
            The states after the sample (what :meth:`step` would leave).
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ScenarioError(f"DiscreteController.evaluate: k = {k!r} must be a sample "
                                "index, an integer >= 0")
        states = np.array(states, dtype=float)
        if states.shape != (self._size,):
            raise ScenarioError(f"DiscreteController.evaluate: states has shape {states.shape}; "
                                f"expected ({self._size},): lambda_1..lambda_{self._n}, w, xi"
                                + ("" if self._config.observer is None else
                                   ", then the observer's states")
                                + ("" if not self._config.estimate else
                                   ", then the disturbance estimate's d, s^, primed")
                                + ("" if self._filter is None else
                                   ", then the reference filter's"))
        saved = (self._k, self._z, self._last, self._log, self._xhat.copy(), self._good,
                 self._good_u, self._faults, self._used)
        try:
            self._k, self._z, self._log = int(k), states, None
            self.step(int(k) * self.sample_time, x, command)
            return dict(self._last), self._z.copy()
        finally:
            (self._k, self._z, self._last, self._log, self._xhat, self._good, self._good_u,
             self._faults, self._used) = saved

    def step(self, t: float, measurement: ArrayLike, command: ArrayLike = None, *,
             reference: ArrayLike = None) -> float:
        """u_k = sat(v_k) at t = t_k from the measurement at t_k; advances the states.

        Parameters
        ----------
        t : float
            The sample time; must be the next sample, k Ts, k = steps taken so far.
        measurement : array_like, shape (m,)
            The measured channels, the states of :attr:`measured` in order: without
            ``[sensor]`` every state x_1..x_n.
        command : float or array_like of one number, optional
            The command r_k at t_k: required with ``reference.source = "command"`` (unless
            ``reference`` is given), refused otherwise. NaN, inf or a value outside
            [``reference.command_min``, ``reference.command_max``] is a fault: the last good
            command is held.
        reference : array_like, shape (n + 1,), optional
            y_d, y_d', ..., y_d^(n) at t_k, used as they are instead of the scenario's y_d
            or the filter's output (the filter then does not move). An entry that is NaN
            or inf is a fault: the last good reference is used (zeros before any).

        Returns
        -------
        float
            The control u_k to hold until the next sample.

        Raises
        ------
        ScenarioError
            t is not the next sample time, or the measurement has the wrong length or is
            not numbers (a NaN, inf or implausible value is a fault, not an error: see
            the module docstring); a command missing, given where the scenario takes
            none, or not one number; a reference not n + 1 numbers.
        """
        k, ts = self._k, self.sample_time
        expected = k * ts
        if not abs(number("t", t) - expected) <= 1e-9 * max(ts, abs(expected)):
            raise ScenarioError(f"DiscreteController.step: t = {t!r} is not the next sample "
                                f"t_k = k Ts = {expected:.12g} s (k = {k}, Ts = {ts:g}); "
                                "call step once per sample, in order, or reset()")
        try:  # real numbers only: complex (its imaginary part cast away) and bool refused
            meas = real_array("measurement", measurement)
        except ArgumentError:  # whatever the object raised: the message below
            meas = None
        if meas is None or meas.shape != (self._m,):
            names = ", ".join(f"x_{i}" for i in self._measured)
            raise ScenarioError(f"DiscreteController.step: measurement = "
                                f"{_shown(measurement)} must be {self._m} numbers ({names})")
        tk = k * ts  # as the kernel computes it
        held_reference = self._good_reference
        config, yd, row, start, bad_reference = self._inputs(k, tk, command, reference)
        with np.errstate(invalid="ignore"):
            good = np.abs(meas) <= self._limit  # NaN and inf fail it
        fault = not good.all()
        if fault:  # the channel's last good reading (y_d's value before any)
            held = np.where(np.isnan(self._good), start[self._channel], self._good)
            meas = np.where(good, meas, held)
        before, xhat, kept = self._z.copy(), self._xhat.copy(), self._good
        self._good = np.where(good, meas, self._good)
        held_commands = self.command_faults
        e0, s, v, u, du = controller_sample(config, self._row, tk, yd, row, meas,
                                            self._z, self._xhat, self._scratch, self._stack)
        fault = fault or bad_reference or self.command_faults > held_commands
        # y_d^(0..n) the law used: the filter's state before the sample, or the row
        used = np.array(start if config.ref_filter is not None else yd[row], dtype=float)
        if not (math.isfinite(v) and np.isfinite(self._z).all() and
                np.isfinite(self._xhat).all()):  # never into the states
            self._z, self._xhat, self._good, fault = before, xhat, kept, True
            self._good_reference = held_reference
            lo, hi = float(self._row.u_min), float(self._row.u_max)
            u = self._good_u if math.isfinite(self._good_u) else min(max(0.0, lo), hi)
            e0 = s = v = du = math.nan
        self._good_u = u
        self._faults += fault
        self._reference_faults += bad_reference
        self._used = used
        if self._log is not None:
            self._write_row(tk, meas, used, e0, s, v, u, du, before)
        self._last = {"u": float(u), "v": float(v), "s": float(s), "e": float(e0),
                      "delta_u": float(du)}
        self._k = k + 1
        return float(u)

    def _inputs(self, k: int, tk: float, command, reference):
        """(config, the table the sample reads, its row, y_d^(0..n) a bad reading falls back
        on before any good one, whether a given reference was a fault) for this step's
        command or reference."""
        n = self._n
        if reference is not None:
            try:
                given = real_array("reference", reference)
            except ArgumentError:
                given = None
            if given is None or given.shape != (n + 1,):
                raise ScenarioError(f"DiscreteController.step: reference = "
                                    f"{_shown(reference)} must be {n + 1} numbers (y_d, "
                                    f"y_d', ..., y_d^({n}) at t)")
            if command is not None:
                raise ScenarioError("DiscreteController.step: give a command or a reference, "
                                    "not both")
            bad = not np.isfinite(given).all()
            if bad:  # the last good reference, every entry (zeros before any)
                given = np.zeros(n + 1) if self._good_reference is None else \
                    self._good_reference
            else:
                self._good_reference = given.copy()
            table = np.ascontiguousarray(given.reshape(1, n + 1))
            table.setflags(write=False)
            return self._given, table, 0, table[0], bad
        if self._filter is None:
            if command is not None:
                raise ScenarioError(f"DiscreteController.step: command = {_shown(command)} is "
                                    "for reference.source = \"command\"; this scenario's "
                                    "reference is reference.y_d (pass reference=(y_d, ...) to "
                                    "give y_d and its derivatives instead)")
            yd, row = self._reference(k, tk)
            return self._config, yd, row, yd[row], False
        if command is None:
            raise ScenarioError("DiscreteController.step: command is required: the scenario's "
                                "reference.source is \"command\" (pass command=r, the "
                                "command at t; or reference=(y_d, ...))")
        try:
            value = real_array("command", command)
        except ArgumentError:
            value = None
        if value is None or value.size != 1 or value.ndim > 1:
            raise ScenarioError(f"DiscreteController.step: command = {_shown(command)} must "
                                "be one number (the command r at t)")
        table = np.ascontiguousarray(value.reshape(1, 1))
        table.setflags(write=False)
        at = self._filter.offset
        if self._z[at + n + 3] != 0.0:  # started: the filter's y_d^(0..n) before the sample
            start = self._z[at:at + n + 1].copy()
        else:  # at rest at the first command (the held value if it is a fault)
            r = float(table[0, 0])
            low, high = self._filter.low, self._filter.high
            r = r if low <= r <= high else min(max(0.0, low), high)
            start = np.r_[r, np.zeros(n)]
        return self._config, table, 0, start, False

    # -- the stream log -------------------------------------------------------------
    def _open_log(self) -> None:
        self._close_handle()
        partial = self._log_path.with_name(self._log_path.name + ".partial")
        self._log = open(partial, "w", encoding="utf-8")  # noqa: SIM115 (kept open)
        columns = csv_columns(self._n, extra=extra_columns(self.problem.scenario))
        self._log.write(",".join(columns) + "\n")
        self._extra = extra_columns(self.problem.scenario)

    def _write_row(self, t, meas, yd, e0, s, v, u, du, z) -> None:
        # the columns of simulate's trajectory.csv; what the controller knows of x is
        # x_hat (the measurement itself without [sensor]), and y is the measured y
        n = self._n
        x, y = self._xhat, meas[0]
        values = [t, *x, y, yd[0], y - yd[0], e0, s, v, u, du, *z[:n]]
        for name in self._extra:
            kind, _, index = name.partition("_")
            values.append({"w": z[n], "xi": z[n + 1]}[name] if not index else
                          (meas if kind == "meas" else x)[int(index) - 1])
        self._log.write(",".join(repr(float(value)) for value in values) + "\n")  # exact
        self._log.flush()

    def _close_handle(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def close(self) -> Path | None:
        """Finish the log: ``<log>.partial`` becomes ``log``; returns its path."""
        if self._log is None:
            return None
        partial = Path(self._log.name)
        self._close_handle()
        os.replace(partial, self._log_path)
        return self._log_path

    def __enter__(self) -> DiscreteController:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _shown(value: object) -> str:
    """At most 80 characters of ``value``'s repr ("?" if its repr fails)."""
    try:
        return f"{value!r:.80}"
    except Exception:  # noqa: BLE001 - a caller's repr
        return "?"
