"""Progress bars for long work (tqdm), drawn on a terminal only and only after 2 s."""

from __future__ import annotations

import sys
from typing import TextIO

__all__ = ["terminal_progress", "DELAY", "MININTERVAL"]

#: Seconds before a bar appears: quick commands print their summary line only.
DELAY = 2.0
#: Seconds between redraws.
MININTERVAL = 0.2


class _Bar:
    """``progress(done, total)`` drawing a tqdm bar; closed when done reaches total."""

    def __init__(self, label: str, stream: TextIO):
        self.label, self.stream, self.bar = label, stream, None

    def __call__(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self.bar is None or self.bar.total != total:
            if self.bar is not None:
                self.bar.close()
            self.bar = tqdm(total=total, desc=self.label, file=self.stream, delay=DELAY,
                            mininterval=MININTERVAL, leave=False, dynamic_ncols=True,
                            unit=" " + self.label.split()[-1])
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.bar.close()
            self.bar = None


def terminal_progress(label: str, stream: TextIO | None = None):
    """A ``progress(done, total)`` callable drawing on ``stream`` if it is a TTY, else None."""
    stream = stream or sys.stderr
    return _Bar(label, stream) if stream.isatty() else None
