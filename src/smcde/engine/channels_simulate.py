"""One run of a multi-input closed loop, its trajectory table and its metrics.

The loop is :func:`smcde.engine.channels_kernel.run_channels`; the conventions are those
of the single-input run (:mod:`smcde.engine.simulate`): logged row k holds the state at
t_k = k Ts and the control computed from it, u and delta_u held until t_{k+1}.

``trajectory.csv`` (a promised interface): ``t``, ``x_1..x_N``; per channel i ``y_i``,
``y_d_i``, ``e_i``, ``s_i``, ``lambda_i_1..lambda_i_{n_i}``; per input j ``v_j``,
``u_j``, ``delta_u_j``. ``metrics.json``: ``channels`` (per channel, the single-input
keys: rms and max |y_i - y_d_i| over the run and its second half, ``time_to_accuracy``,
``settled``, ``saturated_fraction`` and ``control_total_variation`` of input i,
``max_abs_lambda_1`` of lambda_i1) and ``worst`` (the worst of each over the channels).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np
from numpy.typing import NDArray

from ..control.channels import RCOND_MIN
from ..errors import SimulationError
from ..files import atomic_writer
from ..model.channels import ChannelsProblem
from ..runtime.arguments import instance
from ..runtime.resources import MemoryEstimate, check_memory
from ..runtime.threads import LONG_WORK, run_tasks
from ..scenario.channels import ChannelsScenario
from .channels_kernel import (
    STATUS_SINGULAR,
    ChannelsShared,
    channels_work_length,
    run_channels,
)
from .kernel import ACCUMULATORS
from .simulate import CSV_ROWS, csv_rows
from .summary import summarize

__all__ = ["ChannelsResult", "ChannelMetrics", "WorstMetrics", "ChannelsMetrics",
           "run_channels_problem", "channels_columns", "channels_metrics"]


def channels_columns(order: tuple[int, ...]) -> list[str]:
    """The ``trajectory.csv`` column names of a multi-input run with orders n_i.

    Examples
    --------
    >>> channels_columns((2, 1))
    ['t', 'x_1', 'x_2', 'x_3', 'y_1', 'y_d_1', 'e_1', 's_1', 'lambda_1_1', 'lambda_1_2', \
'y_2', 'y_d_2', 'e_2', 's_2', 'lambda_2_1', 'v_1', 'u_1', 'delta_u_1', 'v_2', 'u_2', \
'delta_u_2']
    """
    out = ["t"] + [f"x_{q}" for q in range(1, sum(order) + 1)]
    for i, n in enumerate(order, start=1):
        out += [f"y_{i}", f"y_d_{i}", f"e_{i}", f"s_{i}"]
        out += [f"lambda_{i}_{q}" for q in range(1, n + 1)]
    for j in range(1, len(order) + 1):
        out += [f"v_{j}", f"u_{j}", f"delta_u_{j}"]
    return out


@dataclass(frozen=True, repr=False)
class ChannelsResult:
    """One multi-input closed-loop run; time is the leading axis of every array.

    Attributes
    ----------
    scenario : ChannelsScenario
    t : ndarray, shape (N,)
    x : ndarray, shape (N, N_x)
        The plant state at t_k, channel by channel.
    y_d : ndarray, shape (N, m)
        y_d_i(t_k).
    e, s : ndarray, shape (N, m)
        Compensated errors y_i - y_d_i - lambda_i1 and sliding variables (Eq. 2).
    lambda_ : ndarray, shape (N, N_x)
        The Eq. 11 states, lambda_i1..lambda_in_i of each channel in the order of x.
    v, u, delta_u : ndarray, shape (N, m)
        Designed control (the solution of B_hat(x_k) v = w), u = sat(v), u - v.
    disturbance : ndarray, shape (N, m)
        d_i(t_k).
    problem : ChannelsProblem
    accumulators : ndarray, shape (m, len(ACCUMULATORS))
        Per channel, the kernel's sums (:data:`smcde.engine.kernel.ACCUMULATORS`).
    """

    scenario: ChannelsScenario
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y_d: NDArray[np.float64]
    e: NDArray[np.float64]
    s: NDArray[np.float64]
    lambda_: NDArray[np.float64]
    v: NDArray[np.float64]
    u: NDArray[np.float64]
    delta_u: NDArray[np.float64]
    disturbance: NDArray[np.float64]
    problem: ChannelsProblem = field(repr=False)
    accumulators: NDArray[np.float64] = field(repr=False)

    @property
    def y(self) -> NDArray[np.float64]:
        """Outputs y_i = x at the first state of channel i, shape (N, m)."""
        return self.x[:, list(self.scenario.offsets)]

    @property
    def tracking_error(self) -> NDArray[np.float64]:
        """y_i - y_d_i, shape (N, m)."""
        return self.y - self.y_d

    def table(self) -> NDArray[np.float64]:
        """Every logged column in the order of :func:`channels_columns`."""
        return self._block(slice(None))

    def _block(self, rows: slice) -> NDArray[np.float64]:
        parts = [self.t[rows, None], self.x[rows]]
        x = self.x[rows]
        for i, (o, n) in enumerate(zip(self.scenario.offsets, self.scenario.order)):
            parts += [x[:, o:o + 1], self.y_d[rows, i:i + 1], self.e[rows, i:i + 1],
                      self.s[rows, i:i + 1], self.lambda_[rows, o:o + n]]
        for j in range(self.scenario.outputs):
            parts += [self.v[rows, j:j + 1], self.u[rows, j:j + 1],
                      self.delta_u[rows, j:j + 1]]
        return np.concatenate(parts, axis=1)

    def to_csv(self, path, *, every: int = 1) -> None:
        """Write ``trajectory.csv`` (columns of :func:`channels_columns`) atomically, every
        value as the shortest text that reads back as the same double."""
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every = {every!r}: expected an integer >= 1")
        with atomic_writer(path) as handle:
            handle.write(",".join(channels_columns(self.scenario.order)) + "\n")
            for start in range(0, len(self.t), CSV_ROWS * every):
                handle.write(csv_rows(self._block(slice(start, start + CSV_ROWS * every,
                                                        every))))

    def __repr__(self) -> str:
        return (f"ChannelsResult({self.scenario.name!r}: m = {self.scenario.outputs}, "
                f"orders {list(self.scenario.order)}, {len(self.t)} samples, "
                f"t = 0..{self.t[-1]:g} s)")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def run_channels_problem(problem: ChannelsProblem) -> ChannelsResult:
    """Run the multi-input closed loop of a resolved problem once, logging every sample.

    Raises
    ------
    SimulationError
        If the state leaves ``simulation.state_limit`` or becomes non-finite, or
        B_hat(x_k) is singular or ill-conditioned (rcond_1 below
        :data:`~smcde.control.channels.RCOND_MIN`): the message gives the time, the state
        and rcond.

    References
    ----------
    Eqs. 1, 2, 11 and 14 per channel; docs/many-inputs.md.
    """
    instance("problem", problem, ChannelsProblem, what="a ChannelsProblem")
    sc = problem.scenario
    m, nx, count = sc.outputs, sc.states, len(problem.t)
    # per sample: the logged x, lambda (N_x each), e, s, v, u, delta_u and y_d (m each), and
    # the problem's tables y_d^(0..n_max) and d on the 2 S stage times (m each)
    values = 2 * nx + 6 * m + m * (max(sc.order) + 1 + 2 * problem.substeps)
    check_memory(MemoryEstimate(
        int(count * values * 8), f"simulate: {count} samples x {values} values x 8 bytes "
        f"({m} channels, {nx} states, {problem.substeps} RK4 substeps)",
        ("simulation.t_final", "simulation.sample_time")))
    config = problem.config
    shared = ChannelsShared(yd=problem.yd, d_fine=problem.d_fine, substeps=problem.substeps,
                            limit=float(sc.simulation.state_limit),
                            mu=np.array(sc.mu, dtype=float),
                            x0=np.array(sc.x0, dtype=float), p_true=problem.p_true)
    out_x, out_lam = np.empty((count, nx)), np.empty((count, nx))
    signals = [np.empty((count, m)) for _ in range(5)]
    acc, final = np.empty((m, len(ACCUMULATORS))), np.empty(nx)
    longest = int(np.max(np.diff(config.starts)))
    work = np.empty(channels_work_length(nx, m, max(sc.order), longest, config.definitions))
    call = partial(run_channels, shared, config, problem.row, True, out_x, out_lam, *signals,
                   acc, final, np.empty(m, dtype=np.int64), work)
    # a long run on a worker thread, so that Ctrl-C and SIGTERM are honoured at once
    status = call() if count * problem.substeps <= LONG_WORK else run_tasks([call], 1)[0]
    if status == STATUS_SINGULAR:
        t = float(acc[0, -1])
        raise SimulationError(
            f"controller.b_hat: B_hat(x) is singular or ill-conditioned at t = {t:.6g} s "
            f"(x = {_fmt(final)}): rcond_1 = {acc[0, ACCUMULATORS.index('samples')]:.3g} < "
            f"{RCOND_MIN:g}; the controller solves B_hat(x_k) v = w at every sample and stops "
            "rather than apply another law (check controller.b_hat, or plant.b at "
            "[controller.params]; docs/many-inputs.md)")
    if status:
        t = float(acc[0, -1])
        state = "non-finite" if not np.all(np.isfinite(final)) else \
            f"above simulation.state_limit = {sc.simulation.state_limit:g}"
        raise SimulationError(
            f"the run diverged at t = {t:.6g} s: state {_fmt(final)} is {state}. Likely "
            "cause: the saturated loop may be unstable for these gains and limits, or f "
            "grows faster than the inputs can counter (check plant.f, plant.b, "
            "controller.b_hat, controller.c, controller.eta and the limits)")
    e, s, v, u, du = (_frozen(a) for a in signals)
    return ChannelsResult(scenario=sc, t=problem.t, x=_frozen(out_x),
                          y_d=_frozen(problem.yd[:, :, 0].T), e=e, s=s,
                          lambda_=_frozen(out_lam), v=v, u=u, delta_u=du,
                          disturbance=problem.disturbance, problem=problem,
                          accumulators=_frozen(acc))


@dataclass(frozen=True)
class ChannelMetrics:
    """The metrics of channel i (the single-input keys of ``metrics.json``).

    Attributes
    ----------
    rms_tracking_error, max_abs_tracking_error : float
        Of y_i - y_d_i over the run.
    rms_tracking_error_second_half, max_abs_tracking_error_second_half : float
        Over t >= t_final / 2.
    mu : float
        ``reference.mu[i]``.
    time_to_accuracy : float or None
        The single-input settling rule (:mod:`smcde.engine.summary`) with mu_i.
    settled : bool
    saturated_fraction : float
        Share of samples with v_i outside [u_min_i, u_max_i].
    control_total_variation : float
        sum |u_i,k+1 - u_i,k|.
    max_abs_lambda_1 : float
        Largest |lambda_i1|.
    """

    rms_tracking_error: float
    max_abs_tracking_error: float
    rms_tracking_error_second_half: float
    max_abs_tracking_error_second_half: float
    mu: float
    time_to_accuracy: float | None
    settled: bool
    saturated_fraction: float
    control_total_variation: float
    max_abs_lambda_1: float


@dataclass(frozen=True)
class WorstMetrics:
    """The worst of each :class:`ChannelMetrics` field over the channels: the largest
    errors, fraction, variation and |lambda_1|; the latest ``time_to_accuracy`` (None if a
    channel never settled); ``settled`` when every channel settled."""

    rms_tracking_error: float
    max_abs_tracking_error: float
    rms_tracking_error_second_half: float
    max_abs_tracking_error_second_half: float
    time_to_accuracy: float | None
    settled: bool
    saturated_fraction: float
    control_total_variation: float
    max_abs_lambda_1: float


@dataclass(frozen=True)
class ChannelsMetrics:
    """Metrics of a multi-input run: ``channels`` (one per channel) and ``worst``."""

    channels: tuple[ChannelMetrics, ...]
    worst: WorstMetrics

    def to_dict(self) -> dict:
        """The ``metrics.json`` mapping: ``channels`` (a list) and ``worst``."""
        return {"channels": [asdict(c) for c in self.channels], "worst": asdict(self.worst)}


def channels_metrics(result: ChannelsResult) -> ChannelsMetrics:
    """Per-channel metrics from the kernel's accumulators (:func:`summarize`, the code of
    single runs and batches), and the worst over the channels.

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> from smcde.model.channels import resolve_channels
    >>> r = run_channels_problem(resolve_channels(channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0"], ["0", "1"]],
    ...               "u_max": [2.0, 2.0], "x0": [0.5, -0.5]},
    ...     "reference": {"y_d": ["0", "0"]},
    ...     "controller": {"eta": [1.0, 1.0], "switching": "sat"},
    ...     "simulation": {"t_final": 2.0}})))
    >>> [(c.settled, c.max_abs_tracking_error_second_half < 1e-5)
    ...  for c in channels_metrics(r).channels]
    [(True, True), (True, True)]
    """
    instance("result", result, ChannelsResult, what="a ChannelsResult")
    sc, ts = result.scenario, result.problem.sample_time
    channels = []
    for i in range(sc.outputs):
        mu = float(sc.mu[i])
        got = summarize(result.accumulators[i:i + 1], np.zeros(1), ts, mu)
        tta = float(got["time_to_accuracy"][0])
        channels.append(ChannelMetrics(
            rms_tracking_error=float(got["rms_tracking_error"][0]),
            max_abs_tracking_error=float(got["max_abs_tracking_error"][0]),
            rms_tracking_error_second_half=float(got["rms_tracking_error_second_half"][0]),
            max_abs_tracking_error_second_half=float(
                got["max_abs_tracking_error_second_half"][0]),
            mu=mu, time_to_accuracy=None if np.isnan(tta) else tta,
            settled=bool(got["settled"][0]),
            saturated_fraction=float(got["saturated_fraction"][0]),
            control_total_variation=float(got["control_total_variation"][0]),
            max_abs_lambda_1=float(got["max_abs_lambda_1"][0])))
    times = [c.time_to_accuracy for c in channels]

    def worst(name: str) -> float:
        return max(getattr(c, name) for c in channels)

    return ChannelsMetrics(channels=tuple(channels), worst=WorstMetrics(
        rms_tracking_error=worst("rms_tracking_error"),
        max_abs_tracking_error=worst("max_abs_tracking_error"),
        rms_tracking_error_second_half=worst("rms_tracking_error_second_half"),
        max_abs_tracking_error_second_half=worst("max_abs_tracking_error_second_half"),
        time_to_accuracy=None if any(v is None for v in times) else max(times),
        settled=all(c.settled for c in channels),
        saturated_fraction=worst("saturated_fraction"),
        control_total_variation=worst("control_total_variation"),
        max_abs_lambda_1=worst("max_abs_lambda_1")))
