"""The sampled-data closed loop of Theorem 3.1, and its result.

Every ``sample_time`` Ts the controller reads the state x(t_k), computes
e, s and v = M / b_hat (Eq. 14), and the actuator applies u = sat(v). Both u and
delta_u = u - v are held until the next sample (zero-order hold). Between
samples the plant (Eq. 1) is integrated with ``substeps`` classical RK4 steps,
with d(t) evaluated at the RK4 stage times (it varies continuously inside a
sample), and the linear auxiliary system (Eq. 11) is stepped exactly with its
zero-order-hold discretisation. Logged row k holds the state at t_k = k Ts and
the control computed from it, k = 0 .. t_final / Ts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .auxiliary import zoh_discretization
from .controller import Controller
from .errors import SimulationError
from .estimate import EstimationResult, estimate
from .files import atomic_writer
from .plant import Plant
from .reference import Reference
from .scenario import Scenario

__all__ = ["SimulationResult", "simulate", "csv_columns"]


def csv_columns(order: int) -> list[str]:
    """The ``trajectory.csv`` column names for a plant of order n (a promised interface)."""
    return (["t"] + [f"x_{i}" for i in range(1, order + 1)]
            + ["y", "y_d", "tracking_error", "e", "s", "v", "u", "delta_u"]
            + [f"lambda_{i}" for i in range(1, order + 1)])


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run; time is the leading axis of every array.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario that was run.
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
        Auxiliary state (Eq. 11) at t_k.
    disturbance : ndarray, shape (N,)
        d(t_k).
    b_hat : float
        The estimate of b the controller used.
    estimation : EstimationResult or None
        The estimation run first when ``controller.b_hat = "estimate"``.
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
    disturbance: NDArray[np.float64]
    b_hat: float
    estimation: EstimationResult | None = None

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
        return np.column_stack([self.t, self.x, self.y, self.y_d, self.tracking_error, self.e,
                                self.s, self.v, self.u, self.delta_u, self.lambda_])

    def to_csv(self, path) -> None:
        """Write ``trajectory.csv`` (columns of :func:`csv_columns`) atomically."""
        header = ",".join(csv_columns(self.x.shape[1]))
        with atomic_writer(path) as handle:
            np.savetxt(handle, self.table(), delimiter=",", header=header, comments="",
                       fmt="%.12g")


def simulate(scenario: Scenario, *, estimation: EstimationResult | None = None
             ) -> SimulationResult:
    """Run the closed loop of a scenario.

    With ``controller.b_hat = "estimate"`` the parameters of
    ``[estimation.parameters]`` are first estimated (:func:`smcde.estimate`) and the
    controller uses the estimates: b_hat for b, and the estimated parameters of f
    in f_hat.

    Parameters
    ----------
    scenario : Scenario
        From :func:`smcde.load_scenario`.
    estimation : EstimationResult, optional
        Use this estimate instead of running one (b_hat = "estimate" only).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        If the state leaves ``simulation.state_limit`` or becomes non-finite, or f
        cannot be evaluated; the message gives the time, the state and likely causes.

    References
    ----------
    Eq. 1 (plant), Eq. 2 (surface), Eq. 11 (auxiliary system), Eq. 14 (control law).

    Examples
    --------
    >>> from smcde import load_scenario
    >>> sc = load_scenario("paper-motor-feasible").with_values({"simulation.t_final": 1.0})
    >>> result = simulate(sc)
    >>> result.x.shape
    (1001, 2)
    """
    plant = Plant.from_scenario(scenario)
    if scenario.controller.b_hat == "estimate":
        estimation = estimation or estimate(scenario)
        values = dict(estimation.x)
        b_hat = values.pop("b", None)
        if b_hat is None:
            raise SimulationError("controller.b_hat = 'estimate' but the estimation has no b")
        controller = Controller.from_scenario(scenario, b_hat=b_hat, params=values)
    else:
        estimation = None
        controller = Controller.from_scenario(scenario)
    sim = scenario.simulation
    n, ts, steps = plant.order, sim.sample_time, sim.substeps
    count = sim.n_samples
    t = np.arange(count) * ts
    reference = Reference.from_scenario(scenario).evaluate(t)
    h = ts / steps
    d_fine = plant.disturbance_on_grid(np.arange(2 * steps * (count - 1) + 1) * (h / 2))
    phi, gamma = zoh_discretization(controller.m, ts)

    law = controller.law()
    f = plant.f_function()
    b, u_min, u_max, b_hat = plant.b, plant.u_min, plant.u_max, controller.b_hat
    phi_rows = phi.tolist()
    gamma_l = gamma.tolist() if controller.auxiliary else [0.0] * n
    yd_rows, d_list, limit = reference.tolist(), d_fine.tolist(), sim.state_limit
    x = plant.x0.tolist()
    lam = [0.0] * n
    xs, lams, logs = [], [], []
    half, sixth = h / 2, h / 6
    k = 0
    try:
        for k in range(count):
            tk = k * ts
            e, s, v = law(tk, x, yd_rows[k], lam)
            u = u_max if v > u_max else (u_min if v < u_min else v)
            du = u - v
            xs.append(x)
            lams.append(lam)
            logs.append((e, s, v, u, du))
            if k == count - 1:
                break
            bu = b * u
            for j in range(steps):
                i0 = 2 * (k * steps + j)
                d0, d1, d2 = d_list[i0], d_list[i0 + 1], d_list[i0 + 2]
                tj = (k * steps + j) * h
                k1 = x[1:] + [f(*x, tj) + bu + d0]
                xa = [xi + half * ki for xi, ki in zip(x, k1)]
                k2 = xa[1:] + [f(*xa, tj + half) + bu + d1]
                xb = [xi + half * ki for xi, ki in zip(x, k2)]
                k3 = xb[1:] + [f(*xb, tj + half) + bu + d1]
                xc = [xi + h * ki for xi, ki in zip(x, k3)]
                k4 = xc[1:] + [f(*xc, tj + h) + bu + d2]
                x = [xi + sixth * (p + 2.0 * q + 2.0 * r + w)
                     for xi, p, q, r, w in zip(x, k1, k2, k3, k4)]
            drive = b_hat * du
            lam = [sum(a * lj for a, lj in zip(row, lam)) + g * drive
                   for row, g in zip(phi_rows, gamma_l)]
            if not all(abs(xi) <= limit for xi in x):
                raise SimulationError(_diverged_message(scenario, b_hat, (k + 1) * ts, x))
    except (ValueError, OverflowError, ZeroDivisionError) as exc:
        raise SimulationError(
            f"f(x, t) or the control law cannot be evaluated at t = {k * ts:.6g} s, "
            f"x = {_fmt(x)}: {exc}") from None

    logged = np.array(logs, dtype=float)
    return SimulationResult(
        scenario=scenario,
        t=_frozen(t),
        x=_frozen(np.array(xs, dtype=float).reshape(count, n)),
        reference=_frozen(reference),
        e=_frozen(logged[:, 0]),
        s=_frozen(logged[:, 1]),
        v=_frozen(logged[:, 2]),
        u=_frozen(logged[:, 3]),
        delta_u=_frozen(logged[:, 4]),
        lambda_=_frozen(np.array(lams, dtype=float).reshape(count, n)),
        disturbance=_frozen(d_fine[:: 2 * steps].copy()),
        b_hat=b_hat,
        estimation=estimation,
    )


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _fmt(x: list[float]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def _diverged_message(scenario: Scenario, b_hat: float, t: float, x: list[float]) -> str:
    """Why a run may have diverged, from the scenario's own numbers."""
    p, c = scenario.plant, scenario.controller
    causes = []
    if np.sign(b_hat) != np.sign(p.b):
        causes.append(f"controller.b_hat = {b_hat:g} has the opposite sign of plant.b = {p.b:g}")
    bound = p.disturbance_bound
    if bound is not None and c.eta < bound:
        causes.append(f"controller.eta = {c.eta:g} < plant.disturbance_bound = {bound:g}")
    authority = abs(p.b) * min(p.u_max, -p.u_min)
    if bound is not None and authority <= bound:
        causes.append(f"|b| * min(u_max, -u_min) = {authority:.4g} <= D = {bound:g}: the "
                      "actuator cannot cancel the disturbance")
    if not causes:
        causes.append("the saturated loop may be unstable for these gains and limits, or f grows "
                      "faster than the input can counter (check plant.f, controller.c, "
                      "controller.eta and the limits)")
    state = "non-finite" if not all(np.isfinite(x)) else \
        f"above simulation.state_limit = {scenario.simulation.state_limit:g}"
    return (f"the run diverged at t = {t:.6g} s: state {_fmt(x)} is {state}. Likely cause: "
            + "; ".join(causes))
