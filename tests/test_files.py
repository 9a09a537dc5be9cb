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


def test_written_files_follow_the_umask(tmp_path):
    import os
    import stat

    from smcde.files import atomic_write_text, atomic_write_with

    old = os.umask(0o022)
    try:
        a = atomic_write_text(tmp_path / "a.txt", "x")
        b = atomic_write_with(tmp_path / "b.png", lambda tmp: open(tmp, "w").close())
        assert stat.S_IMODE(a.stat().st_mode) == 0o644
        assert stat.S_IMODE(b.stat().st_mode) == 0o644
        os.umask(0o077)
        c = atomic_write_text(tmp_path / "c.txt", "x")
        assert stat.S_IMODE(c.stat().st_mode) == 0o600
    finally:
        os.umask(old)
