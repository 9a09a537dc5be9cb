"""Worker processes: started by a fork server, results back, a dead worker named."""

from __future__ import annotations

import multiprocessing
import os
import sys
from pathlib import Path

import pytest

from smcde.errors import SmcdeError
from smcde.runtime.processes import process_pool


def _pid(_):
    return os.getpid()


def _die(_):
    os._exit(3)


def test_one_worker_is_no_pool():
    with process_pool(1) as pool:
        assert pool is None


def test_tasks_run_in_other_processes_started_by_the_fork_server():
    with process_pool(2) as pool:
        pids = set(pool.map(_pid, range(8)))
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
        if "forkserver" in multiprocessing.get_all_start_methods():
            assert pool._mp_context.get_start_method() == "forkserver"


def test_a_worker_that_dies_is_an_error_that_says_what_to_do():
    with pytest.raises(SmcdeError, match=r"a worker process ended before its task did .*"
                                         r"if __name__ == \"__main__\".*workers=1"):
        with process_pool(2) as pool:
            pool.submit(_die, 0).result()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_when_the_process_that_started_them_is_killed():
    import signal
    import subprocess
    import time

    from smcde.runtime.processes import WATCH

    code = ("import sys; sys.path[:0] = sys.argv[1:2]\n"
            "from smcde.runtime.processes import process_pool\n"
            "from tests.runtime.test_processes import _pid\n"
            "with process_pool(2) as pool:\n"
            "    print(*sorted(set(pool.map(_pid, range(8)))), flush=True)\n"
            "    import time; time.sleep(60)\n")
    root = str(Path(__file__).resolve().parents[2])
    child = subprocess.Popen([sys.executable, "-c", code, root], stdout=subprocess.PIPE,
                             text=True)
    workers = [int(p) for p in child.stdout.readline().split()]
    assert workers
    child.send_signal(signal.SIGKILL)  # no shutdown of the pool
    child.wait()
    deadline = time.monotonic() + 10 * WATCH + 5
    while time.monotonic() < deadline and any(_running(p) for p in workers):
        time.sleep(0.1)
    assert not any(_running(p) for p in workers)


def _running(pid):
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
