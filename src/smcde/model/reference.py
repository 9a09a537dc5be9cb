"""The desired output y_d(t) and its derivatives (Assumption 2.1).

Every derivative up to order n is computed symbolically with SymPy when the
scenario is validated (never by finite differences) and evaluated on the sample
grid at once, by the stack program that runs f (:mod:`smcde.scenario.program`): the
same operations, the same exact constants and the same C library functions as the
generated C controller's ``smcde_reference``, so the two give the same doubles.

With ``reference.source = "command"`` y_d^(0..n) are the output of the controller's
reference filter (:mod:`smcde.control.reference_filter`) fed the command r(t) of
``reference.command`` at the sample times: the filter's own compiled arithmetic, run
once at resolution on the command samples, so the table is what the controller computes
inside the loop, bit for bit. Between samples (the analysis's finer grids) the table is
interpolated linearly; :attr:`Reference.commands` holds the command samples the loop is
fed and :attr:`Reference.faults` how many of them were faults (held).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import sympy as sp

from ..control.reference_filter import ReferenceFilter, reference_filter, run_filter
from ..errors import SmcdeError
from ..scenario.expressions import derivatives, evaluate_on_grid
from ..scenario.program import GRID_BLOCK, Program, compile_program, evaluate_times
from ..scenario.spec import Scenario

__all__ = ["Reference"]


@dataclass(frozen=True)
class Reference:
    """y_d and its derivatives y_d^(0) .. y_d^(n).

    Attributes
    ----------
    derivatives : tuple of sympy.Expr
        ``derivatives[i]`` is d^i y_d / dt^i, i = 0 .. n (empty with a command).
    command : sympy.Expr or None
        r(t), ``reference.command`` (``reference.source = "command"``), else None.
    filter : ReferenceFilter or None
        The reference filter (state offset 0) that turns r into y_d^(0..n).
    commands : ndarray, shape (N,), or None
        r(t_k) on the run's sample grid, as the controller is fed it.
    table : ndarray, shape (N, n + 1), or None
        The filter's output at t_k.
    faults : int
        Commands on the grid that were NaN, infinite or outside the range (held).
    """

    derivatives: tuple[sp.Expr, ...]
    command: sp.Expr | None = None
    filter: ReferenceFilter | None = field(default=None, repr=False)
    commands: np.ndarray | None = field(default=None, repr=False)
    table: np.ndarray | None = field(default=None, repr=False)
    faults: int = 0
    sample_time: float = 0.0

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Reference:
        """y_d of a validated scenario, with the derivatives computed at validation (or,
        with a command, the filter's output on the run's grid)."""
        if not scenario.reference.commanded:
            return cls(tuple(scenario.parsed["reference.derivatives"]))
        ref, sim = scenario.reference, scenario.simulation
        limit = float(sim.state_limit)
        filt = reference_filter(
            int(scenario.plant.order), float(ref.filter_bandwidth), float(sim.sample_time),
            rate_limit=ref.rate_limit, accel_limit=ref.accel_limit,
            low=-limit if ref.command_min is None else float(ref.command_min),
            high=limit if ref.command_max is None else float(ref.command_max))
        expr = scenario.parsed["reference.command"].expr
        commands = _on_grid(expr, np.arange(sim.n_samples) * float(sim.sample_time))
        with np.errstate(invalid="ignore"):
            table, faults = run_filter(filt, commands)
        commands.setflags(write=False)
        table.setflags(write=False)
        return cls((), command=expr, filter=filt, commands=commands, table=table,
                   faults=faults, sample_time=float(sim.sample_time))

    @classmethod
    def from_expression(cls, expr: sp.Expr, order: int) -> Reference:
        """y_d given as a SymPy expression of ``t``, differentiated ``order`` times.

        Raises
        ------
        ExpressionError
            If y_d is not ``order`` times differentiable (see
            :func:`smcde.scenario.expressions.derivatives`).
        """
        return cls(derivatives(expr, order, key="reference.y_d"))

    def with_commands(self, commands: np.ndarray) -> Reference:
        """This filtered reference fed other command samples (a log's, one per sample of
        the run's grid): the filter's output on them, its faults counted anew.

        Raises
        ------
        ValueError
            For a reference that is not a command's (``reference.source =
            "expression"``), or commands of another length than the grid's.
        """
        if self.filter is None or self.commands is None:
            raise ValueError("with_commands needs reference.source = \"command\"")
        commands = np.array(commands, dtype=float).reshape(-1)
        if commands.shape != self.commands.shape:
            raise ValueError(f"expected {self.commands.shape[0]} command samples (one per "
                             f"sample of the run), got {commands.shape[0]}")
        with np.errstate(invalid="ignore"):
            table, faults = run_filter(self.filter, commands)
        commands.setflags(write=False)
        table.setflags(write=False)
        return replace(self, commands=commands, table=table, faults=faults)

    @property
    def order(self) -> int:
        """The highest derivative kept, n."""
        if self.table is not None:
            return self.table.shape[1] - 1
        return len(self.derivatives) - 1

    @property
    def commanded(self) -> bool:
        """Whether y_d is the reference filter's output of a command."""
        return self.filter is not None

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """y_d^(i)(t) on a grid.

        Parameters
        ----------
        t : ndarray, shape (N,)

        Returns
        -------
        ndarray, shape (N, n + 1)
            Column i is the i-th derivative.
        """
        t = np.ascontiguousarray(t, dtype=float)
        if self.table is not None:  # the filter's output, linear between the samples
            grid = np.arange(self.table.shape[0]) * self.sample_time
            return np.column_stack([np.interp(t, grid, column) for column in self.table.T])
        columns = []
        for d in self.derivatives:
            program = _program(d)
            if program is None:  # a node the program lacks: NumPy (the C export refuses it)
                columns.append(evaluate_on_grid(d, t))
            else:
                columns.append(evaluate_times(program.code, program.consts, t, GRID_BLOCK))
        return np.column_stack(columns)


def _on_grid(expr: sp.Expr, t: np.ndarray) -> np.ndarray:
    """r(t) at the times t, by the stack program (NumPy when it lacks a node)."""
    program = _program(expr)
    if program is None:
        values = evaluate_on_grid(expr, t)
    else:
        values = evaluate_times(program.code, program.consts, t, GRID_BLOCK)
    return np.array(np.broadcast_to(np.asarray(values, dtype=float), t.shape), order="C")


@lru_cache(maxsize=256)
def _program(expr: sp.Expr) -> Program | None:
    """The stack program of a derivative of y_d (a function of t only), or None."""
    try:
        return compile_program(expr, ())
    except SmcdeError:
        return None
