"""Worker processes for work that holds the GIL (Matplotlib's drawing, pymoo's PSO).

:func:`process_pool` gives a :class:`concurrent.futures.ProcessPoolExecutor` whose
workers are started by a fork server (or spawned where there is none: Windows), never
forked from the calling process: a fork copies that process's
threads' locks (Numba's, OpenBLAS's, the kernel's worker threads) in whatever state
they are. The fork server imports :data:`PRELOAD` once, so a worker starts without
importing smcde, NumPy, SciPy, pymoo and Matplotlib again (about 2 s of CPU each).

A worker whose pool's process is gone (killed, so it never shut the pool down) ends
within :data:`WATCH` seconds: left alone it would wait for tasks for ever, and the fork
server with it (POSIX; Windows keeps Python's own behaviour).

A task and its arguments are pickled: it must be a module-level function, and a
monkeypatch of the calling process does not reach it (pass the values, not names).
As for every process pool, a script's main module is imported again in each worker:
a script that calls smcde with workers must do so under ``if __name__ == "__main__":``
(a worker that fails to start is an :class:`~smcde.errors.SmcdeError` saying so).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from ..errors import SmcdeError
from .threads import available_cores

__all__ = ["process_pool", "PRELOAD", "WATCH"]

#: Modules the fork server imports before it starts the workers.
PRELOAD = ("smcde.estimation.comparison", "smcde.reports.drawing",
           "pymoo.algorithms.soo.nonconvex.pso", "matplotlib.figure",
           "matplotlib.backends.backend_agg")

#: Seconds between two looks of a worker for the process that started its pool.
WATCH = 0.5


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: no signal, only the check (POSIX)
    except ProcessLookupError:
        return False
    except PermissionError:  # a process of another user has the number: taken as alive
        return True
    return True


def _watch(pid: int) -> None:
    """Worker initializer: a daemon thread ends this worker once process ``pid`` is gone."""
    def watch() -> None:
        while _alive(pid):
            time.sleep(WATCH)
        os._exit(1)

    if os.name == "posix":
        threading.Thread(target=watch, daemon=True, name="smcde-watch-parent").start()


@contextlib.contextmanager
def process_pool(workers: int | None = None) -> Iterator[Executor | None]:
    """A pool of ``workers`` processes (default: every core this process may use), or
    None for one worker (run the tasks here: a pool of one is only slower).

    On leaving the block, tasks not started are cancelled (after an error or Ctrl-C,
    nothing more runs) and the workers end.

    Raises
    ------
    SmcdeError
        A worker ended before its task did (:class:`BrokenProcessPool` in the block):
        killed, out of memory, or a script without the ``__main__`` guard.

    Examples
    --------
    >>> with process_pool(1) as pool:
    ...     pool is None
    True
    """
    count = available_cores() if workers is None else int(workers)
    if count <= 1:
        yield None
        return
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
    else:  # pragma: no cover - Windows
        context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=count, mp_context=context, initializer=_watch,
                               initargs=(os.getpid(),))
    try:
        yield pool
    except BrokenProcessPool as exc:
        raise SmcdeError(f"a worker process ended before its task did ({exc}); in a script, "
                         "call smcde under if __name__ == \"__main__\": (each worker imports "
                         "the script again), or pass workers=1") from exc
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
