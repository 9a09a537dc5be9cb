"""Running tasks on a Dask distributed cluster.

:func:`map_on_dask` scatters one shared input to every worker once, submits one task
per chunk and hands the results back in order. The engine's batches use it
(``smcde.simulate_batch(..., scheduler=...)``, and ``montecarlo``/``tune`` with
``--scheduler ADDRESS`` or ``--workers N``): each chunk runs the same compiled kernel
as a local run, so the result is identical to the local one. Dask is optional:
``pip install "smcde[dask]"``.

Connecting to a scheduler address is bounded in time: the address is parsed first,
then one ``identity`` request must be answered within ``timeout`` seconds (the TCP
connection and Dask's handshake included: a port that accepts and never answers hung
the client for ever), and only then is the client made, with the same timeout.
A scheduler is trusted: it and its workers receive pickled data and functions, and a
hostile one can run code on this machine.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from ..errors import ScenarioError, SmcdeError
from .threads import available_cores

__all__ = ["CONNECT_TIMEOUT", "WORKERS_PER_CORE", "max_local_workers", "cluster_client",
           "map_on_dask"]

#: Seconds a scheduler has to answer (connection and handshake).
CONNECT_TIMEOUT = 5.0
#: In-process workers allowed per core (they are threads of this process: more only wait).
WORKERS_PER_CORE = 4


def max_local_workers() -> int:
    """The most in-process Dask workers this machine is given: :data:`WORKERS_PER_CORE`
    per core available to this process."""
    return WORKERS_PER_CORE * available_cores()


def _import_distributed():
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the installation
        raise SmcdeError("Dask is not installed: pip install \"smcde[dask]\"") from None
    return distributed


@contextlib.contextmanager
def cluster_client(scheduler: object | None = None, workers: int | None = None, *,
                   timeout: float | None = None) -> Iterator:
    """A Dask client for ``scheduler`` (address or Client) or a LocalCluster of ``workers``.

    The LocalCluster runs its workers as threads of this process, one thread each.
    Clients and clusters this function creates are closed on exit. ``timeout`` bounds
    the connection to an address (default :data:`CONNECT_TIMEOUT` seconds).

    Raises
    ------
    ScenarioError
        ``scheduler`` is not an address (e.g. no port), or ``workers`` is not a whole
        number from 1 to :func:`max_local_workers` (5000 threads hung the machine).
    SmcdeError
        No scheduler answered at the address within ``timeout`` seconds (refused,
        unknown host, or a server that accepts and never answers).
    """
    if workers is not None:
        bound = max_local_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or \
                not 1 <= workers <= bound:
            raise ScenarioError(f"workers (--workers) = {workers!r}: expected a whole number "
                                f"from 1 to {bound} ({WORKERS_PER_CORE} per core of the "
                                f"{available_cores()} this process may use: the workers "
                                "are threads of this process); use --scheduler for a "
                                "larger cluster")
    distributed = _import_distributed()
    if scheduler is not None and not isinstance(scheduler, str):
        yield scheduler
        return
    if scheduler is not None:
        client = _connect(distributed, scheduler,
                          CONNECT_TIMEOUT if timeout is None else float(timeout))
        try:
            yield client
        finally:
            client.close()
        return
    cluster = distributed.LocalCluster(n_workers=workers or 2, threads_per_worker=1,
                                       processes=False, dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _connect(distributed, address: str, timeout: float):
    """A client of the scheduler at ``address``, once it has answered within ``timeout``."""
    import dask

    try:
        distributed.comm.parse_address(address)
        distributed.comm.get_address_host_port(address)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"scheduler address {address!r} is not valid ({exc}); expected "
                            "e.g. tcp://host:8786") from None
    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # its own event loop, always
        probe = pool.submit(asyncio.run, asyncio.wait_for(_identity(distributed, address,
                                                                    timeout), timeout))
        try:
            probe.result(timeout + 2.0)
        except OSError as exc:  # TimeoutError, ConnectionRefusedError, socket.gaierror
            reason = str(exc) or type(exc).__name__
            raise SmcdeError(f"scheduler {address}: no Dask scheduler answered within "
                             f"{timeout:g} s ({reason}); check the address and that the "
                             "scheduler runs") from None
    with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
        try:
            return distributed.Client(address, timeout=timeout, set_as_default=False)
        except OSError as exc:
            raise SmcdeError(f"scheduler {address}: connecting failed ({exc})") from None


async def _identity(distributed, address: str, timeout: float) -> dict:
    """Connect, shake hands and ask the scheduler who it is."""
    comm = await asyncio.wait_for(distributed.comm.connect(address, timeout=timeout), timeout)
    try:
        await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def map_on_dask(fn: Callable[..., Any], shared: Any, tasks: Mapping[Any, tuple],
                scheduler: object, *, done: Callable[[Any, Any], None]) -> None:
    """``fn(shared, *tasks[key])`` for every key on a Dask cluster; ``done(key, result)``
    is called in the order of ``tasks`` as the results arrive.

    ``shared`` is scattered once to every worker (broadcast); ``fn`` must be a
    module-level function (it is pickled by reference).
    """
    with cluster_client(scheduler) as client:
        remote = client.scatter(shared, broadcast=True)
        futures = {key: client.submit(fn, remote, *args, pure=False)
                   for key, args in tasks.items()}
        for key in tasks:
            done(key, futures[key].result())
