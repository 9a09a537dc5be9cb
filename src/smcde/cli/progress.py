"""What the command line puts on a terminal: progress bars for long work (tqdm), drawn
on a terminal only (not into a pipe or a file) and only 2 s into the work, and text
with its control characters escaped."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import warnings
from typing import TextIO

__all__ = ["terminal_progress", "close_bars", "printable_output", "shown", "note",
           "silence_stdout", "terminate_as_interrupt", "DELAY", "MININTERVAL"]

#: Control characters (C0 but tab and newline; DEL; C1) and the Unicode
#: line separators and bidirectional overrides, each shown as its escape (``\x1b``), so
#: that text from a scenario, a file name or a log cannot move the cursor, retitle the
#: terminal or reorder what is shown.
_ESCAPED = {c: f"\\x{c:02x}" for c in (*range(0x20), 0x7F, *range(0x80, 0xA0))
            if chr(c) not in "\t\n"}
_ESCAPED.update({c: f"\\u{c:04x}" for c in (0x061C, 0x200E, 0x200F, 0x2028, 0x2029,
                                             *range(0x202A, 0x202F), *range(0x2066, 0x206A))})
#: For a name or a path inside a line (:func:`shown`): the newline and tab too.
_ESCAPED_NAME = {**_ESCAPED, ord("\n"): "\\x0a", ord("\t"): "\\x09"}

#: Seconds before a bar appears: quick commands print their summary line only.
DELAY = 2.0
#: Seconds between redraws.
MININTERVAL = 0.2


class _Bar:
    """``progress(done, total)`` drawing a tqdm bar; closed when done reaches total.

    The delay counts from when the bar is made (the command's start), not from the first
    report: a bar appears :data:`DELAY` seconds into the work even when the first
    report comes later (a batch of one chunk, a slow first generation), drawn then by a
    timer (the count so far, the total once it is known)."""

    def __init__(self, label: str, stream: TextIO):
        from tqdm import tqdm  # here: an import in the timer's thread can deadlock with
                               # one in the main thread (the import lock)
        self._tqdm = tqdm
        self.label, self.stream, self.bar = label, stream, None
        self.done, self.total = 0, None
        self._start, self._closed = time.time(), False
        self._lock = threading.RLock()
        self._timer = threading.Timer(DELAY, self._show)
        self._timer.daemon = True
        self._timer.start()
        _LIVE.add(self)

    def _open(self) -> None:
        self.bar = self._tqdm(total=self.total, initial=self.done, desc=self.label,
                        file=self.stream, mininterval=MININTERVAL, leave=False,
                        dynamic_ncols=True, unit=" " + self.label.split()[-1])
        self.bar.start_t = self._start  # the elapsed time of the work, not of the bar
        self.bar.refresh()

    def _show(self) -> None:
        with self._lock:
            if self.bar is None and not self._closed:
                self._open()

    def __call__(self, done: int, total: int) -> None:
        with self._lock:
            if self.bar is not None and self.bar.total != total:
                self.bar.close()
                self.bar = None
            self.done, self.total = done, total
            if self.bar is None and done < total and time.time() - self._start >= DELAY:
                self._open()
            if self.bar is not None:
                self.bar.update(done - self.bar.n)
            if done >= total:
                self.close(final=False)

    def close(self, final: bool = True) -> None:
        """Clear the bar (``final``: and draw no more, the command has ended)."""
        with self._lock:
            self._timer.cancel()
            if self.bar is not None:
                self.bar.close()
                self.bar = None
            if final:
                self._closed = True
                _LIVE.discard(self)


#: The bars of the running command (closed by :func:`close_bars` when it ends).
_LIVE: set = set()


def close_bars() -> None:
    """Clear every bar still drawn and stop their timers: the command has ended."""
    for bar in list(_LIVE):
        bar.close()


def terminal_progress(label: str, stream: TextIO | None = None):
    """A ``progress(done, total)`` callable drawing on ``stream`` if it is a TTY, else None."""
    stream = stream or sys.stderr
    stream = getattr(stream, "unescaped", stream)  # the bar's own \r and fixed labels
    return _Bar(label, stream) if stream.isatty() else None


class _Printable:
    """A text stream that writes through to ``stream`` with :data:`_ESCAPED` applied."""

    def __init__(self, stream: TextIO):
        self._stream = self.unescaped = stream

    def write(self, text: str) -> int:
        self._stream.write(text.translate(_ESCAPED))
        return len(text)

    def __getattr__(self, name: str):  # flush, fileno, isatty, encoding, ...
        return getattr(self._stream, name)


@contextlib.contextmanager
def printable_output():
    """Within the block, everything written to sys.stdout and sys.stderr (messages,
    tables, argparse's usage errors, warnings) has its control characters escaped, and
    smcde's own warnings (e.g. a figure not drawn) are one line ``warning: ...``."""
    saved = sys.stdout, sys.stderr, warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if category.__module__.startswith("smcde"):
            print(f"warning: {shown(message)}", file=sys.stderr)
        else:
            saved[2](message, category, filename, lineno, file, line)

    sys.stdout, sys.stderr = _Printable(saved[0]), _Printable(saved[1])
    warnings.showwarning = show
    try:
        yield
    finally:
        sys.stdout, sys.stderr, warnings.showwarning = saved

def shown(value: object) -> str:
    """A path or a name as put inside a line on a terminal: every control character,
    the newline and tab included, and every bidirectional override shown as its escape,
    so that ``--out $'a\\nb'`` prints one line that names the folder exactly. Every
    path and name the command line prints goes through here (a line of its own output
    keeps its newlines: :func:`printable_output` escapes the rest).

    Examples
    --------
    >>> shown("out\\nerror: fake")
    'out\\\\x0aerror: fake'
    >>> shown("evil\\u202etxt.exe")
    'evil\\\\u202etxt.exe'
    """
    return str(value).translate(_ESCAPED_NAME)


def note(text: str) -> None:
    """A statement about the run before it starts (stderr: stdout stays the results)."""
    print(f"note: {shown(text)}", file=sys.stderr, flush=True)

def silence_stdout() -> None:
    """Point stdout at devnull so the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a real file (tests)
        pass

def terminate_as_interrupt() -> dict:
    """Make SIGTERM behave like Ctrl-C (KeyboardInterrupt) while a command runs, both held
    back during a Numba compile (:func:`smcde.runtime.threads.interrupt_handlers`); the
    previous handlers (none when not on the main thread)."""
    from ..runtime.threads import interrupt_handlers

    return interrupt_handlers()
