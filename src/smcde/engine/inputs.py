"""Inputs of the compiled loop, built once per scenario and reused.

Everything the kernel needs is turned into arrays here: the time-only signals
(y_d and its derivatives, d at the RK4 stage times) evaluated on the grid up
front, f compiled into a stack program, the auxiliary rows and its exact ZOH
step. Signals and programs are cached by the expressions and grid that define
them, so repeated runs of one scenario (a batch, a tuning loop, a benchmark)
pay for SymPy once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from ..model.auxiliary import lambda1_rows, zoh_discretization
from ..scenario.expressions import evaluate_on_grid, parse_expression, state_symbols
from .kernel import SWITCHING_CODES
from .program import Program, compile_program
from ..model.reference import Reference
from ..scenario.spec import Scenario

__all__ = ["LoopInputs", "loop_inputs", "grid_signals", "plant_program"]


@dataclass(frozen=True)
class LoopInputs:
    """The arrays and numbers of one closed-loop run (see :func:`smcde.kernel.run`)."""

    t: np.ndarray
    yd: np.ndarray
    d_fine: np.ndarray
    x0: np.ndarray
    b: float
    b_hat: float
    u_min: float
    u_max: float
    eta: float
    k: float
    c: np.ndarray
    rows: np.ndarray
    phi_m: np.ndarray
    gamma: np.ndarray
    kind: int
    phi_bl: float
    ts: float
    substeps: int
    limit: float
    program: Program
    p_true: np.ndarray
    p_hat: np.ndarray
    mu: float


@lru_cache(maxsize=16)
def grid_signals(y_d: str, disturbance: str, order: int, params: tuple[tuple[str, float], ...],
                 count: int, ts: float, substeps: int) -> tuple[np.ndarray, ...]:
    """t (N,), y_d^(0..n) (N, n+1) and d at RK4 stage times (2 S (N-1) + 1,)."""
    t = np.arange(count) * ts
    ref = Reference.from_expression(
        parse_expression(y_d, key="reference.y_d", allow_state=False).expr, order)
    names = [p for p, _ in params]
    d_expr = parse_expression(disturbance, key="plant.disturbance", parameters=names,
                              allow_state=False).expr
    d_expr = d_expr.subs({sp.Symbol(p, real=True): v for p, v in params})
    h = ts / substeps
    d_fine = evaluate_on_grid(d_expr, np.arange(2 * substeps * (count - 1) + 1) * (h / 2))
    arrays = (t, np.ascontiguousarray(ref.evaluate(t)), d_fine)
    for a in arrays:  # shared by every run that hits the cache: never to be written
        a.setflags(write=False)
    return arrays


@lru_cache(maxsize=32)
def plant_program(f: str, order: int, names: tuple[str, ...]) -> Program:
    """f(x, t; parameters) of ``plant.f`` as a stack program, parameters symbolic."""
    expr = parse_expression(f, key="plant.f", order=order, parameters=names).expr
    return compile_program(expr, state_symbols(order), names)


@lru_cache(maxsize=64)
def _zoh(m: tuple[float, ...], ts: float) -> tuple[np.ndarray, np.ndarray]:
    phi_m, gamma = zoh_discretization(m, ts)
    return np.ascontiguousarray(phi_m), gamma


def loop_inputs(scenario: Scenario, *, b_hat: float,
                params_hat: dict[str, float] | None = None) -> LoopInputs:
    """Arrays of one run of ``scenario`` with the controller's b_hat and f-hat parameters."""
    p, c, sim = scenario.plant, scenario.controller, scenario.simulation
    names = tuple(sorted(p.params))
    t, yd, d_fine = grid_signals(scenario.reference.y_d, p.disturbance, p.order,
                                 tuple((k, p.params[k]) for k in names), sim.n_samples,
                                 sim.sample_time, sim.substeps)
    phi_m, gamma = _zoh(tuple(c.m), float(sim.sample_time))
    hat = {**p.params, **(params_hat or {})}
    return LoopInputs(
        t=t, yd=yd, d_fine=d_fine, x0=np.array(p.x0, dtype=float), b=float(p.b),
        b_hat=float(b_hat), u_min=float(p.u_min), u_max=float(p.u_max), eta=float(c.eta),
        k=float(c.k), c=np.array(c.c, dtype=float), rows=lambda1_rows(c.m), phi_m=phi_m,
        gamma=gamma if c.auxiliary else np.zeros_like(gamma),
        kind=SWITCHING_CODES[c.switching], phi_bl=float(c.boundary_layer),
        ts=float(sim.sample_time), substeps=int(sim.substeps), limit=float(sim.state_limit),
        program=plant_program(p.f, p.order, names),
        p_true=np.array([p.params[k] for k in names], dtype=float),
        p_hat=np.array([hat[k] for k in names], dtype=float), mu=float(scenario.reference.mu))
