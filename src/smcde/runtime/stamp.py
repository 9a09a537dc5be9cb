"""The record of a build's compiled loops, checked at import: :func:`check_stamp`.

The package build compiles the loops a first call needs ahead of time
(:mod:`smcde.warmup`, run by ``setup.py``'s ``build_py`` on the built tree), so
Numba's caches (``__pycache__`` beside the source) go into the wheel and the first
call after ``pip install`` loads instead of compiling, on the machine that built it.
Numba takes a cached entry only for the same source (a hash of each file), the same
Numba and the same CPU; anything else compiles as before. :data:`STAMP` records the
versions the entries were compiled with, and :func:`check_stamp` (run when smcde is
imported) removes the build's entries when NumPy, Numba or llvmlite differ.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

__all__ = ["versions", "check_stamp", "STAMP", "ROOT"]

#: the record of a build's compiled entries, in the package folder
STAMP = "_kernels.json"
#: the package folder
ROOT = Path(__file__).resolve().parents[1]


def versions() -> dict[str, str]:
    """The versions a cached entry depends on."""
    import llvmlite
    import numba
    import numpy

    return {"python": sys.version.split()[0], "numpy": numpy.__version__,
            "numba": numba.__version__, "llvmlite": llvmlite.__version__}


def _entries(root: Path) -> list[Path]:
    return sorted(p for pattern in ("*.nbi", "*.nbc") for p in root.rglob(pattern))


def check_stamp(root: Path = ROOT) -> bool:
    """Remove a build's compiled entries when the installed NumPy, Numba or llvmlite
    are not those it compiled with (Numba checks its own version only). Returns
    whether entries were removed; cheap when the versions agree (one small file)."""
    path = root / STAMP
    try:
        built = json.loads(path.read_text())["versions"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if built == versions():
        return False
    removed = False
    for entry in _entries(root):
        try:
            entry.unlink()
            removed = True
        except OSError:
            pass
    try:
        path.unlink()
    except OSError:
        pass
    return removed
