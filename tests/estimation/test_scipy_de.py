"""SciPy's private DE solver, as smcde.estimation.scipy_de uses it.

These tests justify the SciPy upper bound in pyproject.toml: before raising it,
run them with the new SciPy. A failure here means SciPy changed something that
smcde relies on to step DE generation by generation and to resume a checkpoint.
"""

from __future__ import annotations

import importlib
import inspect
import io

import numpy as np
import pytest
import scipy
from scipy.optimize import differential_evolution

from smcde.estimation import scipy_de

NP, G, K = 8, 12, 3
BOUNDS = [(-2.0, 2.0), (-1.0, 3.0), (0.5, 4.0)]
SEED = 20170501
CHANGED = f"SciPy {scipy.__version__} changed its private DE solver: "


def rows_objective(rows: np.ndarray) -> np.ndarray:
    """A vectorised Rosenbrock-like J over candidate rows, shape (S, 3)."""
    x, y, z = rows.T
    return (1 - x) ** 2 + 100 * (y - x**2) ** 2 + (z - 1.5) ** 2


def init_population() -> np.ndarray:
    lower, upper = np.array(BOUNDS).T
    return lower + np.random.default_rng(7).random((NP, K)) * (upper - lower)


def new_solver(seed: int = SEED):
    rng = np.random.default_rng(seed)
    return scipy_de.make_solver(rows_objective, BOUNDS, F=0.6, CR=0.8, generations=G, rng=rng,
                                init=init_population()), rng


def test_private_class_and_attributes_exist():
    try:
        module = importlib.import_module("scipy.optimize._differentialevolution")
    except ImportError as error:
        pytest.fail(CHANGED + f"the module scipy.optimize._differentialevolution is gone ({error})")
    cls = getattr(module, "DifferentialEvolutionSolver", None)
    assert cls is not None, CHANGED + "the class DifferentialEvolutionSolver is gone"
    assert hasattr(cls, "__next__"), CHANGED + "the solver can no longer be stepped with next()"
    keywords = {"strategy", "maxiter", "tol", "atol", "mutation", "recombination", "rng",
                "polish", "init", "updating", "vectorized"}
    missing = keywords - set(inspect.signature(cls).parameters)
    assert not missing, CHANGED + f"the constructor lost the keywords {sorted(missing)}"

    solver, rng = new_solver()
    absent = [a for a in scipy_de.SOLVER_ATTRIBUTES if not hasattr(solver, a)]
    assert not absent, CHANGED + f"the solver has no attribute {absent}"
    assert solver.random_number_generator is rng, \
        CHANGED + "random_number_generator is no longer the Generator passed as rng"
    assert solver.population.shape == (NP, K) and solver.population_energies.shape == (NP,), \
        CHANGED + "population / population_energies no longer have shape (NP, k) / (NP,)"
    assert np.all((solver.population >= 0) & (solver.population <= 1)), \
        CHANGED + "population is no longer kept in the unit cube"
    index = solver._random_population_index
    scipy_de.step(solver)
    assert solver._random_population_index is index, \
        CHANGED + "_random_population_index is no longer one array shuffled in place"
    assert sorted(index.tolist()) == list(range(NP)), \
        CHANGED + "_random_population_index is no longer a permutation of the population"


def test_stepping_equals_differential_evolution_bit_for_bit():
    solver, rng = new_solver()
    stepped = []
    for _ in range(G):
        scipy_de.step(solver)
        stepped.append(scipy_de.best(solver)[1])
    x, fun = scipy_de.best(solver)

    reference_rng = np.random.default_rng(SEED)
    per_generation = []
    res = differential_evolution(
        lambda columns: rows_objective(np.atleast_2d(columns.T)), BOUNDS, strategy="rand1bin",
        maxiter=G, tol=0.0, atol=-np.inf, mutation=0.6, recombination=0.8, rng=reference_rng,
        polish=False, init=init_population(), updating="deferred", vectorized=True,
        callback=lambda intermediate_result: per_generation.append(intermediate_result.fun))

    message = CHANGED + "stepping the solver no longer reproduces differential_evolution"
    assert res.nit == G, message
    np.testing.assert_array_equal(stepped, per_generation, err_msg=message)
    np.testing.assert_array_equal(solver.population_energies, res.population_energies,
                                  err_msg=message)
    np.testing.assert_array_equal(x, res.x, err_msg=message)
    assert fun == res.fun, message
    assert rng.bit_generator.state == reference_rng.bit_generator.state, message


def test_saved_state_resumes_exactly():
    full, full_rng = new_solver()
    for _ in range(G):
        scipy_de.step(full)

    first, _ = new_solver()
    for _ in range(5):
        scipy_de.step(first)
    buffer = io.BytesIO()  # through .npz, as a checkpoint stores it
    np.savez(buffer, **scipy_de.get_state(first))
    buffer.seek(0)
    saved = dict(np.load(buffer))

    resumed, resumed_rng = new_solver(seed=1)  # state comes from the checkpoint
    scipy_de.set_state(resumed, saved)
    for _ in range(G - 5):
        scipy_de.step(resumed)

    message = CHANGED + "a restored solver no longer continues as an uninterrupted one"
    np.testing.assert_array_equal(resumed.population, full.population, err_msg=message)
    np.testing.assert_array_equal(resumed.population_energies, full.population_energies,
                                  err_msg=message)
    np.testing.assert_array_equal(scipy_de.best(resumed)[0], scipy_de.best(full)[0],
                                  err_msg=message)
    assert resumed_rng.bit_generator.state == full_rng.bit_generator.state, message


def test_set_state_refuses_a_state_of_another_size():
    solver, _ = new_solver()
    scipy_de.step(solver)
    state = scipy_de.get_state(solver)
    state["population"] = state["population"][:-1]
    with pytest.raises(ValueError, match="population"):
        scipy_de.set_state(new_solver()[0], state)
