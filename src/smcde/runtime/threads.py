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
:func:`interrupt_handlers`: Ctrl-C and SIGTERM as ``KeyboardInterrupt``, held back
while Numba compiles a kernel on the main thread (an exception raised inside the
compiler's callbacks is swallowed there and the compile then fails with a raw
``RuntimeError: no compiled object yet``): the interrupt is raised as soon as the
compile ends; a second signal during the compile ends the process at once with the
same one line (``interrupted``, exit status 130).
"""

from __future__ import annotations

import contextvars
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

__all__ = ["one_blas_thread", "kernel_threads", "current_kernel_threads", "available_cores",
           "run_tasks", "interrupt_handlers", "restore_handlers", "compiling", "POLL",
           "LONG_WORK", "INTERRUPTED"]

#: Exit status of a command ended by Ctrl-C or SIGTERM (128 + SIGINT).
INTERRUPTED = 130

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


#: Depth of the Numba compiles running on the main thread, and the signals held back.
_COMPILE = {"depth": 0, "pending": []}
_WATCHING: list = []


def compiling() -> bool:
    """Whether the main thread is inside a Numba compile (or waiting for its lock)."""
    return _COMPILE["depth"] > 0


def _watch_compiles() -> None:
    """Count the main thread's Numba compiles (its ``numba:compiler_lock`` events: the
    compile, the cache's load and save all happen under that lock); once."""
    if _WATCHING:
        return
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba is a dependency
        _WATCHING.append(None)
        return

    class Watch(event.Listener):
        def on_start(self, evt) -> None:
            if threading.current_thread() is threading.main_thread():
                _COMPILE["depth"] += 1

        def on_end(self, evt) -> None:
            if threading.current_thread() is not threading.main_thread():
                return
            _COMPILE["depth"] -= 1
            if _COMPILE["depth"] == 0 and _COMPILE["pending"]:
                _COMPILE["pending"].clear()
                raise KeyboardInterrupt  # the compile is complete: the kernel is usable

    watch = Watch()
    event.register("numba:compiler_lock", watch)
    _WATCHING.append(watch)


def _interrupt(signum: int, frame: object) -> None:
    """SIGINT/SIGTERM: KeyboardInterrupt now, or when the compile running ends."""
    if not compiling():
        raise KeyboardInterrupt
    if _COMPILE["pending"]:  # asked twice: stop now, with the usual line
        try:
            print("interrupted", file=sys.stderr, flush=True)
        finally:
            os._exit(INTERRUPTED)
    _COMPILE["pending"].append(signum)


def interrupt_handlers() -> dict[int, object]:
    """Make Ctrl-C and SIGTERM raise ``KeyboardInterrupt`` (held back during a Numba
    compile, see the module docstring); the previous handlers, for
    :func:`restore_handlers` (none if not on the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    _watch_compiles()
    _COMPILE["pending"].clear()
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.signal(signum, _interrupt)
    return previous


def restore_handlers(previous: dict[int, object]) -> None:
    """Put back the handlers :func:`interrupt_handlers` replaced."""
    for signum, handler in previous.items():
        signal.signal(signum, handler)
    _COMPILE["pending"].clear()
