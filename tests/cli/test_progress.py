"""The terminal progress bar: drawn on a terminal only."""

from __future__ import annotations

import io

from smcde.cli.progress import terminal_progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_no_bar_when_not_a_terminal():
    assert terminal_progress("x", io.StringIO()) is None


def test_bar_counts_and_ends_with_a_newline():
    stream = _Terminal()
    bar = terminal_progress("seeds", stream)
    bar(1, 4)
    bar(4, 4)
    text = stream.getvalue()
    assert "seeds [" in text and "1/4" in text and "4/4" in text and text.endswith("\n")
