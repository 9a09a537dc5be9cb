"""Threads: OpenBLAS held to one thread around small solves, and the kernel's thread count.

:func:`one_blas_thread`: SciPy's ``expm`` of the 3 x 3 ZOH systems of Eq. 11 hands its
LU solve to OpenBLAS's worker thread, which then spins beside the compiled loop's
threads (measured: 44-52 ms of overhead per 50-row batch on a busy 2-core machine,
2.4 ms with one thread; the results are the same bits, tested).
:func:`kernel_threads`: the number of threads a batch's rows run on inside a block
(``--threads`` / ``workers=``; by default every core this process may use).
:func:`run_tasks`: long compiled calls run on worker threads while the calling thread
waits in steps of :data:`POLL` seconds, so Ctrl-C and SIGTERM (which Python delivers
to the main thread only between bytecodes, never inside a compiled call) are honoured
within :data:`POLL` seconds instead of when the call ends.
"""

from __future__ import annotations

import contextvars
import ctypes
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

__all__ = ["one_blas_thread", "kernel_threads", "current_kernel_threads", "available_cores",
           "run_tasks", "POLL", "LONG_WORK"]

#: Seconds between two looks of a waiting thread for a signal (see :func:`run_tasks`).
POLL = 0.1
#: Kernel steps (rows x samples x substeps) above which a compiled call is run by
#: :func:`run_tasks` (about 0.1 s of work; shorter calls run directly: a thread start
#: costs ~0.1 ms, a tenth of a paper-motor run).
LONG_WORK = 200_000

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


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where known)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


_KERNEL_THREADS: contextvars.ContextVar[int | None] = contextvars.ContextVar(
    "kernel_threads", default=None)


def current_kernel_threads() -> int:
    """Threads a batch's rows run on here: :func:`kernel_threads`' value, else every core."""
    chosen = _KERNEL_THREADS.get()
    return available_cores() if chosen is None else chosen


@contextmanager
def kernel_threads(workers: int | None) -> Iterator[None]:
    """Batches in this block run their rows on ``workers`` threads (None: unchanged), at
    least 1 and at most the cores available to this process."""
    if workers is None:
        yield
        return
    token = _KERNEL_THREADS.set(max(1, min(int(workers), available_cores())))
    try:
        yield
    finally:
        _KERNEL_THREADS.reset(token)


def run_tasks(tasks: Sequence[Callable[[], object]], threads: int) -> list:
    """Run ``tasks`` on up to ``threads`` daemon threads; their results, in order.

    The calling thread only waits, in steps of :data:`POLL` seconds, so a Ctrl-C or
    SIGTERM turned into ``KeyboardInterrupt`` reaches it within :data:`POLL` seconds
    even while the tasks run compiled code that releases the GIL. When it does, the
    tasks still running are abandoned (their threads are daemons: they never hold
    the process up, and their results are never used). The first task to raise
    stops the others from starting and its exception is raised here.

    Examples
    --------
    >>> run_tasks([lambda: 1, lambda: 2, lambda: 3], threads=2)
    [1, 2, 3]
    """
    results: list = [None] * len(tasks)
    errors: list[BaseException] = []
    lock, finished = threading.Lock(), threading.Event()
    state = {"next": 0, "left": len(tasks)}
    if not tasks:
        return results

    def worker() -> None:
        while True:
            with lock:
                index = state["next"]
                if index >= len(tasks) or errors:
                    return
                state["next"] += 1
            try:
                results[index] = tasks[index]()
            except BaseException as exc:  # handed to the waiting thread
                with lock:
                    errors.append(exc)
                finished.set()
                return
            with lock:
                state["left"] -= 1
                if state["left"] == 0:
                    finished.set()

    for _ in range(max(1, min(int(threads), len(tasks)))):
        threading.Thread(target=worker, daemon=True, name="smcde-kernel").start()
    while not finished.wait(POLL):
        pass
    if errors:
        raise errors[0]
    return results
