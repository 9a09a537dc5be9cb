"""Inputs that must be regular files: a FIFO is refused at once, never waited on
(issue 20, point 4: `simulate --estimation FIFO` hung)."""

from __future__ import annotations

import os

import pytest

from smcde.cli import main
from smcde.files.inputs import read_regular


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


def test_read_regular_refuses_a_fifo_and_a_folder(fifo, tmp_path):
    with pytest.raises(OSError, match="a FIFO, not a regular file"):
        read_regular(fifo, 100)
    with pytest.raises(OSError):
        read_regular(tmp_path, 100)
    (tmp_path / "f").write_bytes(b"x" * 50)
    assert read_regular(tmp_path / "f", 10) == b"x" * 11  # limit + 1: "too large"
    assert read_regular(tmp_path / "f", 100) == b"x" * 50


@pytest.mark.parametrize(("argv", "message"), [
    (["simulate", "paper-motor", "--estimation", "{fifo}"],
     "--estimation {fifo}: cannot be read (a FIFO, not a regular file)"),
    (["estimate", "paper-motor", "--data", "{fifo}"], "{fifo}: not a regular file"),
], ids=["estimation-json", "data-csv"])
def test_the_cli_refuses_a_fifo_in_one_line(fifo, tmp_path, capsys, argv, message):
    argv = [a.format(fifo=fifo) for a in argv] + ["--out", str(tmp_path / "o")]
    assert main(argv) == 2  # at once: a blocking read would hang this test
    err = capsys.readouterr().err
    assert message.format(fifo=fifo) in err and err.count("\n") == 1, err
