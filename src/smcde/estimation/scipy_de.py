"""SciPy's DE/rand/1/bin solver, stepped one generation at a time.

This is the only module of smcde that imports from the private module
``scipy.optimize._differentialevolution`` or touches private attributes of its
solver. Everything else goes through the five functions below.

Why the private class
---------------------
:func:`scipy.optimize.differential_evolution` is a thin wrapper: it builds a
``DifferentialEvolutionSolver`` and calls its ``solve()``, which runs all the
generations in one call. Stepping the solver with ``next`` instead lets a long
run save its state after every generation and resume exactly. The history of
best J per generation is still identical, bit for bit, to the one
``differential_evolution`` produces with the same settings (``strategy="rand1bin"``,
``updating="deferred"``, ``vectorized=True``, ``polish=False``, ``init`` an array,
``tol=0``, ``atol=-inf``, the same ``rng``). To resume exactly the state must
hold the population (in SciPy's unit cube), its energies, the bit-generator
state, and the permutation ``_random_population_index`` that SciPy shuffles in
place to draw r1, r2, r3 (saved only when the attribute exists).

Which SciPy versions
--------------------
``tests/estimation/test_scipy_de.py`` checks that the class and attributes
exist, that stepping reproduces ``differential_evolution`` bit for bit, and that
a saved and restored run ends as an uninterrupted one. It passed with SciPy
1.15.3, 1.16.3 and 1.17.1; ``pyproject.toml`` bounds SciPy to ``>=1.15,<1.18``
accordingly (1.15 is the first with the ``rng`` keyword). Before raising the
upper bound, run that test with the new SciPy.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # scipy.optimize is imported when a solver is made (0.2 s at start-up)
    from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

__all__ = ["SOLVER_ATTRIBUTES", "best", "get_state", "make_solver", "set_state", "step"]

#: Solver attributes this module reads or writes (``_random_population_index``
#: is private; the others are public but not documented as writable).
SOLVER_ATTRIBUTES = ("population", "population_energies", "random_number_generator",
                     "_random_population_index")


def make_solver(objective: Callable[[np.ndarray], np.ndarray],
                bounds: Sequence[tuple[float, float]], *, F: float, CR: float,
                generations: int, rng: np.random.Generator,
                init: np.ndarray) -> DifferentialEvolutionSolver:
    """A DE/rand/1/bin solver, not yet evaluated.

    Parameters
    ----------
    objective : callable
        ``objective(rows) -> values``: candidate rows, shape (S, k), to J, shape (S,).
    bounds : sequence of (float, float)
        Lower and upper bound of each of the k coordinates.
    F, CR : float
        Mutation factor (constant, no dither) and crossover rate.
    generations : int
        ``maxiter`` (the caller decides when to stop stepping).
    rng : Generator
        Used by the solver for every draw (and mutated by it).
    init : ndarray, shape (NP, k)
        Initial population; NP >= 5.

    Returns
    -------
    DifferentialEvolutionSolver
        The first :func:`step` evaluates ``init``, then runs generation 1.
    """
    def columns_objective(columns: np.ndarray) -> np.ndarray:
        return objective(np.atleast_2d(columns.T))  # SciPy passes shape (k, S)

    from scipy.optimize._differentialevolution import DifferentialEvolutionSolver

    return DifferentialEvolutionSolver(
        columns_objective, list(bounds), strategy="rand1bin", maxiter=generations,
        tol=0.0, atol=-np.inf, mutation=F, recombination=CR, rng=rng, polish=False,
        init=init, updating="deferred", vectorized=True)


def step(solver: DifferentialEvolutionSolver) -> None:
    """Run one generation (mutation, crossover, one-to-one greedy selection)."""
    next(solver)


def best(solver: DifferentialEvolutionSolver) -> tuple[np.ndarray, float]:
    """The best candidate and its J.

    Returns
    -------
    x : ndarray, shape (k,)
    fun : float
    """
    return np.atleast_1d(solver.x), float(solver.population_energies[0])


def get_state(solver: DifferentialEvolutionSolver) -> dict[str, np.ndarray]:
    """Everything :func:`set_state` needs to continue exactly, as copies.

    Returns
    -------
    dict of str to ndarray
        ``population`` (NP, k) in SciPy's unit cube, ``energies`` (NP,), ``rng``
        (0-d string: the bit-generator state as JSON) and, when SciPy has it,
        ``index`` (NP,), the permutation shuffled to pick r1, r2, r3.
    """
    state = {"population": np.array(solver.population),
             "energies": np.array(solver.population_energies),
             "rng": np.array(json.dumps(solver.random_number_generator.bit_generator.state))}
    if hasattr(solver, "_random_population_index"):
        state["index"] = np.array(solver._random_population_index)
    return state


def set_state(solver: DifferentialEvolutionSolver, state: dict[str, np.ndarray]) -> None:
    """Restore a state from :func:`get_state` into a solver from :func:`make_solver`.

    The solver must have the same NP and k; its generator (the ``rng`` given to
    :func:`make_solver`) is set to the saved state.

    Raises
    ------
    ValueError
        If the saved arrays do not fit this solver.
    """
    for key, current in (("population", solver.population),
                         ("energies", solver.population_energies)):
        if np.shape(state[key]) != current.shape:
            raise ValueError(f"saved DE {key} has shape {np.shape(state[key])}, "
                             f"this solver {current.shape}")
    solver.population[...] = state["population"]
    solver.population_energies[...] = state["energies"]
    solver.random_number_generator.bit_generator.state = json.loads(str(state["rng"]))
    if "index" in state and hasattr(solver, "_random_population_index"):
        solver._random_population_index[...] = state["index"]
