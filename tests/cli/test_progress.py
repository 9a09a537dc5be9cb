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


# -- every long command draws its bar on a terminal, never into a pipe (issue 28, 6) --

def _captured(fd_pair, run):
    """What ``run()`` writes to stderr when stderr is the write end of ``fd_pair``
    (a pty's slave or a pipe's write end), read from the other end as it comes."""
    import os
    import sys
    import threading

    read_fd, write_fd = fd_pair
    chunks = []

    def drain():
        while True:
            try:
                data = os.read(read_fd, 65536)
            except OSError:  # the pty's other end closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    stream = os.fdopen(write_fd, "w", buffering=1, encoding="utf-8")
    saved = sys.stderr
    sys.stderr = stream
    try:
        status = run()
    finally:
        sys.stderr = saved
        stream.close()
    reader.join(10)
    os.close(read_fd)
    return status, b"".join(chunks).decode("utf-8", "replace")


def _commands(tmp_path):
    from tests.conftest import short

    path = tmp_path / "s.toml"
    path.write_text(short("liu-motor", 0.2, tune__population=5, tune__generations=2,
                          tune__bounds={"eta": [5.0, 20.0]}, estimation__population=6,
                          estimation__generations=3, estimation__repeats=2,
                          estimation__parameters={"b": [50.0, 200.0]}).to_toml())
    s = str(path)
    return {
        "tune": (["tune", s], "generations"),
        "montecarlo": (["montecarlo", s, "--samples", "4", "--vary", "b=uniform(120,140)"],
                       "variants"),
        "compensation": (["compensation", s], "variants"),
        "compare": (["compare", s, "--repeats", "2"], "seeds"),
    }


import pytest  # noqa: E402


def _terminal():
    """A pty of 100 x 30 characters (a new pty is 0 x 0: tqdm would fit its bar in 0)."""
    import fcntl
    import os
    import struct
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    return master, slave


@pytest.mark.parametrize("command", ["tune", "montecarlo", "compensation", "compare"])
@pytest.mark.parametrize("where", ["pty", "pipe"])
def test_a_long_command_draws_a_bar_on_a_pty_and_not_in_a_pipe(tmp_path, monkeypatch,
                                                                command, where):
    import os

    from smcde.cli.main import main

    monkeypatch.setattr(progress, "DELAY", 0.0)  # every command "long"
    monkeypatch.setattr(progress, "MININTERVAL", 0.0)
    argv, label = _commands(tmp_path)[command]
    pair = _terminal() if where == "pty" else os.pipe()
    status, err = _captured(pair, lambda: main([*argv, "--out", str(tmp_path / "o")]))
    assert status == 0, err
    drawn = f"{label}:" in err and "\r" in err
    assert drawn == (where == "pty"), err[-500:]
    if where == "pty":  # the count reached, then cleared (leave=False)
        assert "it/s" in err or f" {label}/s" in err or "?" in err
