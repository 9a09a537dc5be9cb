"""Compile the loops a first call needs, ahead of time: ``python -m smcde.warmup``.

Numba compiles each loop the first time a process needs it and keeps the machine code
in its cache (``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR``); a later
process loads it in a fraction of a second. The package build runs this module on the
built tree (``setup.py``'s ``build_py``: ``python -m smcde.warmup --stamp``), so the
caches go into the wheel and the first call after ``pip install`` loads instead of
compiling; ``--stamp`` records the versions they were compiled with
(:mod:`smcde.runtime.stamp`, checked when smcde is imported).

Run it yourself after installing a wheel built on another machine, or with a
``NUMBA_CACHE_DIR`` of your own: it compiles the same cases into the cache in use
(about 30 s on a 2-core machine). It lives at the top of the package because its
cases are first calls of the public API (``import smcde``).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

import smcde

from .runtime.stamp import ROOT, STAMP, versions

__all__ = ["warm", "main"]


def _cases():
    """(label, thunk) of the first calls compiled: a constant and a programmed f, with
    and without a sensor and its Kalman filter, a single run, a batch, the metrics and
    the feasibility report, and the stepping controller."""
    constant = smcde.load_scenario("paper-motor-feasible").with_values(
        {"controller.b_hat": 23.0, "controller.switching": "sat",
         "simulation.t_final": 0.2})
    program = smcde.load_scenario("liu-motor").with_values({"simulation.t_final": 0.2})
    sensed = program.with_values({"sensor.measured": "y", "sensor.noise_std": 1e-3})

    def single(sc):
        return lambda: smcde.compute_metrics(smcde.simulate(sc))

    def batch(sc):
        return lambda: smcde.simulate_batch(sc, {"plant.b": [sc.plant.b, 1.1 * sc.plant.b]})

    def stepping(sc):
        def go():
            ctrl = smcde.DiscreteController(smcde.resolve(sc))
            meas = np.zeros(len(sc.sensor.measured)) if sc.sensor.present else np.zeros(2)
            ctrl.step(0.0, meas)
        return go

    return [(f"{name} {kind}", make(sc)) for name, sc in
            (("constant f", constant), ("programmed f", program), ("sensor", sensed))
            for kind, make in (("run", single), ("batch", batch), ("step", stepping))]


def warm(stamp: Path | None = None, out=sys.stderr) -> dict:
    """Compile every case (each in this process), then write ``stamp`` if given."""
    done = {}
    for label, thunk in _cases():
        start = time.perf_counter()
        thunk()
        done[label] = round(time.perf_counter() - start, 2)
        print(f"smcde warm-up: {label}: {done[label]:.1f} s", file=out)
    record = {"versions": versions(), "seconds": done}
    if stamp is not None:
        stamp.write_text(json.dumps(record, indent=1) + "\n")
    return record


def main(argv: list[str] | None = None) -> int:
    """``python -m smcde.warmup [--stamp]``: compile the cases; ``--stamp``
    records the versions beside the package (what the build does)."""
    args = sys.argv[1:] if argv is None else argv
    warm(ROOT / STAMP if "--stamp" in args else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
