"""The terminal progress bar (tqdm): drawn on a terminal only, after a delay."""

from __future__ import annotations

import io

import smcde.cli.progress as progress
from smcde.cli.progress import terminal_progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_no_bar_when_not_a_terminal():
    assert terminal_progress("x", io.StringIO()) is None


def test_a_quick_job_draws_nothing():
    stream = _Terminal()
    bar = terminal_progress("seeds", stream)
    bar(1, 4)
    bar(4, 4)
    assert stream.getvalue().strip() == ""


def test_a_slow_job_draws_the_count(monkeypatch):
    monkeypatch.setattr(progress, "DELAY", 0.0)
    monkeypatch.setattr(progress, "MININTERVAL", 0.0)
    stream = _Terminal()
    bar = terminal_progress("seeds", stream)
    bar(1, 4)
    bar(3, 4)
    assert "seeds" in stream.getvalue() and "3/4" in stream.getvalue()
    bar(4, 4)  # closed: a later run starts a new bar
    assert bar.bar is None
