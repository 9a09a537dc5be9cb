"""The data of a multi-input estimation: the identification experiment and logged runs.

A square plant of m outputs (docs/many-inputs.md),

    y_i^(n_i) = f_i(x, t; p) + sum_j b_ij(x; p) u_j + d_i(t),

is identified from one of two kinds of data:

* the **experiment** (equation error, Eq. 9 per channel): the scenario's *true* plant
  (``[plant.params]``) driven open loop by an excitation on every input inside its own
  limits, sampled every ``estimation.sample_time``; recorded are x(t_k) and every
  channel's highest derivative y_i^(n_i)(t_k) = f_i + (B u)_i (+ d_i with
  ``estimation.disturbance = true``, + Gaussian noise of std ``estimation.noise`` on each
  channel). Each input gets its own excitation drawn in turn from the experiment's
  generator: a multisine has its own random phases per input (a PRBS its own switching),
  so the inputs are not collinear and B's columns can be told apart. An expression of t
  would drive every input alike and is refused.
* a **logged run** (output error): a CSV with ``t``, ``y_1..y_m``, ``u_1..u_m`` and
  optionally ``x_1..x_N`` (``trajectory.csv`` of ``smcde simulate`` has them all); the
  model is started from the logged x(0) (a state not logged starts from its output
  column when it is y_i, else 0, and the data say so).

Both integrate with the arithmetic of the closed loop: the RK4 stage derivative of the
multi-input kernel (:mod:`smcde.engine.channels_kernel`), the same stack programs of the
definitions, f_i and b_ij, compiled here over a population of parameter vectors. A log
of ``smcde simulate`` replayed under its own inputs at the plant's parameters therefore
reproduces its states bit for bit (``tests/estimation/test_channels_estimate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..engine.channels_kernel import _derivative
from ..errors import DataError, ScenarioError
from ..model.channels import ChannelsProblem, resolve_channels
from ..model.stiffness import choose_substeps
from ..runtime.threads import current_kernel_threads
from ..scenario.channels import ChannelsScenario
from ..scenario.expressions import evaluate_on_grid
from ..scenario.study_schema import EXCITATIONS
from ..scenario.substitution import substitute
from .datafile import check_time, read_columns
from .identification import excitation_range, excitation_signal, stage_times

__all__ = ["ChannelsEquationErrorData", "ChannelsOutputErrorData", "ChannelsModel",
           "run_channels_experiment", "read_channels_log"]


@dataclass(frozen=True)
class ChannelsEquationErrorData:
    """The experiment's samples for the equation-error criterion (Eq. 9 per channel).

    Attributes
    ----------
    t : ndarray, shape (N,)
    u : ndarray, shape (N, m)
        The inputs applied (held over [t_k, t_k+1)).
    x : ndarray, shape (N, N_x)
        The measured state, channel by channel.
    target : ndarray, shape (N, m)
        y_i^(n_i)(t_k) of every channel (the model is f_i + (B u)_i).
    description : str
    """

    t: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]
    target: NDArray[np.float64]
    description: str


@dataclass(frozen=True)
class ChannelsOutputErrorData:
    """A logged multi-input run for the output-error criterion.

    Attributes
    ----------
    t : ndarray, shape (N,)
    u, y : ndarray, shape (N, m)
    x0 : ndarray, shape (N_x,)
        The model's start: ``x_q`` of row 0 where logged, else y_i (q the first state of
        channel i), else 0 (listed in ``assumed_zero``).
    assumed_zero : tuple of str
    description : str
    """

    t: NDArray[np.float64]
    u: NDArray[np.float64]
    y: NDArray[np.float64]
    x0: NDArray[np.float64]
    assumed_zero: tuple[str, ...]
    description: str


@njit(cache=True, nogil=True, error_model="numpy")
def _open_loop_rows(config, params, t, u, x0, substeps, sample_time, d_fine, longest, out,
                    start, stop):
    """Members ``start:stop``: x at every t_k under the zero-order-held u, RK4 with the
    multi-input kernel's stage derivative (its stage layout and times: t_k + j h,
    h = Ts / S on a uniform grid). A member whose state stops being finite is NaN
    from there on."""
    m = config.order.shape[0]
    nx = x0.shape[1]
    count = t.shape[0]
    ne = nx + config.definitions
    for member in range(start, stop):
        p = params[member]
        x, xs = np.empty(ne), np.empty(ne)
        k1, k2, k3, k4 = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
        b, bu, stack = np.empty((m, m)), np.empty(m), np.empty(longest + 1)
        uk = np.empty(m)
        for q in range(nx):
            x[q] = x0[member, q]
        failed = False
        for k in range(count):
            for q in range(nx):
                out[member, k, q] = np.nan if failed else x[q]
            if k == count - 1 or failed:
                continue
            for j in range(m):
                uk[j] = u[k, j]
            if sample_time > 0:
                h = sample_time / substeps
                tk = k * sample_time
            else:
                h = (t[k + 1] - t[k]) / substeps
                tk = t[k]
            half = h / 2
            sixth = h / 6
            for j in range(substeps):
                i0 = 2 * k * substeps + 2 * j
                tj = tk + j * h
                _derivative(config, p, x, tj, uk, d_fine, i0, b, bu, stack, k1)
                for q in range(nx):
                    xs[q] = x[q] + half * k1[q]
                _derivative(config, p, xs, tj + half, uk, d_fine, i0 + 1, b, bu, stack, k2)
                for q in range(nx):
                    xs[q] = x[q] + half * k2[q]
                _derivative(config, p, xs, tj + half, uk, d_fine, i0 + 1, b, bu, stack, k3)
                for q in range(nx):
                    xs[q] = x[q] + h * k3[q]
                _derivative(config, p, xs, tj + h, uk, d_fine, i0 + 2, b, bu, stack, k4)
                for q in range(nx):
                    x[q] = x[q] + sixth * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            for q in range(nx):
                if not np.isfinite(x[q]):
                    failed = True


@njit(cache=True, nogil=True, error_model="numpy")
def _rates_rows(config, params, x_log, t, u, d, longest, out, start, stop):
    """Members ``start:stop``: out[member, k, i] <- f_i + (B u)_i + d_i at (x_k, t_k, u_k),
    the last row of channel i's block of the kernel's stage derivative."""
    m = config.order.shape[0]
    count, nx = x_log.shape
    ne = nx + config.definitions
    for member in range(start, stop):
        p = params[member]
        x = np.empty(ne)
        rate = np.empty(nx)
        b, bu, stack = np.empty((m, m)), np.empty(m), np.empty(longest + 1)
        uk = np.empty(m)
        for k in range(count):
            for q in range(nx):
                x[q] = x_log[k, q]
            for j in range(m):
                uk[j] = u[k, j]
            _derivative(config, p, x, t[k], uk, d, k, b, bu, stack, rate)
            for i in range(m):
                out[member, k, i] = rate[config.offsets[i] + config.order[i] - 1]


def _members(kernel, members: int, *args) -> None:
    """Run ``kernel(*args, start, stop)`` over the members, in blocks on the batch threads
    (the kernels release the GIL), as :func:`smcde.engine.integrate.open_loop` does."""
    threads = current_kernel_threads()
    if threads <= 1 or members <= 1:
        kernel(*args, 0, members)
        return
    from concurrent.futures import ThreadPoolExecutor

    step = -(-members // (4 * threads))
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for future in [pool.submit(kernel, *args, s, min(s + step, members))
                       for s in range(0, members, step)]:
            future.result()


class ChannelsModel:
    """The plant of a multi-input scenario for a population of parameter vectors.

    Parameters
    ----------
    problem : ChannelsProblem
        The resolved scenario: its compiled programs (definitions, f_i, b_ij) and the
        order of its parameters (``problem.parameters``).
    """

    def __init__(self, problem: ChannelsProblem):
        self.problem = problem
        self.config = problem.config
        self.longest = int(np.max(np.diff(problem.config.starts)))
        self.parameters = problem.parameters

    def _params(self, params: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.atleast_2d(np.asarray(params, dtype=float)))

    def simulate(self, params: np.ndarray, t: np.ndarray, u: np.ndarray, x0: np.ndarray, *,
                 substeps: int, sample_time: float = 0.0,
                 d_fine: np.ndarray | None = None) -> np.ndarray:
        """x at every t_k of every member under the zero-order-held u.

        Parameters
        ----------
        params : ndarray, shape (P, len(parameters))
        t : ndarray, shape (N,)
        u : ndarray, shape (N, m)
        x0 : ndarray, shape (N_x,) or (P, N_x)
        substeps : int
            RK4 steps per interval.
        sample_time : float
            Ts of a uniform grid t_k = k Ts (steps of Ts / S, as the closed loop); 0 takes
            each interval's own length.
        d_fine : ndarray, shape (m, 2 S (N - 1) + 1), optional
            d_i at the RK4 stage times; default zeros.

        Returns
        -------
        ndarray, shape (P, N, N_x)
            NaN from the first sample where a member's state stopped being finite.
        """
        params = self._params(params)
        members, count = params.shape[0], len(t)
        nx = self.problem.scenario.states
        m = self.problem.outputs
        if d_fine is None:
            d_fine = np.zeros((m, 2 * substeps * max(count - 1, 0) + 1))
        start = np.ascontiguousarray(np.broadcast_to(np.asarray(x0, dtype=float),
                                                     (members, nx)))
        out = np.empty((members, count, nx))
        _members(_open_loop_rows, members, self.config, params,
                 np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(u, dtype=float),
                 start, int(substeps), float(sample_time), np.ascontiguousarray(d_fine),
                 self.longest, out)
        return out

    def rates(self, params: np.ndarray, x: np.ndarray, t: np.ndarray, u: np.ndarray,
              d: np.ndarray | None = None) -> np.ndarray:
        """y_i^(n_i) = f_i + (B u)_i (+ d_i) at the samples, for every member.

        Parameters
        ----------
        params : ndarray, shape (P, len(parameters))
        x : ndarray, shape (N, N_x)
        t : ndarray, shape (N,)
        u : ndarray, shape (N, m)
        d : ndarray, shape (m, N), optional
            d_i(t_k); default zeros.

        Returns
        -------
        ndarray, shape (P, N, m)
        """
        params = self._params(params)
        members, count, m = params.shape[0], len(t), self.problem.outputs
        d = np.zeros((m, count)) if d is None else np.ascontiguousarray(d, dtype=float)
        out = np.empty((members, count, m))
        _members(_rates_rows, members, self.config, params, np.ascontiguousarray(x),
                 np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(u, dtype=float),
                 d, self.longest, out)
        return out

    def substeps(self, given: int | str, interval: float) -> int:
        """RK4 steps per interval: ``simulation.substeps`` when it is a number, else the
        ``"auto"`` rule (h rho <= 0.25) with rho the plant's spectral radius under a held
        u found when the scenario was resolved (along its reference and at x0)."""
        if given != "auto":
            return int(given)
        stiffness = self.problem.stiffness
        return choose_substeps("auto", interval, stiffness.spectral_radius,
                               stiffness.at_time).substeps

    def disturbance(self, times: np.ndarray) -> np.ndarray:
        """d_i at ``times`` with the plant's parameters, shape (m, len(times))."""
        sc = self.problem.scenario
        return np.array([evaluate_on_grid(substitute(d, sc.params), times) *
                         np.ones(len(times)) for d in sc.parsed["disturbance"]])


def run_channels_experiment(scenario: ChannelsScenario,
                            rng: np.random.Generator | int | None = None,
                            model: ChannelsModel | None = None) -> ChannelsEquationErrorData:
    """Run the identification experiment of ``[estimation]`` on the true plant.

    Parameters
    ----------
    scenario : ChannelsScenario
    rng : Generator or int, optional
        The excitations (drawn input by input) and the noise; default the experiment
        stream of ``estimation.seed`` (as :func:`smcde.estimate` uses).
    model : ChannelsModel, optional
        The compiled plant of ``scenario`` (made here when not given).

    Returns
    -------
    ChannelsEquationErrorData

    Raises
    ------
    ScenarioError
        ``estimation.excitation`` an expression of t (it would drive every input alike).

    References
    ----------
    Eq. 9 per channel, Section 3.2.

    Examples
    --------
    >>> import numpy as np, smcde
    >>> sc = smcde.scenario_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 2], "b": [["1", "0.5"], ["0", "2"]],
    ...               "u_max": [1.0, 3.0]},
    ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]},
    ...     "estimation": {"samples": 50}})
    >>> data = run_channels_experiment(sc)
    >>> data.u.shape, data.target.shape, bool(np.all(np.abs(data.u) <= [1.0, 3.0]))
    ((50, 2), (50, 2), True)
    >>> bool(np.allclose(data.target, data.u @ np.array([[1.0, 0.5], [0.0, 2.0]]).T))
    True
    """
    spec = scenario.estimation
    if spec.excitation not in EXCITATIONS:
        raise ScenarioError(f"estimation.excitation = {spec.excitation!r}: one expression "
                            "would drive every input alike (collinear inputs, B's columns "
                            "could not be told apart); for many inputs use multisine or prbs")
    if rng is None:
        rng = np.random.SeedSequence(spec.seed).spawn(2)[0]
    rng = np.random.default_rng(rng)
    model = model or ChannelsModel(resolve_channels(scenario))
    problem = model.problem
    t = np.arange(spec.samples) * spec.sample_time
    columns, clipped = [], []
    for lo, hi in zip(scenario.u_min, scenario.u_max):  # one draw per input, in turn
        center, limit = excitation_range(lo, hi)
        raw = excitation_signal(spec.excitation, t, spec.amplitude * limit, rng)
        if center != 0.0:
            raw = center + raw
        columns.append(np.clip(raw, lo, hi))
        clipped.append(float(np.mean(columns[-1] != raw)))
    u = np.column_stack(columns)
    substeps = model.substeps(scenario.simulation.substeps, spec.sample_time)
    d_fine = model.disturbance(stage_times(t, substeps)) if spec.disturbance else None
    p_true = problem.p_true[None, :]
    x = model.simulate(p_true, t, u, np.array(scenario.x0), substeps=substeps,
                       sample_time=spec.sample_time, d_fine=d_fine)[0]
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
        raise ScenarioError(f"estimation: the true plant driven open loop by the excitation "
                            f"left the finite numbers at t = {t[bad]:g} s; lower "
                            "estimation.amplitude or estimation.samples")
    d = model.disturbance(t) if spec.disturbance else None
    target = model.rates(p_true, x, t, u, d)[0]
    if spec.noise > 0:
        target = target + rng.normal(0.0, spec.noise, size=target.shape)
    parts = [f"{spec.excitation} excitation on each of the {scenario.outputs} inputs "
             "(independent draws), "
             f"{spec.samples} samples every {spec.sample_time:g} s, amplitude "
             f"{spec.amplitude:g} x each input's limit",
             "disturbance on" if spec.disturbance else "disturbance off",
             *[f"excitation of input {j + 1} clipped by the actuator in "
               f"{100 * c:.0f} % of the samples" for j, c in enumerate(clipped) if c],
             f"noise std {spec.noise:g} on each channel" if spec.noise > 0 else "noise-free"]
    return ChannelsEquationErrorData(t=t, u=u, x=x, target=target,
                                     description=", ".join(parts))


def read_channels_log(path: str | Path, scenario: ChannelsScenario) -> ChannelsOutputErrorData:
    """Read a logged multi-input run (``trajectory.csv`` of ``smcde simulate``).

    Parameters
    ----------
    path : str or Path
        A CSV with ``t``, ``y_1..y_m``, ``u_1..u_m`` and optionally ``x_1..x_N``.
    scenario : ChannelsScenario
        Gives m and the orders.

    Returns
    -------
    ChannelsOutputErrorData

    Raises
    ------
    DataError
        A missing column (named), or any problem :func:`smcde.estimation.datafile.read_log`
        reports (file, line, column).
    """
    path = Path(path)
    m, nx = scenario.outputs, scenario.states
    outputs = [f"y_{i}" for i in range(1, m + 1)]
    inputs = [f"u_{j}" for j in range(1, m + 1)]
    states = [f"x_{q}" for q in range(1, nx + 1)]
    header, columns = read_columns(path, ("t", *outputs, *inputs, *states))
    missing = [c for c in ("t", *outputs, *inputs) if c not in columns]
    if missing:
        raise DataError(path, f"missing column(s) {', '.join(missing)}: a multi-input log "
                              f"needs t, y_1..y_{m}, u_1..u_{m} (and x_1..x_{nx} for the "
                              "initial state), as trajectory.csv of smcde simulate has",
                        line=1)
    t = columns["t"]
    check_time(path, t)
    x0, assumed = np.zeros(nx), []
    first = {o: i for i, o in enumerate(scenario.offsets)}
    for q, name in enumerate(states):
        if name in columns:
            x0[q] = columns[name][0]
        elif q in first:
            x0[q] = columns[outputs[first[q]]][0]
        else:
            assumed.append(name)
    desc = f"logged run {path.name} ({len(t)} samples of {m} outputs, output error)"
    if assumed:
        desc += f"; initial {', '.join(assumed)} not logged, taken as 0"
    return ChannelsOutputErrorData(t=t, u=np.column_stack([columns[c] for c in inputs]),
                                   y=np.column_stack([columns[c] for c in outputs]), x0=x0,
                                   assumed_zero=tuple(assumed), description=desc)
