"""The resolved multi-input problem: every expression compiled, every table computed, once.

From a :class:`~smcde.scenario.channels.ChannelsScenario`: the stack programs of the
definitions, f_i, b_ij and b_hat_ij over the states x_1..x_N and the definitions
(:mod:`smcde.scenario.program`; a definition is a value after the states, computed once
per evaluation from the states and the definitions above it); y_d_i^(0..n_i) on the
sample grid and d_i on the RK4 stage grid, computed as the single-input problem
computes them (the same functions, the same grids, so a one-channel scenario gets the
same doubles); the Eq. 11 tables of every channel; and the RK4 steps per sample from the
stiffness of the plant under a held u.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from ..control.auxiliary import discretize
from ..control.channels import ChannelsConfig, ChannelsRow, state_offsets
from ..control.controller import LAMBDA_COMPENSATIONS
from ..control.fused import fuse_table
from ..errors import Finding, ScenarioError
from ..scenario.channels import ChannelsScenario
from ..scenario.compiled import numpy_function, on_uniform_grid
from ..scenario.expressions import T, evaluate_on_grid, state_symbols
from ..scenario.program import compile_program
from ..scenario.rules import MAX_STEPS
from ..scenario.substitution import substitute
from .reference import Reference
from .stiffness import POINTS, Stiffness, choose_substeps

__all__ = ["ChannelsProblem", "resolve_channels", "held_input_radius", "controller_row"]


@dataclass(frozen=True, repr=False)
class ChannelsProblem:
    """A multi-input scenario made ready to run.

    Attributes
    ----------
    scenario : ChannelsScenario
    parameters : tuple of str
        ``[plant.params]`` names, sorted: the order of ``p_true`` and ``p_hat``.
    p_true, p_hat : ndarray, shape (P,)
        The plant's values and the controller's (``[controller.params]``, else the plant's).
    t : ndarray, shape (N,)
    yd : ndarray, shape (m, N, n_max + 1)
        y_d_i^(0..n_i) at t_k (zero past n_i).
    d_fine : ndarray, shape (m, 2 S (N - 1) + 1)
        d_i at the RK4 stage times.
    config : ChannelsConfig
    row : ChannelsRow
    stiffness : Stiffness
    """

    scenario: ChannelsScenario
    parameters: tuple[str, ...]
    p_true: NDArray[np.float64] = field(repr=False)
    p_hat: NDArray[np.float64] = field(repr=False)
    t: NDArray[np.float64] = field(repr=False)
    yd: NDArray[np.float64] = field(repr=False)
    d_fine: NDArray[np.float64] = field(repr=False)
    config: ChannelsConfig = field(repr=False)
    row: ChannelsRow = field(repr=False)
    stiffness: Stiffness = field(repr=False)

    @property
    def outputs(self) -> int:
        """m."""
        return self.scenario.outputs

    @property
    def sample_time(self) -> float:
        """Ts, seconds."""
        return float(self.scenario.simulation.sample_time)

    @property
    def substeps(self) -> int:
        """RK4 steps per sample."""
        return self.stiffness.substeps

    @property
    def disturbance(self) -> NDArray[np.float64]:
        """d_i(t_k), shape (N, m)."""
        return np.ascontiguousarray(self.d_fine[:, :: 2 * self.substeps].T)

    def __repr__(self) -> str:
        sc = self.scenario
        return (f"ChannelsProblem({sc.name!r}: m = {sc.outputs}, orders {list(sc.order)}, "
                f"{len(self.t)} samples x {self.substeps} RK4 steps)")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def held_input_radius(scenario: ChannelsScenario, f: tuple[sp.Expr, ...],
                      b: tuple[tuple[sp.Expr, ...], ...], yd: np.ndarray, t: np.ndarray,
                      parameters: tuple[str, ...] = (),
                      parameter_values: tuple[float, ...] = ()
                      ) -> tuple[float, float]:
    """Largest |eigenvalue| of the Jacobian of x' = F(x, u) under a held u, and where.

    F stacks the chains x_q' = x_{q+1} and y_i^(n_i) = f_i + sum_j b_ij(x) u_j (d does
    not enter the Jacobian). Evaluated along the reference (x = y_d_i^(0..n_i - 1) of each
    channel, :data:`~smcde.model.stiffness.POINTS` points) and at x0, each with u at
    the lower limits, the upper limits and their midpoint (B(x) may depend on the
    state, so the Jacobian depends on u); the single-input rule otherwise
    (:func:`smcde.model.stiffness.spectral_radius`). x0 and the limits are the
    scenario's. ``f`` and ``b`` may keep the symbols of ``parameters``, given
    ``parameter_values``: the Jacobian is then compiled once for every set of values
    (a batch's variants, :mod:`smcde.engine.channels_batch`).
    """
    states = state_symbols(scenario.states)
    inputs = sp.symbols(f"u1:{scenario.outputs + 1}", real=True)
    offsets = scenario.offsets
    rows = _held_input_rows(tuple(f), tuple(tuple(r) for r in b), scenario.states)
    if all(g == 0 for row in rows for g in row):
        return 0.0, 0.0
    pick = np.unique(np.linspace(0, len(t) - 1, min(POINTS, len(t))).astype(int))
    points = [np.asarray(scenario.x0, dtype=float)[None, :]]
    along = np.concatenate([yd[i][pick, :n] for i, n in enumerate(scenario.order)], axis=1)
    points.append(along)
    x = np.vstack(points)
    times = np.concatenate([[0.0], t[pick]])
    symbols = tuple(sp.Symbol(name, real=True) for name in parameters)
    fn = numpy_function(tuple(g for row in rows for g in row), (*states, *inputs, *symbols, T))
    lo, hi = np.array(scenario.u_min), np.array(scenario.u_max)
    size = scenario.states
    best, where = 0.0, 0.0
    for u in (lo, hi, (lo + hi) / 2):
        with np.errstate(all="ignore"):
            values = [np.broadcast_to(np.asarray(g, dtype=float), times.shape)
                      for g in fn(*x.T, *u, *parameter_values, times)]
        jac = np.zeros((len(times), size, size))
        for i, n in enumerate(scenario.order):
            o = offsets[i]
            for q in range(n - 1):
                jac[:, o + q, o + q + 1] = 1.0
            for s in range(size):
                jac[:, o + n - 1, s] = values[i * size + s]
        finite = np.all(np.isfinite(jac.reshape(len(times), -1)), axis=1)
        if not finite.any():
            continue
        radius = np.max(np.abs(np.linalg.eigvals(jac[finite])), axis=1)
        k = int(np.argmax(radius))
        if radius[k] > best:
            best, where = float(radius[k]), float(times[finite][k])
    return best, where


@lru_cache(maxsize=64)
def _held_input_rows(f: tuple[sp.Expr, ...], b: tuple[tuple[sp.Expr, ...], ...], states: int
                     ) -> tuple[tuple[sp.Expr, ...], ...]:
    """d(f_i + sum_j b_ij u_j)/dx_s, row i per channel (kept: a batch's variants share
    them when the parameters stay symbols)."""
    m = len(f)
    symbols = state_symbols(states)
    inputs = sp.symbols(f"u1:{m + 1}", real=True)
    rows = []
    for i in range(m):
        top = f[i] + sum(b[i][j] * inputs[j] for j in range(m))
        rows.append(tuple(sp.diff(top, s) for s in symbols))
    return tuple(rows)


def _programs(exprs: list[sp.Expr], states, parameters) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """The programs of ``exprs`` in one code table: rows starts[q]:starts[q+1] each, the
    constant indices shifted into one shared ``consts``."""
    codes, consts, starts = [], [], [0]
    for expr in exprs:
        program = compile_program(expr, states, parameters)
        code = program.code.copy()
        is_const = code[:, 0] == 0  # CONST: its argument indexes consts
        code[is_const, 1] += sum(len(c) for c in consts)
        codes.append(code)
        consts.append(program.consts)
        starts.append(starts[-1] + len(code))
    return (np.ascontiguousarray(np.concatenate(codes).astype(np.int64).reshape(-1, 2)),
            np.ascontiguousarray(np.concatenate(consts), dtype=np.float64),
            np.array(starts, dtype=np.int64))


def resolve_channels(scenario: ChannelsScenario) -> ChannelsProblem:
    """The :class:`ChannelsProblem` of a validated multi-input scenario.

    Raises
    ------
    ScenarioError
        A d_i not finite over the run, or more integration steps than
        :data:`~smcde.scenario.rules.MAX_STEPS`; ``simulation.substeps`` too small for
        the plant's stiffness (:func:`~smcde.model.stiffness.choose_substeps`).

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> problem = resolve_channels(channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 2], "b": [["1", "0"], ["0", "2"]],
    ...               "u_max": [1.0, 1.0]}, "reference": {"y_d": ["0", "sin(t)"]},
    ...     "controller": {"eta": [0.5, 0.5]}, "simulation": {"t_final": 1.0}}))
    >>> problem.yd.shape, problem.substeps
    ((2, 1001, 3), 1)
    """
    sc, parsed = scenario, scenario.parsed
    m, order = sc.outputs, sc.order
    parameters = tuple(sorted(sc.params))
    p_true = np.array([sc.params[k] for k in parameters], dtype=float)
    hat = {**sc.params, **sc.controller_params}
    p_hat = np.array([hat[k] for k in parameters], dtype=float)
    states = state_symbols(sc.states)
    sim = sc.simulation
    count, ts = sim.n_samples, float(sim.sample_time)
    t = np.arange(count) * ts
    n_max = max(order)
    yd = np.zeros((m, count, n_max + 1))
    for i, n in enumerate(order):
        reference = Reference(tuple(parsed["derivatives"][i]))
        yd[i, :, :n + 1] = on_uniform_grid(("y_d", reference.derivatives), count, ts,
                                           reference.evaluate)
    b_true = tuple(tuple(substitute(e, sc.params) for e in row) for row in parsed["b"])
    f_true = tuple(substitute(e, sc.params) for e in parsed["f"])
    radius, at_time = held_input_radius(sc, f_true, b_true, yd, t)
    stiffness = choose_substeps(sim.substeps, ts, radius, at_time,
                                allow_unstable=sim.allow_unstable_step)
    substeps = stiffness.substeps
    if (count - 1) * substeps > MAX_STEPS:
        raise ScenarioError(f"simulation.t_final = {sim.t_final:g}: {count - 1} samples x "
                            f"{substeps} RK4 steps exceed {MAX_STEPS:.0e} integration steps")
    h = ts / substeps
    stages = 2 * substeps * (count - 1) + 1
    d_fine = np.empty((m, stages))
    for i in range(m):
        d = substitute(parsed["disturbance"][i], sc.params)
        d_fine[i] = on_uniform_grid(("d", d), stages, h / 2,
                                    lambda grid, d=d: evaluate_on_grid(d, grid))
        bad = np.flatnonzero(~np.isfinite(d_fine[i]))
        if bad.size:
            raise ScenarioError(Finding(f"plant.disturbance[{i}]", (
                f"= {sc.disturbance[i]!r} is not finite at t = {bad[0] * h / 2:g} s: d_i(t) "
                "must be defined over the whole run")))
    # the definitions are values after the states (x_{N+1}.., each program of a definition
    # over the states and the definitions above it): computed once per evaluation
    defined = parsed["definitions"]
    extended = (*states, *(sp.Symbol(name, real=True) for name, _ in defined))
    exprs = [*(e for _, e in defined), *parsed["f_defined"],
             *(e for row in parsed["b_defined"] for e in row),
             *(e for row in parsed["b_hat_defined"] for e in row)]
    code, consts, starts = _programs(exprs, extended, parameters)
    offsets, z_offsets = state_offsets(order)
    fused, fused_starts = fuse_table(code, starts)
    config = ChannelsConfig(switching=int(sc.switching_code), comp=int(sc.compensation_code),
                            ts=ts, code=code, consts=consts, starts=starts,
                            definitions=len(defined),
                            order=np.array(order, dtype=np.int64),
                            offsets=np.array(offsets, dtype=np.int64),
                            z_offsets=np.array(z_offsets, dtype=np.int64),
                            fused=fused, fused_starts=fused_starts,
                            law=int(sc.law_code))
    row = controller_row(sc, p_hat)
    return ChannelsProblem(scenario=sc, parameters=parameters, p_true=_readonly(p_true),
                           p_hat=_readonly(p_hat), t=_readonly(t), yd=_readonly(yd),
                           d_fine=_readonly(d_fine), config=config, row=row,
                           stiffness=stiffness)


def controller_row(scenario: ChannelsScenario, p_hat: np.ndarray,
                   tables: dict | None = None) -> ChannelsRow:
    """The controller's numbers of a validated multi-input scenario, one row per channel
    (:class:`~smcde.control.channels.ChannelsRow`): the gains, the limits, the
    controller's parameter values ``p_hat`` (in the sorted order of ``[plant.params]``)
    and each channel's Eq. 11 tables (the first rows of A_i^j and the exact zero-order
    hold of the poles m_i, :func:`~smcde.control.auxiliary.discretize`).

    References
    ----------
    Eqs. 11 and 14 (Section 3.3), per channel.
    """
    sc = scenario
    m, order, ts = sc.outputs, sc.order, float(sc.simulation.sample_time)
    n_max = max(order)
    c = np.zeros((m, n_max))
    rows = np.zeros((m, n_max + 1, n_max))
    phi_m = np.zeros((m, n_max, n_max))
    gamma = np.zeros((m, n_max))
    active = sc.compensation_code in LAMBDA_COMPENSATIONS  # Eq. 11 runs (else Gamma = 0)
    for i, n in enumerate(order):
        c[i, :n] = sc.c[i]
        key = (np.array(sc.m[i], dtype=float).tobytes(), ts, active)  # exact, -0.0 apart
        if tables is not None and key in tables:
            r, p, g = tables[key]
        else:
            r, p, g = discretize(np.array([sc.m[i]]), ts, active=active)
            if tables is not None:
                tables[key] = (r, p, g)
        rows[i, :n + 1, :n], phi_m[i, :n, :n], gamma[i, :n] = r[0], p[0], g[0]
    return ChannelsRow(c=c, rows=rows, phi_m=phi_m, gamma=gamma,
                       eta=np.array(sc.eta, dtype=float), k=np.array(sc.k, dtype=float),
                       phi=np.array(sc.boundary_layer, dtype=float),
                       u_min=np.array(sc.u_min, dtype=float),
                       u_max=np.array(sc.u_max, dtype=float), p_hat=p_hat,
                       **{name: _gains(getattr(sc, key), m) for name, key in _ROW_GAINS})


#: the ChannelsRow gains and the scenario fields that hold them
_ROW_GAINS = (("k1", "k1"), ("k2", "k2"), ("k_aw", "antiwindup_gain"),
              ("deadzone", "deadzone"), ("aux_gain", "aux_gain"),
              ("aux_threshold", "aux_threshold"))


def _gains(values: tuple[float, ...], m: int) -> np.ndarray:
    """One gain per channel, zeros where the law or compensation does not use it."""
    return np.array(values, dtype=float) if values else np.zeros(m)
