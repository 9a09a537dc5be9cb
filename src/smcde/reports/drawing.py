"""Figures drawn ahead in worker processes, written by the process that owns the folder.

Matplotlib draws on one core (it holds the GIL), and a figure takes 0.1-0.7 s: a
report of many figures waits on them. A :class:`Drawing` with an executor (a process
pool, :func:`smcde.runtime.processes.process_pool`) sends each figure's maker and data
to a worker as soon as they are known (:meth:`Drawing.submit`); the worker draws it
and returns the PNG bytes, and the writer of the folder writes them when it comes to
that file (:meth:`Drawing.write`), into its set of files (:func:`smcde.files.output_set`):
only this process writes the folders it holds. A figure that fails in a worker (the
worker itself included) is what it is here: a :class:`~smcde.errors.FigureWarning`
naming it, and every other file written (:func:`smcde.reports.plots.drawn`).

Without an executor, or for a figure not submitted, :meth:`Drawing.write` draws it
here, then: the same bytes either way.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

from ..files import atomic_writer
from .plots import DPI, draw, drawn

__all__ = ["Drawing", "png_bytes", "render"]


def png_bytes(fig: Any) -> bytes:
    """The PNG that :func:`smcde.reports.plots.save_figure` writes for ``fig``."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=DPI, format="png")
    return buffer.getvalue()


def render(make: Callable[..., Any], *args: Any) -> bytes:
    """``make(*args)`` (a Figure) as PNG bytes: the task a worker runs."""
    return png_bytes(make(*args))


def _write_png(path: Path, data: bytes) -> Path:
    with atomic_writer(path, "wb") as handle:
        handle.write(data)
    return path


class Drawing:
    """Where the figures of a set of writers are drawn.

    Parameters
    ----------
    executor : concurrent.futures.Executor, optional
        Draws submitted figures (a process pool); None draws each when written.
    """

    def __init__(self, executor: Executor | None = None):
        self._executor = executor
        self._pending: dict[Path, Future] = {}

    def submit(self, path: str | Path, make: Callable[..., Any], *args: Any) -> None:
        """Start drawing ``make(*args)`` for ``path`` (nothing to do without an executor).

        ``make`` must be a module-level function and ``args`` picklable."""
        if self._executor is not None:
            self._pending[Path(path)] = self._executor.submit(render, make, *args)

    def write(self, path: str | Path, make: Callable[..., Any], *args: Any) -> list[Path]:
        """``[path]`` once the figure ``make(*args)`` is written there (drawn ahead if it
        was submitted, else now); ``[]`` and a FigureWarning if it could not be drawn."""
        path = Path(path)
        future = self._pending.pop(path, None)
        if future is None:
            return draw(path, make, *args)
        return drawn(path, lambda target: _write_png(target, future.result()))
