"""An exclusive lock on an output folder, so two runs never write into one folder.

The lock is ``fcntl.flock`` on ``<folder>/.smcde.lock``, a file that holds the
holder's PID (for the message only). The kernel releases a ``flock`` when its
process ends, however it ends, so a lock file left by a killed run never blocks
the next one. Where ``fcntl`` does not exist (Windows) the lock is a no-op.

The folder is opened once, and the lock file is opened relative to it without
following links (``O_NOFOLLOW``, non-blocking): a symbolic link, a hard link (more
than one name), a FIFO, a directory or another user's file under the lock's name
is refused with one line and never written through. While the lock is held every
write of smcde's file functions into the folder goes through that descriptor
(:mod:`smcde.files.held`), so a swap of the folder mid-run cannot redirect them.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import os
import stat
from pathlib import Path

from ..errors import FolderError, FolderLockedError
from ..files import held as held_folders
from ..files import recover, start_run

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "FolderLock", "hold_folder", "release_folder"]

#: The lock file inside a locked folder.
LOCK_NAME = ".smcde.lock"

#: Folders this process holds (see :func:`hold_folder`): real path -> (lock, holds).
_HELD: dict[str, list] = {}


class FolderLock:
    """The lock of one folder; a context manager (``with FolderLock(out): ...``).

    Parameters
    ----------
    folder : path
        The folder (created if missing).

    Raises
    ------
    FolderLockedError
        From :meth:`acquire`: another open lock (another process) holds it; the
        message names the folder and the holder's PID.
    """

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._folder_fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock now (never waits).

        Raises
        ------
        FolderLockedError
            Another process holds it.
        FolderError
            The lock's name is taken by something smcde must not write through.
        """
        if self._fd is not None:
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        folder_fd = os.open(self.folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            fd = self._open_lock(folder_fd)
        except BaseException:
            os.close(folder_fd)
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd, self._folder_fd = fd, folder_fd
        held_folders.hold(self.folder, folder_fd)
        return self

    def _refuse(self, reason: str) -> FolderError:
        return FolderError(self.folder, f"{LOCK_NAME} {reason}, not a lock file smcde can "
                                        "use; smcde never writes through it: remove it or "
                                        "choose another folder", what="output folder")

    def _open_lock(self, folder_fd: int) -> int:
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | \
            getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
        while True:
            try:
                fd = os.open(LOCK_NAME, flags, 0o644, dir_fd=folder_fd)
            except OSError as exc:
                raise self._refuse("is a symbolic link" if exc.errno == errno.ELOOP else
                                   f"cannot be opened ({exc.strerror})") from None
            st = os.fstat(fd)
            reason = ("is not a regular file" if not stat.S_ISREG(st.st_mode) else
                      f"is a hard link ({st.st_nlink} names)" if st.st_nlink > 1 else
                      f"belongs to another user (uid {st.st_uid})"
                      if hasattr(os, "geteuid") and st.st_uid != os.geteuid() else None)
            if reason is not None:
                os.close(fd)
                raise self._refuse(reason)
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    pid = _read_pid(fd)
                    os.close(fd)
                    raise FolderLockedError(self.folder, pid) from None
            # the holder before us may have removed the file after we opened it: then
            # our lock is on a file nobody else sees, so take the new one
            try:
                same = os.path.samestat(st, os.stat(LOCK_NAME, dir_fd=folder_fd,
                                                    follow_symlinks=False))
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)

    def release(self) -> None:
        """Give the lock up and remove the lock file."""
        if self._fd is None:
            return
        held_folders.drop(self.folder)
        with contextlib.suppress(OSError):  # while still held: nobody is between open, flock
            os.unlink(LOCK_NAME, dir_fd=self._folder_fd)
        os.close(self._fd)
        os.close(self._folder_fd)
        self._fd = self._folder_fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode("ascii").strip())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def hold_folder(folder: str | Path) -> FolderLock:
    """Lock ``folder`` for this process, until it ends or :func:`release_folder`.

    Holding a folder this process already holds just counts one more hold. A
    new hold (not a repeated one) starts a new run of the folder
    (:func:`smcde.files.start_run`) and finishes or removes what a killed run
    left there (:func:`smcde.files.recover`).

    Raises
    ------
    FolderLockedError
        Another process holds the folder.
    """
    key = held_folders.folder_key(folder)
    entry = _HELD.get(key)
    if entry is not None:
        entry[1] += 1
        return entry[0]
    lock = FolderLock(folder).acquire()
    try:
        recover(folder)  # refuses bookkeeping smcde did not write, before any work
    except BaseException:
        lock.release()
        raise
    _HELD[held_folders.folder_key(folder)] = [lock, 1]  # now it exists: its device and inode
    start_run(folder)
    return lock


def release_folder(folder: str | Path, *, all_holds: bool = False) -> None:
    """Drop one hold of ``folder`` (every hold with ``all_holds``); the last one unlocks."""
    key = held_folders.folder_key(folder)
    entry = _HELD.get(key)
    if entry is None:
        return
    entry[1] = 0 if all_holds else entry[1] - 1
    if entry[1] <= 0:
        del _HELD[key]
        entry[0].release()


@atexit.register
def _release_all() -> None:
    """At a normal exit, give every held folder up, so no lock file is left behind (a
    killed process leaves its lock file, which never blocks: see the module docstring)."""
    for lock, _ in list(_HELD.values()):
        with contextlib.suppress(OSError):
            lock.release()
    _HELD.clear()
