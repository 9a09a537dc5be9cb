"""A progress bar for long work, drawn on a terminal only (used by the CLI)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["terminal_progress"]


class _Bar:
    def __init__(self, label: str, stream: TextIO):
        self.label, self.stream, self.start = label, stream, time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else 0.0
        width = 30
        filled = int(width * done / max(total, 1))
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
                          f"{done}/{total}  {rate:.2f}/s  ETA {eta:.0f} s ")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


def terminal_progress(label: str, stream: TextIO | None = None):
    """A ``progress(done, total)`` callable drawing on ``stream`` if it is a TTY, else None."""
    stream = stream or sys.stderr
    return _Bar(label, stream) if stream.isatty() else None
