"""Compile the exported C controller and replay a short simulated run through it.

:func:`replay_check` is what ``smcde export c`` runs after writing the files: the two
files as written are compiled with a small driver (a C compiler on PATH: ``$CC``,
``cc``, ``gcc`` or ``clang``), the driver is fed the readings of the first samples of
the scenario's own run (``simulate`` of the same resolved problem, cut short), as
hexadecimal floating-point text both ways (exact), and the u it returns is compared
with the simulation's, bit for bit.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..engine.simulate import run_problem
from ..errors import SimulationError
from ..model.problem import Problem
from .c_code import HEADER_NAME, SOURCE_NAME

__all__ = ["ReplayCheck", "replay_check", "find_compiler", "FLAGS"]

#: The driver and the controller are compiled with these (no contraction into FMA).
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off")

_DRIVER = f"""\
#include <stdio.h>
#include "{HEADER_NAME}"

int main(void)
{{
    smcde_state s;
    double reading[SMCDE_MEASURED];
    long k;
    int i;
    smcde_init(&s);
    for (k = 0;; k++) {{
        for (i = 0; i < SMCDE_MEASURED; i++)
            if (scanf("%la", &reading[i]) != 1)
                return i == 0 ? 0 : 3;
        printf("%a\\n", smcde_step(&s, (double)k * SMCDE_SAMPLE_TIME, reading));
    }}
}}
"""


@dataclass(frozen=True)
class ReplayCheck:
    """What the replay of the exported C found.

    Attributes
    ----------
    compiler : str or None
        The compiler used (None: none found, nothing checked).
    samples, total : int
        Samples replayed (0 when not run) and samples of the scenario's run.
    mismatches : int
        Replayed samples whose u differs from the simulation's in any bit.
    max_difference : float
        max |u_C - u_simulate| over the replayed samples.
    message : str
        One sentence: what was done and found, or why nothing was checked.
    failed : bool
        The files failed the check: they did not compile, the program did not run
        through, or u differs (not: no compiler, or a run that diverged in simulate).
    """

    compiler: str | None
    samples: int
    total: int
    mismatches: int
    max_difference: float
    message: str
    failed: bool = False

    @property
    def ran(self) -> bool:
        """Whether the C was compiled and run."""
        return self.samples > 0

    @property
    def exact(self) -> bool:
        """Replayed, and u equal bit for bit at every replayed sample."""
        return self.ran and self.mismatches == 0


def find_compiler() -> str | None:
    """``$CC`` if set and found, else the first of cc, gcc, clang on PATH, else None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        found = shutil.which(name) if name else None
        if found:
            return found
    return None


def _short(problem: Problem, samples: int) -> Problem:
    """The same resolved problem over its first ``samples`` samples (every gain, b_hat
    and default as resolved for the whole run; the run is causal, so its samples are
    the first ones of the whole run)."""
    stages = 2 * problem.substeps * (samples - 1) + 1
    return dataclasses.replace(problem, t=problem.t[:samples], yd=problem.yd[:samples],
                               d_fine=problem.d_fine[:stages])


def _not_checked(compiler: str | None, total: int, why: str, failed: bool = True
                 ) -> ReplayCheck:
    return ReplayCheck(compiler, 0, total, 0, float("nan"), f"not checked: {why}", failed)


def replay_check(problem: Problem, folder: str | os.PathLike, *, samples: int = 2000,
                 compiler: str | None = None, timeout: float = 120.0) -> ReplayCheck:
    """Compile the C files in ``folder`` and replay the first ``samples`` of the run.

    Parameters
    ----------
    problem : Problem
        The resolved problem the files were exported from.
    folder : path
        Holds ``smcde_controller.h`` and ``smcde_controller.c`` (prefix ``smcde``).
    samples : int
        How many samples of the run to replay (at most the run's).
    compiler : str, optional
        The C compiler; default :func:`find_compiler`.
    timeout : float
        Seconds allowed for compiling and for running.

    Returns
    -------
    ReplayCheck
        Never raises for a missing compiler, a failed compilation or run: the
        message says what happened.
    """
    total = len(problem.t)
    compiler = compiler or find_compiler()
    if compiler is None:
        return _not_checked(None, total, "no C compiler (cc, gcc or clang on PATH, or $CC)",
                            failed=False)
    count = max(1, min(int(samples), total))
    try:
        run = run_problem(_short(problem, count))
    except SimulationError as exc:
        return _not_checked(compiler, total, f"the simulated run failed ({exc})",
                            failed=False)
    readings = run.measurement if run.measurement is not None else run.x
    folder = Path(folder)
    with tempfile.TemporaryDirectory(prefix="smcde-replay-") as tmp:
        driver, program = Path(tmp) / "replay.c", Path(tmp) / "replay"
        driver.write_text(_DRIVER, encoding="ascii")
        command = [compiler, *FLAGS, "-I", str(folder), "-o", str(program),
                   str(folder / SOURCE_NAME), str(driver), "-lm"]
        try:
            built = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return _not_checked(compiler, total, f"{compiler} could not be run ({exc})",
                                failed=False)
        if built.returncode:
            first = (built.stderr.strip().splitlines() or ["no message"])[0]
            return _not_checked(compiler, total, f"{Path(compiler).name} failed to compile "
                                                 f"the files ({first})")
        text = "".join(" ".join(float(v).hex() for v in row) + "\n" for row in readings)
        try:
            done = subprocess.run([str(program)], input=text, capture_output=True, text=True,
                                  timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return _not_checked(compiler, total, f"the compiled replay could not run ({exc})")
    lines = done.stdout.split()
    if done.returncode or len(lines) != count:
        return _not_checked(compiler, total, f"the compiled replay stopped after {len(lines)} "
                                             f"of {count} samples (exit {done.returncode})")
    u_c = np.array([float.fromhex(v) for v in lines])
    differ = u_c.view(np.uint64) != np.asarray(run.u, dtype=float).view(np.uint64)
    mismatches = int(np.sum(differ))
    largest = float(np.max(np.abs(u_c - run.u)))
    name = f"{Path(compiler).name} {' '.join(FLAGS)}"
    if mismatches == 0:
        message = (f"compiled with {name}; fed the first {count} of {total} samples of the "
                   f"simulated run, it returned the simulation's u bit for bit at all {count}")
    else:
        message = (f"compiled with {name}; fed the first {count} of {total} samples of the "
                   f"simulated run, its u differs from the simulation's at {mismatches} of "
                   f"{count} (max |difference| {largest:.3g})")
    return ReplayCheck(compiler, count, total, mismatches, largest, message, mismatches > 0)
