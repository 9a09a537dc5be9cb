"""Output folders this process holds open, so that a swap of a folder mid-run cannot
redirect its writes.

A locked output folder is opened once (:class:`smcde.runtime.lock.FolderLock`) and
its descriptor registered here; every path smcde's file functions use inside it is
translated by :func:`via` into a path through that descriptor
(``/proc/self/fd/N/name`` on Linux), so the kernel resolves it in the folder that
was opened, even if the folder's name is renamed or replaced by a symbolic link
while the run is going. Where ``/proc/self/fd`` does not exist the paths are used
as given (the protection is then absent; the lock and the other checks remain).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["hold", "drop", "via", "folder_key"]

_PROC = "/proc/self/fd"
#: abspath of a held folder (as the caller named it) -> its open descriptor.
_HELD: dict[str, int] = {}


def hold(folder: str | Path, fd: int) -> None:
    """Send the writes inside ``folder`` through the open directory descriptor ``fd``."""
    _HELD[os.path.abspath(folder)] = fd


def drop(folder: str | Path) -> None:
    """Stop translating paths inside ``folder`` (its descriptor is the caller's to close)."""
    _HELD.pop(os.path.abspath(folder), None)


def via(path: str | Path) -> str:
    """``path``, through the descriptor of the held folder that contains it, if any.

    Examples
    --------
    >>> via("/not/held/file.txt")
    '/not/held/file.txt'
    """
    text = os.fspath(path)
    if not _HELD or not os.path.isdir(_PROC):
        return text
    absolute = os.path.abspath(text)
    base = max((b for b in _HELD if absolute == b or absolute.startswith(b.rstrip(os.sep)
                                                                         + os.sep)),
               key=len, default=None)
    if base is None:
        return text
    return f"{_PROC}/{_HELD[base]}{absolute[len(base.rstrip(os.sep)):]}"


def folder_key(folder: str | Path) -> str:
    """What identifies a folder in this process: its device and inode (its real path
    if it cannot be examined)."""
    try:
        st = os.stat(via(folder))
    except OSError:
        return os.path.realpath(folder)
    return f"{st.st_dev}:{st.st_ino}"
