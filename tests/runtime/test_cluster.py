"""Batches on a Dask cluster (an in-process LocalCluster) equal the local run; connecting
to a scheduler that is not there, or never answers, fails within seconds."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

import smcde
from smcde.engine.variants import BATCH_METRICS
from smcde.errors import SmcdeError

from ..conftest import short


def test_dask_local_cluster_equals_the_local_run():
    pytest.importorskip("distributed")
    from smcde.runtime.cluster import cluster_client

    sc = short("liu-motor", 0.5)
    variants = {"plant.b": np.linspace(100.0, 160.0, 2500),
                "controller.eta": np.linspace(10.5, 15.0, 2500)}
    local = smcde.simulate_batch(sc, variants)
    with cluster_client(workers=2) as client:
        remote = smcde.simulate_batch(sc, variants, scheduler=client, chunk_size=1000)
    for key in BATCH_METRICS:
        np.testing.assert_array_equal(local.metrics[key], remote.metrics[key])


# Connections are bounded in time (issue 13 point 6): a bad address, a closed port and a
# server that accepts and never answers each end in one error within seconds.

@pytest.fixture
def silent_port():
    """A local port that accepts connections and never sends a byte (stalled handshake)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join()
    for conn in accepted:
        conn.close()
    server.close()


@pytest.fixture
def closed_port():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


def _connect(address, timeout=0.5):
    from smcde.runtime.cluster import cluster_client

    start = time.perf_counter()
    with pytest.raises(SmcdeError) as info:
        with cluster_client(address, timeout=timeout):
            pass
    return str(info.value), time.perf_counter() - start


def test_address_without_a_port_is_refused_at_once():
    pytest.importorskip("distributed")
    message, elapsed = _connect("notanaddress")
    assert "scheduler address 'notanaddress' is not valid" in message and elapsed < 2
    assert "expected e.g. tcp://host:8786" in message


def test_closed_port_fails_within_the_timeout(closed_port):
    pytest.importorskip("distributed")
    message, elapsed = _connect(f"tcp://127.0.0.1:{closed_port}")
    assert f"scheduler tcp://127.0.0.1:{closed_port}: no Dask scheduler answered within 0.5 s" \
        in message and elapsed < 5, (message, elapsed)


def test_stalled_handshake_fails_within_the_timeout(silent_port):
    pytest.importorskip("distributed")
    message, elapsed = _connect(f"tcp://127.0.0.1:{silent_port}")
    assert "no Dask scheduler answered within 0.5 s" in message and elapsed < 5, (message, elapsed)


def test_cli_stalled_scheduler_is_one_line(silent_port, capsys, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from smcde.cli import main
    from smcde.runtime import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 0.5)
    argv = ["montecarlo", "paper-motor", "--samples", "3", "--vary", "b=uniform(15,30)",
            "--scheduler", f"tcp://127.0.0.1:{silent_port}", "--out", str(tmp_path / "o")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Dask scheduler answered within 0.5 s" in err, err


def test_cli_address_without_a_port_exits_2(capsys, tmp_path):
    pytest.importorskip("distributed")
    from smcde.cli import main

    argv = ["tune", "paper-motor", "--scheduler", "notanaddress", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scheduler address 'notanaddress' is not valid" in err, err


@pytest.mark.parametrize("workers", [5000, 0, -1, 2.5, True])
def test_a_local_cluster_is_bounded_by_the_machine(workers):
    """``--workers 5000`` hung the machine starting 5000 threads (issue 20, point 4)."""
    from smcde.errors import ScenarioError
    from smcde.runtime.cluster import cluster_client, max_local_workers

    assert max_local_workers() >= 4
    with pytest.raises(ScenarioError, match=rf"workers \(--workers\) = {workers!r}: expected a "
                                            rf"whole number from 1 to {max_local_workers()}"):
        with cluster_client(workers=workers):
            pass


def test_the_cli_refuses_too_many_workers_before_touching_the_folder(tmp_path, capsys):
    from smcde.cli import main

    out = tmp_path / "mc"
    assert main(["montecarlo", "paper-motor", "--samples", "10", "--vary", "b=uniform(15,30)",
                 "--workers", "5000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "argument --workers: expected an integer from 1 to" in err and "'5000'" in err, err
    assert not out.exists()
