"""The output-folder lock: one run per folder, the holder's PID named, no stale lock."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from smcde.errors import FolderLockedError, OutputError
from smcde.files import TEMP_PREFIX
from smcde.runtime.lock import LOCK_NAME, FolderLock, hold_folder, release_folder

#: Another process taking the lock as smcde does (without importing smcde: fast).
HOLD = ("import fcntl, os, sys; fd = os.open(os.path.join(sys.argv[1], '.smcde.lock'), "
        "os.O_RDWR | os.O_CREAT); fcntl.flock(fd, fcntl.LOCK_EX); "
        "os.write(fd, str(os.getpid()).encode()); ")


def test_a_second_lock_is_refused_with_the_holders_pid(tmp_path):
    with FolderLock(tmp_path / "out") as first:
        assert first.held
        assert (tmp_path / "out" / LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(FolderLockedError,
                           match=rf"output folder .*out: in use by another smcde run "
                                 rf"\(PID {os.getpid()}\)") as info:
            FolderLock(tmp_path / "out").acquire()
        assert info.value.pid == os.getpid() and isinstance(info.value, OutputError)
    assert not (tmp_path / "out" / LOCK_NAME).exists()  # released and removed
    FolderLock(tmp_path / "out").acquire().release()


def test_a_stale_lock_file_of_a_killed_process_does_not_block(tmp_path):
    """A process that dies holding the lock (SIGKILL: no clean-up) leaves only the file."""
    subprocess.run([sys.executable, "-c", HOLD + "os._exit(0)", str(tmp_path)], check=True,
                   timeout=60)
    assert (tmp_path / LOCK_NAME).is_file()
    with FolderLock(tmp_path):
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())


def test_a_lock_held_by_another_process_names_it(tmp_path):
    code = HOLD + "print('held', flush=True); sys.stdin.read()"
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(FolderLockedError, match=rf"PID {proc.pid}\)"):
            hold_folder(tmp_path)
    finally:
        proc.communicate("", timeout=60)
    hold_folder(tmp_path)  # free again once the holder ended
    release_folder(tmp_path)


def test_holds_of_one_process_are_counted(tmp_path):
    first = hold_folder(tmp_path)
    assert hold_folder(tmp_path) is first
    release_folder(tmp_path)
    assert first.held
    with pytest.raises(FolderLockedError):
        FolderLock(tmp_path).acquire()  # another open lock: refused, as another process
    release_folder(tmp_path)
    assert not first.held


def test_a_new_hold_removes_leftover_temporary_files(tmp_path):
    leftover = tmp_path / f"{TEMP_PREFIX}fig1.png.abc.png"
    leftover.write_bytes(b"half a figure")
    mine = tmp_path / "notes.txt"
    mine.write_text("the user's")
    hold_folder(tmp_path)
    try:
        assert not leftover.exists() and mine.read_text() == "the user's"
    finally:
        release_folder(tmp_path, all_holds=True)
