"""Worker processes: started by a fork server, results back, a dead worker named."""

from __future__ import annotations

import multiprocessing
import os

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
