"""Running batch chunks on a Dask distributed cluster.

``simulate_batch(..., scheduler=...)`` (and ``montecarlo``/``tune`` with
``--scheduler ADDRESS`` or ``--workers N``) ships the variants in chunks of at
least 1000 rows; the shared inputs (signals, compiled f, nominal values) are
scattered once to every worker. Each chunk runs the same compiled kernel as a
local run, and the chunks are gathered in order, so the result is identical to
the local one. Dask is optional: ``pip install "smcde[dask]"``.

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
from collections.abc import Callable, Iterator

import numpy as np

from ..errors import ScenarioError, SmcdeError
from .checkpoint import Checkpoint
from .variants import PreparedBatch, chunk_name, load_chunk, rows_of, run_chunk

__all__ = ["CONNECT_TIMEOUT", "cluster_client", "run_on_dask"]

#: Seconds a scheduler has to answer (connection and handshake).
CONNECT_TIMEOUT = 5.0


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
        ``scheduler`` is not an address (e.g. no port).
    SmcdeError
        No scheduler answered at the address within ``timeout`` seconds (refused,
        unknown host, or a server that accepts and never answers).
    """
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


def _run_on_worker(shared, variants, bound):
    import numba

    numba.set_num_threads(1)  # one Dask thread, one kernel thread
    return run_chunk(shared, variants, bound)


def run_on_dask(prep: PreparedBatch, scheduler: object, *, chunk_size: int = 1000,
                progress: Callable[[int, int], None] | None = None,
                checkpoint: Checkpoint | None = None) -> dict[str, np.ndarray]:
    """Run a prepared batch on a Dask cluster in chunks; metrics in row order.

    With a checkpoint, chunks already saved are not shipped again and each
    gathered chunk is saved.
    """
    starts = list(range(0, prep.size, chunk_size))
    parts = {s: load_chunk(checkpoint, s, min(chunk_size, prep.size - s)) for s in starts}
    with cluster_client(scheduler) as client:
        shared = client.scatter(prep.shared, broadcast=True)
        futures = {}
        for start in starts:
            if parts[start] is None:
                rows = rows_of(prep.variants, start, start + chunk_size)
                futures[start] = client.submit(_run_on_worker, shared, rows,
                                               prep.disturbance_bound, pure=False)
        for i, start in enumerate(starts):
            if parts[start] is None:
                parts[start] = futures[start].result()
                if checkpoint:
                    checkpoint.save(chunk_name(start), parts[start])
            if progress is not None:
                progress(min((i + 1) * chunk_size, prep.size), prep.size)
    ordered = [parts[s] for s in starts]
    return {k: np.concatenate([p[k] for p in ordered]) for k in ordered[0]}
