"""Thread policy: OpenBLAS held to one thread around the ZOH solves, the kernel's threads."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from smcde.control.auxiliary import zoh_discretization
from smcde.runtime import threads
from smcde.runtime.threads import (
    available_cores,
    current_kernel_threads,
    kernel_threads,
    one_blas_thread,
)


def _openblas_thread_counts() -> list[int]:
    """The thread count of every OpenBLAS this process loaded (Linux), read with the
    library's own getter (independent of the setter one_blas_thread uses)."""
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower()
                            and line.split()[-1].startswith("/")})
    except OSError:
        return []
    counts = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        # SciPy's and NumPy's wheels prefix OpenBLAS's symbols (scipy_openblas...64_)
        for name in ("openblas_get_num_threads", "scipy_openblas_get_num_threads64_",
                     "scipy_openblas_get_num_threads"):
            getter = getattr(lib, name, None)
            if getter is not None:
                getter.restype = ctypes.c_int
                counts.append(getter())
                break
    return counts


def test_one_blas_thread_sets_one_thread_and_restores_the_count():
    zoh_discretization([5.0, 5.0], 1e-3)  # SciPy and NumPy load their BLAS
    before = _openblas_thread_counts()
    if not before:
        pytest.skip("no OpenBLAS with openblas_get_num_threads in this process: "
                    "one_blas_thread has nothing to set here")
    with one_blas_thread():
        assert _openblas_thread_counts() == [1] * len(before)
    assert _openblas_thread_counts() == before


def test_one_blas_thread_gives_the_same_exponentials():
    rng = np.random.default_rng(7)
    for n in (2, 3, 5):
        m = rng.uniform(0.01, 200.0, (30, n))
        with one_blas_thread():
            single = zoh_discretization(m, 1e-3)
        for a, b in zip(single, zoh_discretization(m, 1e-3)):
            np.testing.assert_array_equal(a, b)


def test_without_openblas_the_block_does_nothing(monkeypatch):
    monkeypatch.setattr(threads, "_BLAS", [])
    with one_blas_thread():
        pass


def test_kernel_threads_sets_and_restores_the_batch_thread_count():
    start = current_kernel_threads()
    assert start == available_cores()  # by default every core this process may use
    with kernel_threads(1):
        assert current_kernel_threads() == 1
        with kernel_threads(None):  # None: unchanged
            assert current_kernel_threads() == 1
    assert current_kernel_threads() == start
    with kernel_threads(10_000):  # at most the cores available
        assert current_kernel_threads() == available_cores()


def test_a_batch_on_several_threads_is_the_batch_on_one(monkeypatch):
    import smcde
    from smcde.engine import kernel

    monkeypatch.setattr(kernel, "ROWS_PER_TASK", 3)  # many tasks, interleaved threads
    sc = smcde.load_scenario("liu-motor").with_values({"simulation.t_final": 0.3})
    b = np.linspace(100.0, 160.0, 20)
    with kernel_threads(1):
        one = smcde.simulate_batch(sc, {"plant.b": b})
    with kernel_threads(4):
        four = smcde.simulate_batch(sc, {"plant.b": b})
    for key, value in one.metrics.items():
        np.testing.assert_array_equal(four.metrics[key], value, err_msg=key)


def test_a_small_batch_is_shared_by_the_threads_too():
    from smcde.engine.kernel import ROWS_PER_TASK, rows_per_task

    # a population of 50 on 2 threads: 8 tasks of at most 7 rows, not one task of 50
    assert rows_per_task(50, 2) == 7
    assert -(-50 // rows_per_task(50, 2)) >= 2 * 2
    assert rows_per_task(1, 8) == 1
    assert rows_per_task(10**6, 2) == ROWS_PER_TASK  # large batches: the cap
    for count in range(1, 300, 7):
        for workers in (2, 3, 8):
            step = rows_per_task(count, workers)
            assert 1 <= step <= ROWS_PER_TASK
            assert -(-count // step) >= min(count, workers)  # every thread has a task
