"""Threads: OpenBLAS held to one thread around small solves, and the kernel's thread count.

:func:`one_blas_thread`: SciPy's ``expm`` of the 3 x 3 ZOH systems of Eq. 11 hands its
LU solve to OpenBLAS's worker thread, which then spins beside the compiled loop's
threads (measured: 44-52 ms of overhead per 50-row batch on a busy 2-core machine,
2.4 ms with one thread; the results are the same bits, tested).
:func:`kernel_threads`: the number of threads Numba's parallel batch loop uses inside
a block (``--threads`` / ``workers=``), restored after.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["one_blas_thread", "kernel_threads"]

_BLAS: list | None = None


def _openblas_libraries() -> list:
    """Loaded OpenBLAS libraries with ``openblas_set_num_threads_local`` (Linux; else none)."""
    global _BLAS
    if _BLAS is None:
        found = []
        try:
            with open("/proc/self/maps") as maps:
                paths = {line.split()[-1] for line in maps if "openblas" in line.lower()}
        except OSError:
            paths = set()
        for path in sorted(p for p in paths if p.startswith("/")):
            try:
                lib = ctypes.CDLL(path)
                setter = lib.openblas_set_num_threads_local
            except (OSError, AttributeError):
                continue
            setter.argtypes, setter.restype = [ctypes.c_int], ctypes.c_int
            found.append(setter)
        _BLAS = found
    return _BLAS


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """OpenBLAS on one thread in this block (restored after), where it can be set."""
    setters = _openblas_libraries()
    previous = [set_threads(1) for set_threads in setters]
    try:
        yield
    finally:
        for set_threads, count in zip(setters, previous):
            if count >= 1:
                set_threads(count)


@contextmanager
def kernel_threads(workers: int | None) -> Iterator[None]:
    """Numba's parallel loops on ``workers`` threads in this block (None: unchanged),
    at least 1 and at most the threads Numba started with."""
    import numba

    previous = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(max(1, min(int(workers), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(previous)
