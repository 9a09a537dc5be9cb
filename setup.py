"""The build's one addition to pyproject.toml: compile the first call's loops ahead of time.

After the sources are copied into the build tree, ``python -m smcde.warmup
--stamp`` runs on that tree, so Numba's caches (``__pycache__/*.nbi``, ``*.nbc``) are
part of the wheel and the first call after installation loads them instead of
compiling (about 5 s on a 2-core machine). Best effort: without the dependencies in the
build environment, on a failure or after 15 minutes the build goes on without them,
and the first call compiles as before. ``SMCDE_BUILD_KERNELS=0`` leaves it out.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithKernels(build_py):
    """build_py, then the ahead-of-time compilation of :mod:`smcde.warmup`."""

    def run(self):
        super().run()
        if os.environ.get("SMCDE_BUILD_KERNELS", "1") == "0" or self.dry_run or \
                getattr(self, "editable_mode", False):
            return  # (an editable installation runs the source tree: nothing is built)
        root = Path(self.build_lib).resolve()
        package = root / "smcde"
        for pattern in ("*.nbi", "*.nbc", "_kernels.json"):  # never a stale entry
            for stale in package.rglob(pattern):
                stale.unlink()
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        # the built tree first, then everything this build process sees: pip's isolated
        # build environment reaches its packages through PYTHONPATH
        env["PYTHONPATH"] = os.pathsep.join([str(root), *sys.path])
        env["MPLBACKEND"] = "Agg"
        try:
            done = subprocess.run([sys.executable, "-m", "smcde.warmup", "--stamp"],
                                  env=env, cwd=str(root), timeout=900,
                                  capture_output=True, text=True)
        except (OSError, subprocess.TimeoutExpired) as exc:
            done, failure = None, str(exc)
        else:
            failure = None if done.returncode == 0 else \
                ((done.stderr or "").strip().splitlines()[-1:] or ["no output"])[0]
            if failure is None and not (package / "_kernels.json").exists():
                failure = "the warm-up ran another smcde than the built one"
        if failure is not None:  # no partial caches without their stamp
            for stale in [*package.rglob("*.nbi"), *package.rglob("*.nbc")]:
                stale.unlink()
            print(f"smcde build: loops not compiled ahead of time ({failure})",
                  file=sys.stderr)
        else:
            print(done.stderr, file=sys.stderr)


setup(cmdclass={"build_py": BuildPyWithKernels})
