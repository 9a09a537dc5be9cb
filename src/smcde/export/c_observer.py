"""The observers of :mod:`smcde.control.observers` in C99, the same operations in order.

:func:`observer_source` prints the static functions the step calls to turn the
measurement into x_hat (``{p}_observe``): each observer's module prints its own text
(its declaration's ``c_text``, :mod:`smcde.control.observers.registry`), given here its
numbers as exact literals and, for an observer that uses f-hat's gradient, that
gradient printed in the order of its stack program
(:class:`smcde.export.c_printer.StackOrderPrinter`). The observer's
states live in the caller's struct (``u_prev``, ``count``, ``obs[]``), laid out as in
the controller state of the compiled sample, so no memory is allocated.
"""

from __future__ import annotations

import sympy as sp

from ..control.observers.declaration import CContext
from ..control.observers.registry import declaration
from ..model.controller_inputs import nominal_row
from ..model.problem import Problem
from ..scenario.codes import Observer
from ..scenario.expressions import T, state_gradient, state_symbols
from .c_printer import StackOrderPrinter, check_printable, parameter_names
from .c_template import c_array

__all__ = ["observer_source", "observer_struct_fields", "observer_length"]


def observer_length(kind: Observer, n: int, m: int, order: int = 1) -> int:
    """Entries of the struct's ``obs`` array (0 without an observer; ``order`` the Kalman
    filter's disturbance order r)."""
    return declaration(kind).state_size(n, m, order)


def observer_struct_fields(kind: Observer, n: int, m: int, P: str, order: int = 1) -> str:
    """The struct members of an observer (empty without one)."""
    if kind == Observer.NONE:
        return ""
    size = observer_length(kind, n, m, order)
    return (f"    double u_prev;  /* u of the last step, held by the observer's prediction */\n"
            f"    double count;   /* samples the observer has seen */\n"
            f"    double obs[{size}];  /* the observer's states ({kind.key}) */\n"
            f"    double x_hat[{P}_ORDER];  /* the state the law used at the last step */\n")


def _gradients(problem: Problem, p: str, helpers: set[str]) -> str:
    n, plant = problem.order, problem.plant
    states = state_symbols(n)
    params = {name: sp.Symbol(name, real=True) for name in plant.parameters}
    names = {s: f"x[{i}]" for i, s in enumerate(states)} | {T: "t"}
    names |= {params[name]: c for name, c in zip(plant.parameters,
                                                    parameter_names(plant.parameters, p))}
    lines = []
    for j, symbol in enumerate(states):
        expr = state_gradient(plant.f, symbol)
        check_printable(expr, "plant.f", set(names), f"its derivative by x{j + 1}")
        printer = StackOrderPrinter(names, p)
        lines.append(f"    jac_row[{j}] = {printer.doprint(expr)};")
        helpers |= printer.used_helpers
    return (f"static void {p}_gradient(const double x[], double t, double jac_row[])\n{{\n"
            "    (void)x;\n    (void)t;\n" + "\n".join(lines) + "\n}\n")


def observer_source(problem: Problem, p: str) -> tuple[str, set[str]]:
    """The C of the scenario's observer (constants, helpers and ``{p}_observe``), and the
    printer helpers (``sign``, ``min``, ``max``) its gradient needs."""
    kind = problem.observer.code
    helpers: set[str] = set()
    if kind == Observer.NONE:
        return "", helpers

    P = p.upper()
    n, row = problem.order, nominal_row(problem)
    measured = [i - 1 for i in problem.scenario.sensor.measured]
    m = len(measured)
    out = [f"static const int {p}_measured[{P}_MEASURED] = "
           "{" + ", ".join(str(i) for i in measured) + "}; /* 0-based measured states */"]
    context = CContext(p=p, n=n, m=m, order=problem.observer.disturbance_order,
                       substeps=problem.substeps, row=row, array=c_array,
                       gradient=lambda: _gradients(problem, p, helpers))
    out.extend(declaration(kind).c_text(context))
    return "\n".join(out) + "\n", helpers
