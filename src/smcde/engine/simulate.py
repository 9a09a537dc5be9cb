"""One run of the sampled-data closed loop of Theorem 3.1, and its result.

Every ``sample_time`` Ts the controller reads the state x(t_k), computes
e, s and v = M / b_hat (Eq. 14), and the actuator applies u = sat(v). Both u and
delta_u = u - v are held until the next sample (zero-order hold). Between
samples the plant (Eq. 1) is integrated with ``substeps`` classical RK4 steps,
with d(t) evaluated at the RK4 stage times (it varies continuously inside a
sample), and the linear auxiliary system (Eq. 11) is stepped exactly with its
zero-order-hold discretisation. Logged row k holds the state at t_k = k Ts and
the control computed from it, k = 0 .. t_final / Ts. The loop itself is the
compiled kernel of :mod:`smcde.engine.kernel`, shared with batches.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError
from ..files import atomic_writer
from ..model.problem import Problem
from ..model.stiffness import EXPLICIT_LIMIT
from ..runtime.arguments import instance, integer, sequence
from ..runtime.frames import dataframe, html_table
from ..runtime.resources import check_memory, simulation_bytes
from ..runtime.threads import LONG_WORK, run_tasks
from ..scenario.codes import Compensation, Law
from ..scenario.schema import MAX_ORDER
from ..scenario.spec import Scenario
from .calibration import check_runs_time
from .inputs import loop_inputs
from .kernel import ACCUMULATORS, run, work_length

__all__ = ["SimulationResult", "run_problem", "csv_columns", "csv_rows", "extra_columns",
           "diverged_message"]


#: Rows of ``trajectory.csv`` formatted at a time (bounds the memory of writing it).
CSV_ROWS = 65536


def csv_columns(order: int, *, extra: tuple[str, ...] = ()) -> list[str]:
    """The ``trajectory.csv`` column names for a plant of order n (a promised interface).

    ``extra`` are the states of the law and compensator that exist in the run (``w``
    for super-twisting, ``xi`` for ``chen-ge-ren``, :func:`extra_columns`), appended.

    Examples
    --------
    >>> csv_columns(1)
    ['t', 'x_1', 'y', 'y_d', 'tracking_error', 'e', 's', 'v', 'u', 'delta_u', 'lambda_1']
    """
    order = integer("order", order, minimum=1, maximum=MAX_ORDER)
    extra = sequence("extra", extra, str, what="column names")
    return (["t"] + [f"x_{i}" for i in range(1, order + 1)]
            + ["y", "y_d", "tracking_error", "e", "s", "v", "u", "delta_u"]
            + [f"lambda_{i}" for i in range(1, order + 1)] + list(extra))


def extra_columns(scenario: Scenario) -> tuple[str, ...]:
    """The optional columns of a scenario's run: ``w`` and/or ``xi``, and with a
    ``[sensor]`` the measured channels ``meas_1..meas_m`` and the estimate
    ``xhat_1..xhat_n``."""
    c = scenario.controller
    out = (("w",) if c.law_code == Law.SUPER_TWISTING else ()) + \
        (("xi",) if c.compensation_code == Compensation.CHEN_GE_REN else ())
    if scenario.sensor.present:
        out += tuple(f"meas_{j + 1}" for j in range(len(scenario.sensor.measured)))
        out += tuple(f"xhat_{i + 1}" for i in range(scenario.plant.order))
    return out


def _extra_values(result: SimulationResult) -> list[np.ndarray]:
    """The columns of :func:`extra_columns` of a result, in order."""
    out = []
    for name in extra_columns(result.scenario):
        kind, _, index = name.partition("_")
        table = {"meas": result.measurement, "xhat": result.x_hat}.get(kind)
        out.append(getattr(result, name) if table is None else table[:, int(index) - 1])
    return out


@dataclass(frozen=True, repr=False)
class SimulationResult:
    """One closed-loop run; time is the leading axis of every array.

    Attributes
    ----------
    scenario : Scenario
        The scenario that ran (numeric b_hat and f-hat parameters): loading its TOML
        and simulating again gives the same trajectory, bit for bit.
    t : ndarray, shape (N,)
        Sample times t_k = k Ts, seconds.
    x : ndarray, shape (N, n)
        Plant state at t_k.
    reference : ndarray, shape (N, n + 1)
        y_d and its derivatives y_d^(0) .. y_d^(n) at t_k.
    e : ndarray, shape (N,)
        Compensated error e = y - y_d - lambda_1 (Section 3.3).
    s : ndarray, shape (N,)
        Sliding variable (Eq. 2).
    v : ndarray, shape (N,)
        Designed control (Eq. 14), held over [t_k, t_k+1).
    u : ndarray, shape (N,)
        Applied control sat(v).
    delta_u : ndarray, shape (N,)
        u - v, the saturation deficit driving Eq. 11.
    lambda_ : ndarray, shape (N, n)
        Auxiliary state (Eq. 11) at t_k (0 unless compensation is paper or deadzone).
    w : ndarray, shape (N,)
        The super-twisting integral w_k (0 for law smc).
    xi : ndarray, shape (N,)
        The ``chen-ge-ren`` compensator's state on s (0 for other compensations).
    measurement : ndarray, shape (N, m), or None
        With ``[sensor]``: what the controller received at t_k (the channels of
        ``sensor.measured``); None without one (the state itself is measured).
    x_hat : ndarray, shape (N, n), or None
        With ``[sensor]``: the state the law used at t_k (the observer's estimate, or
        the measured state with observer ``none``); None without one (x itself).
    disturbance : ndarray, shape (N,)
        d(t_k).
    b_hat : float
        The estimate of b the controller used.
    problem : Problem
        The resolved problem that ran (plant, reference, controller values, D).
    accumulators : ndarray, shape (len(ACCUMULATORS),)
        The kernel's running sums (:data:`smcde.engine.kernel.ACCUMULATORS`), from
        which :func:`smcde.compute_metrics` derives the metrics, as for batches.
    """

    scenario: Scenario
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    reference: NDArray[np.float64]
    e: NDArray[np.float64]
    s: NDArray[np.float64]
    v: NDArray[np.float64]
    u: NDArray[np.float64]
    delta_u: NDArray[np.float64]
    lambda_: NDArray[np.float64]
    w: NDArray[np.float64]
    xi: NDArray[np.float64]
    measurement: NDArray[np.float64] | None
    x_hat: NDArray[np.float64] | None
    disturbance: NDArray[np.float64]
    b_hat: float
    problem: Problem = field(repr=False)
    accumulators: NDArray[np.float64] = field(repr=False)

    @property
    def estimation(self):
        """The estimation run first when ``controller.b_hat = "estimate"``, else None."""
        return self.problem.controller.estimation

    @property
    def y(self) -> NDArray[np.float64]:
        """Output y = x_1, shape (N,)."""
        return self.x[:, 0]

    @property
    def y_d(self) -> NDArray[np.float64]:
        """Desired output y_d, shape (N,)."""
        return self.reference[:, 0]

    @property
    def tracking_error(self) -> NDArray[np.float64]:
        """y - y_d (without the compensation lambda_1), shape (N,)."""
        return self.y - self.y_d

    def table(self) -> NDArray[np.float64]:
        """All logged columns in the order of :func:`csv_columns`, shape (N, columns)."""
        extra = _extra_values(self)
        return np.column_stack([self.t, self.x, self.y, self.y_d, self.tracking_error, self.e,
                                self.s, self.v, self.u, self.delta_u, self.lambda_, *extra])

    def to_dataframe(self):
        """The ``trajectory.csv`` table as a pandas DataFrame (columns of :func:`csv_columns`).

        Examples
        --------
        >>> import smcde
        >>> r = smcde.simulate(smcde.load_scenario("liu-motor").with_values(
        ...     {"simulation.t_final": 0.01}))
        >>> list(r.to_dataframe().columns)[:5]
        ['t', 'x_1', 'x_2', 'y', 'y_d']
        """
        columns = csv_columns(self.x.shape[1], extra=extra_columns(self.scenario))
        table = self.table()
        return dataframe({name: table[:, j] for j, name in enumerate(columns)})

    def _repr_html_(self) -> str:
        c = self.scenario.controller
        rms = float(np.sqrt(np.mean(self.tracking_error ** 2)))
        return html_table(f"SimulationResult: {self.scenario.name}", [
            ("order n", self.x.shape[1]), ("samples", len(self.t)),
            ("t_final [s]", float(self.t[-1])), ("b_hat", self.b_hat),
            ("law", c.law), ("compensation", c.compensation),
            ("rms |y - y_d|", rms)])

    def __repr__(self) -> str:
        n, count = self.x.shape[1], len(self.t)
        return (f"SimulationResult({self.scenario.name!r}: n = {n}, {count} samples, "
                f"t = 0..{self.t[-1]:g} s, b_hat = {self.b_hat:.6g}, law "
                f"{self.scenario.controller.law}, compensation "
                f"{self.scenario.controller.compensation})")

    def csv_bytes(self, every: int = 1) -> int:
        """About how many bytes :meth:`to_csv` writes (each value is at most 25 characters
        written exactly; this counts 19, measured 16-19 on the built-in scenarios)."""
        columns = len(csv_columns(self.x.shape[1], extra=extra_columns(self.scenario)))
        return int(-(-len(self.t) // every) * columns * 19)

    def to_csv(self, path, *, every: int = 1) -> None:
        """Write ``trajectory.csv`` (columns of :func:`csv_columns`) atomically.

        ``every = K`` keeps every K-th sample (t_0, t_K, ...): a smaller file of the same
        run (the metrics are computed from every sample regardless). Every value is
        written as the shortest text that reads back as the same double
        (:func:`csv_rows`), so a logged run can be replayed from the file bit for bit.
        """
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every = {every!r}: expected an integer >= 1")
        header = ",".join(csv_columns(self.x.shape[1], extra=extra_columns(self.scenario)))
        extra = _extra_values(self)
        with atomic_writer(path) as handle:
            handle.write(header + "\n")
            # in slices: the whole table at once is a copy of every logged value
            for start in range(0, len(self.t), CSV_ROWS * every):
                rows = slice(start, start + CSV_ROWS * every, every)
                x = self.x[rows]
                block = np.column_stack([
                    self.t[rows], x, x[:, 0], self.reference[rows, 0],
                    x[:, 0] - self.reference[rows, 0], self.e[rows], self.s[rows],
                    self.v[rows], self.u[rows], self.delta_u[rows], self.lambda_[rows],
                    *(column[rows] for column in extra)])
                handle.write(csv_rows(block))


def csv_rows(block: np.ndarray) -> str:
    r"""Rows of doubles as CSV text, each the shortest literal that reads back as the
    same double (Python's ``repr``: ``float(text)`` gives the very bits again).

    Examples
    --------
    >>> csv_rows(np.array([[0.1 + 0.2, -0.0, 1e-300], [2.0, np.nan, -np.inf]]))
    '0.30000000000000004,-0.0,1e-300\n2.0,nan,-inf\n'
    """
    return "".join(",".join(map(float.__repr__, row)) + "\n" for row in block.tolist())


def run_problem(problem: Problem) -> SimulationResult:
    """Run the closed loop of a resolved problem once, logging every sample.

    Raises
    ------
    SimulationError
        If the state leaves ``simulation.state_limit`` or becomes non-finite; the
        message gives the time, the state and likely causes.

    References
    ----------
    Eq. 1 (plant), Eq. 2 (surface), Eq. 11 (auxiliary system), Eq. 14 (control law).
    """
    instance("problem", problem, Problem,
             what="a resolved Problem (smcde.resolve; smcde.simulate takes a scenario)")
    check_memory(simulation_bytes(problem))  # before the trajectory is allocated
    check_runs_time(problem, 1, keys=())  # a very long run is stated or refused first
    shared, variants = loop_inputs(problem)
    count, n = shared.yd.shape[0], problem.order
    m = len(problem.scenario.sensor.measured)
    out_x, out_lam = np.empty((count, n)), np.empty((count, n))
    out_sig, acc, final = np.empty((7, count)), np.empty(len(ACCUMULATORS)), np.empty(n)
    rows = count if problem.scenario.sensor.present else 0  # else x itself is measured
    out_meas, out_xhat = np.empty((rows, m)), np.empty((rows, n))
    call = partial(run, shared, variants, 0, True, out_x, out_lam, out_sig, out_meas, out_xhat,
                   acc, final, np.empty(work_length(shared)))
    # a long run on a worker thread, so that Ctrl-C and SIGTERM are honoured at once
    status = call() if count * problem.substeps <= LONG_WORK else run_tasks([call], 1)[0]
    if status:
        raise SimulationError(diverged_message(problem, float(acc[-1]), final))
    return SimulationResult(
        scenario=problem.scenario, t=problem.t, x=_frozen(out_x), reference=problem.yd,
        e=_frozen(out_sig[0]), s=_frozen(out_sig[1]), v=_frozen(out_sig[2]),
        u=_frozen(out_sig[3]), delta_u=_frozen(out_sig[4]), lambda_=_frozen(out_lam),
        w=_frozen(out_sig[5]), xi=_frozen(out_sig[6]),
        measurement=_frozen(out_meas) if rows else None,
        x_hat=_frozen(out_xhat) if rows else None,
        disturbance=_frozen(problem.disturbance.copy()), b_hat=problem.controller.b_hat,
        problem=problem, accumulators=_frozen(acc))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


#: A product beyond this is taken to overflow float64 (1.8e308) within a few operations.
OVERFLOW = 1e300


def _overflowing(problem: Problem) -> list[str]:
    """The values that make the controller's arithmetic overflow, from the values alone:
    1 / b_hat (Eq. 14 divides by b_hat), a gain times the size of the signals (the error
    is at least of the size of x0 and y_d), m_i to the power n (A^n of Eq. 11), and an
    x0 beyond the state limit."""
    c, x0 = problem.scenario.controller, np.abs(np.asarray(problem.plant.x0, dtype=float))
    limit = problem.scenario.simulation.state_limit
    finite_yd = np.abs(problem.yd[np.isfinite(problem.yd)])
    size = max(1.0, min(float(x0.max(initial=0.0)), limit), float(finite_yd.max(initial=0.0)))
    out = []
    if x0.max(initial=0.0) > limit:
        out.append(f"plant.x0 = {_fmt(problem.plant.x0)} starts beyond simulation.state_limit "
                   f"= {limit:g}")
    b_hat = float(problem.controller.b_hat)
    with np.errstate(divide="ignore", over="ignore"):
        inverse = 1.0 / abs(np.float64(b_hat))
    if inverse > OVERFLOW:
        out.append(f"controller.b_hat = {b_hat:.3g} is so small that 1/b_hat = {inverse:.3g}: "
                   "u = (...)/b_hat of Eq. 14 overflows")
    given = problem.controller  # the gains as written, not those derived from them
    gains = {"controller.c": np.abs(c.c), "controller.eta": np.abs([c.eta]),
             **{f"controller.{k}": np.abs([v]) for k, v in given.gains.items()
                if not given.gain_sources.get(k, "").startswith("default")}}
    for key, values in gains.items():
        if values.size and values.max() * size > OVERFLOW:
            out.append(f"{key} = {_fmt(values)} times signals of size {size:.3g} overflows")
    with np.errstate(over="ignore"):
        power = float(np.max(np.abs(c.m), initial=0.0)) ** np.float64(problem.order)
    if power * size > OVERFLOW:
        out.append(f"controller.m = {_fmt(c.m)}: max |m_i|^n = {power:.3g} (the rows of A^n "
                   "of Eq. 11) overflows")
    return out


def diverged_message(problem: Problem, t: float, x) -> str:
    """Why a run may have diverged, from the problem's own numbers."""
    p, c = problem.plant, problem.scenario.controller
    b_hat, bound = problem.controller.b_hat, problem.disturbance_bound
    causes = []
    if np.sign(b_hat) != np.sign(p.b):
        causes.append(f"controller.b_hat = {b_hat:g} has the opposite sign of plant.b = {p.b:g}")
    if c.law_code == Law.SMC and c.eta < bound:
        causes.append(f"controller.eta = {c.eta:g} < D = {bound:g}")
    if p.u_min < 0 < p.u_max and p.authority <= bound:  # authority is about u = 0
        causes.append(f"|b| * min(u_max, -u_min) = {p.authority:.4g} <= D = {bound:g}: the "
                      "actuator cannot cancel the disturbance")
    stiff = problem.stiffness
    if stiff.step_product > EXPLICIT_LIMIT:
        causes.insert(0, f"the RK4 step h = {problem.sample_time / stiff.substeps:.3g} s is too "
                         f"long for the plant's fastest mode (rho = {stiff.spectral_radius:.4g} "
                         f"1/s, h rho = {stiff.step_product:.3g}; simulation.substeps = "
                         "\"auto\" chooses a stable step)")
    overflow = _overflowing(problem)
    causes[:0] = overflow
    if not all(np.isfinite(x)) and not overflow:
        causes.insert(0, "f(x, t) became undefined or overflowed (e.g. log or sqrt of a "
                         "negative number, or exp of a large one)")
    if not causes:
        causes.append("the saturated loop may be unstable for these gains and limits, or f grows "
                      "faster than the input can counter (check plant.f, controller.c, "
                      "controller.eta and the limits)")
    state = "non-finite" if not all(np.isfinite(x)) else \
        f"above simulation.state_limit = {problem.scenario.simulation.state_limit:g}"
    return (f"the run diverged at t = {t:.6g} s: state {_fmt(x)} is {state}. Likely cause: "
            + "; ".join(causes))
