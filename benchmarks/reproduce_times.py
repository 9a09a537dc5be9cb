"""``smcde reproduce`` timed as a user runs it: ``python benchmarks/reproduce_times.py``.

In fresh processes with the Numba cache warm, the library call the command makes:
once in one process (``workers=1``, the baseline measured in the same script) and once
with every core (the command's default). ``benchmarks/run.py`` reports both.
"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPRODUCE = """
import sys
from smcde.reports.reproduce import reproduce
reproduce(sys.argv[1], workers=int(sys.argv[2]) if sys.argv[2] != "all" else None)
"""


def _reap_descendants() -> bool:
    """Make this process the reaper of its orphaned descendants (Linux): the fork server of
    a process pool outlives its parent, and only a waited process's CPU is counted."""
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0  # SUBREAPER
    except (OSError, AttributeError):
        return False


def reproduce_times() -> dict[str, dict[str, float | None]]:
    """``smcde reproduce`` (the library call the command makes) in fresh processes, cache
    warm: in one process (``workers=1``, the baseline) and with every core; wall seconds
    and the CPU of the process and every process it started."""
    counted = _reap_descendants()
    out = {}
    for label, workers in (("one_process", "1"), ("all_cores", "all")):
        folder = Path(tempfile.mkdtemp(prefix="smcde-bench-reproduce-")) / "out"
        before, start = os.times(), time.perf_counter()
        subprocess.run([sys.executable, "-c", REPRODUCE, str(folder), workers], check=True,
                       capture_output=True)
        wall = time.perf_counter() - start
        while counted:  # the orphaned fork server, once it has seen its parent go
            try:
                os.wait()
            except ChildProcessError:
                break
        after = os.times()
        cpu = (after.children_user - before.children_user) + \
            (after.children_system - before.children_system)
        out[label] = {"wall_s": wall, "cpu_s": cpu if counted else None,
                      "load_average": _load()}
    return out




def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


if __name__ == "__main__":
    print(json.dumps(reproduce_times(), indent=2))
