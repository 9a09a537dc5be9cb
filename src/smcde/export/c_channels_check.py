"""Compile the exported multi-input C controller and replay a short simulated run.

:func:`channels_replay_check` is what ``smcde export c`` runs after writing the files of
a multi-input scenario, as :func:`smcde.export.c_check.replay_check` does for one input:
the two files as written are compiled with a small driver, fed the states x_1..x_N of the
first samples of the scenario's own run (the same resolved problem, cut short) as
hexadecimal floating-point text (exact both ways), and the m inputs u_1..u_m it returns
at every sample are compared with the simulation's, bit for bit.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..engine.channels_simulate import run_channels_problem
from ..errors import SimulationError
from ..model.channels import ChannelsProblem
from .c_check import FLAGS, ReplayCheck, find_compiler
from .c_code import HEADER_NAME, SOURCE_NAME

__all__ = ["channels_replay_check"]

_DRIVER = f"""\
#include <stdio.h>
#include "{HEADER_NAME}"

int main(void)
{{
    smcde_state s;
    double reading[SMCDE_MEASURED], u[SMCDE_INPUTS];
    long k;
    int i;
    smcde_init(&s);
    for (k = 0;; k++) {{
        for (i = 0; i < SMCDE_MEASURED; i++)
            if (scanf("%la", &reading[i]) != 1)
                return i == 0 ? 0 : 3;
        smcde_step(&s, (double)k * SMCDE_SAMPLE_TIME, reading, u);
        for (i = 0; i < SMCDE_INPUTS; i++)
            printf(i + 1 < SMCDE_INPUTS ? "%a " : "%a\\n", u[i]);
    }}
}}
"""


def _short(problem: ChannelsProblem, samples: int) -> ChannelsProblem:
    """The same resolved problem over its first ``samples`` samples (causal: its samples
    are the whole run's first ones)."""
    stages = 2 * problem.substeps * (samples - 1) + 1
    return dataclasses.replace(problem, t=problem.t[:samples], yd=problem.yd[:, :samples],
                               d_fine=problem.d_fine[:, :stages])


def _not_checked(compiler: str | None, total: int, why: str, failed: bool = True
                 ) -> ReplayCheck:
    return ReplayCheck(compiler, 0, total, 0, float("nan"), f"not checked: {why}", failed)


def channels_replay_check(problem: ChannelsProblem, folder: str | os.PathLike, *,
                          samples: int = 2000, compiler: str | None = None,
                          timeout: float = 120.0) -> ReplayCheck:
    """Compile the multi-input C files in ``folder`` and replay the first ``samples``.

    Parameters
    ----------
    problem : ChannelsProblem
        The resolved problem the files were exported from.
    folder : path
        Holds ``smcde_controller.h`` and ``smcde_controller.c`` (prefix ``smcde``).
    samples : int
        How many samples of the run to replay (at most the run's).
    compiler : str, optional
        The C compiler; default :func:`~smcde.export.c_check.find_compiler`.
    timeout : float
        Seconds allowed for compiling and for running.

    Returns
    -------
    ReplayCheck
        ``mismatches`` counts the samples where any u_j differs in any bit;
        ``max_difference`` is max |u_C - u_simulate| over every input and sample. Never
        raises for a missing compiler, a failed compilation or run.
    """
    total = len(problem.t)
    compiler = compiler or find_compiler()
    if compiler is None:
        return _not_checked(None, total, "no C compiler (cc, gcc or clang on PATH, or $CC)",
                            failed=False)
    count = max(1, min(int(samples), total))
    try:
        run = run_channels_problem(_short(problem, count))
    except SimulationError as exc:
        return _not_checked(compiler, total, f"the simulated run failed ({exc})",
                            failed=False)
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
        text = "".join(" ".join(float(v).hex() for v in row) + "\n" for row in run.x)
        try:
            done = subprocess.run([str(program)], input=text, capture_output=True, text=True,
                                  timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return _not_checked(compiler, total, f"the compiled replay could not run ({exc})")
    lines = done.stdout.splitlines()
    m = run.u.shape[1]
    if done.returncode or len(lines) != count or any(len(ln.split()) != m for ln in lines):
        return _not_checked(compiler, total, f"the compiled replay stopped after {len(lines)} "
                                             f"of {count} samples (exit {done.returncode})")
    u_c = np.array([[float.fromhex(v) for v in ln.split()] for ln in lines])
    differ = (u_c.view(np.uint64) != np.asarray(run.u, dtype=float).view(np.uint64)).any(axis=1)
    mismatches = int(np.sum(differ))
    largest = float(np.max(np.abs(u_c - run.u)))
    name = f"{Path(compiler).name} {' '.join(FLAGS)}"
    what = (f"compiled with {name}; fed the first {count} of {total} samples of the "
            "simulated run (x_1..x_N)")
    if mismatches == 0:
        message = (f"{what}, it returned the simulation's u_1..u_{m} bit for bit at all "
                   f"{count}")
    else:
        message = (f"{what}, its u differs from the simulation's at {mismatches} of {count} "
                   f"(max |difference| {largest:.3g})")
    return ReplayCheck(compiler, count, total, mismatches, largest, message, mismatches > 0)
