"""Atomic output files: the destination is either the old file or the complete new one."""

from __future__ import annotations

import pytest

from smcde.files import atomic_write_text, atomic_write_with, atomic_writer


def test_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    atomic_write_text(path, "old")
    atomic_write_text(path, "new")
    assert path.read_text() == "new"
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.txt"]


def test_a_failure_keeps_the_old_content_and_removes_the_temporary(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError), atomic_writer(path) as handle:
        handle.write("half")
        raise RuntimeError("interrupted")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_write_with_a_callback(tmp_path):
    path = tmp_path / "fig.png"

    def failing(tmp):
        raise OSError("disk full")

    with pytest.raises(OSError):
        atomic_write_with(path, failing)
    assert list(tmp_path.iterdir()) == []
    atomic_write_with(path, lambda tmp: open(tmp, "wb").write(b"png"))
    assert path.read_bytes() == b"png"
