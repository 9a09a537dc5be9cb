"""An exclusive lock on an output folder, so two runs never write into one folder.

The lock is ``fcntl.flock`` on ``<folder>/.smcde.lock``, a file that holds the
holder's PID (for the message only). The kernel releases a ``flock`` when its
process ends, however it ends, so a lock file left by a killed run never blocks
the next one. Where ``fcntl`` does not exist (Windows) the lock is a no-op.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from ..errors import FolderLockedError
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

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock now (never waits)."""
        if self._fd is not None:
            return self
        self.folder.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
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
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Give the lock up and remove the lock file."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # while still held: nobody can be between open and flock
        os.close(self._fd)
        self._fd = None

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
    key = os.path.realpath(folder)
    entry = _HELD.get(key)
    if entry is not None:
        entry[1] += 1
        return entry[0]
    lock = FolderLock(folder).acquire()
    _HELD[key] = [lock, 1]
    start_run(folder)
    recover(folder)
    return lock


def release_folder(folder: str | Path, *, all_holds: bool = False) -> None:
    """Drop one hold of ``folder`` (every hold with ``all_holds``); the last one unlocks."""
    key = os.path.realpath(folder)
    entry = _HELD.get(key)
    if entry is None:
        return
    entry[1] = 0 if all_holds else entry[1] - 1
    if entry[1] <= 0:
        del _HELD[key]
        entry[0].release()
