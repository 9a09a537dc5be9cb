"""Shared helpers: short versions of the built-in scenarios keep the suite fast, and
figures are saved as a placeholder PNG except in tests marked ``figures``."""

from __future__ import annotations

import os
import tempfile
import zlib
from pathlib import Path

import pytest

import smcde

# smcde's key (the seal of its bookkeeping) in a folder of this test session, not the
# user's own; subprocesses of the tests inherit it
os.environ["SMCDE_STATE_DIR"] = tempfile.mkdtemp(prefix="smcde-state-")

#: The smallest valid scenario file (order 2, defaults elsewhere), for tests of the loader.
MINIMAL = """
[plant]
order = 2
b = 4.0
u_max = 1.0
[reference]
y_d = "sin(t)"
[controller]
eta = 0.5
"""


def short(name: str, t_final: float = 2.0, **values) -> smcde.Scenario:
    """A built-in scenario cut to ``t_final`` seconds, with dotted-key overrides.

    Keyword names use ``__`` for the dot: ``plant__b=20.0`` sets ``plant.b``.
    """
    changes = {"simulation.t_final": t_final}
    changes.update({k.replace("__", "."): v for k, v in values.items()})
    return smcde.load_scenario(name).with_values(changes)


@pytest.fixture
def short_scenario():
    return short


def _placeholder_png() -> bytes:
    """A valid 1 x 1 PNG (what every figure file holds outside ``figures`` tests)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (len(data).to_bytes(4, "big") + kind + data
                + zlib.crc32(kind + data).to_bytes(4, "big"))
    header = (1).to_bytes(4, "big") * 2 + bytes([8, 2, 0, 0, 0])
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(b"\x00\xff\xff\xff")) + chunk(b"IEND", b""))


PLACEHOLDER_PNG = _placeholder_png()


@pytest.fixture(scope="session", autouse=True)
def _placeholder_figures():
    """Figures are built as usual but saved as a placeholder: rasterising them took about
    a fifth of the suite (108 PNGs, 0.23 s each). Tests marked ``figures`` save real
    ones (:func:`_real_figures_when_marked`); the drawing itself is tested without
    saving (tests/reports/test_figures_layout.py)."""
    from matplotlib.figure import Figure

    real = Figure.savefig

    def placeholder(self, fname, *args, **kwargs):
        if hasattr(fname, "write"):
            fname.write(PLACEHOLDER_PNG)
        else:
            Path(fname).write_bytes(PLACEHOLDER_PNG)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Figure, "savefig", placeholder)
        patch.setattr(Figure, "_real_savefig", real, raising=False)
        yield


@pytest.fixture(autouse=True)
def _real_figures_when_marked(request, monkeypatch):
    if request.node.get_closest_marker("figures") is not None:
        from matplotlib.figure import Figure

        monkeypatch.setattr(Figure, "savefig", Figure._real_savefig)
