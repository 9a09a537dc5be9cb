"""Output folders this process holds open, so that a swap of a folder mid-run cannot
redirect its writes.

A locked output folder is opened once (:class:`smcde.runtime.lock.FolderLock`) and
its descriptor registered here; every path smcde's file functions use inside it is
translated by :func:`via` into a path through that descriptor
(``/proc/self/fd/N/name`` on Linux), so the kernel resolves it in the folder that
was opened, even if the folder's name is renamed or replaced by a symbolic link
while the run is going.

Every folder below a held one (``partial/``, a per-variant folder, ...) is pinned
the same way: opened relative to its parent's descriptor without following links
(``O_NOFOLLOW``) the first time a path inside it is used, and its descriptor kept.
At every later use its name is checked again (device and inode, not following
links); a folder that was renamed away, or replaced by a symbolic link or another
folder, is refused with :class:`~smcde.errors.FolderError` before anything is
written, and whatever was already under way lands in the folder that was opened,
never in the link's target. A folder smcde (or anyone) removed is opened afresh
by name the next time, again without following links.

Where ``/proc/self/fd`` does not exist the paths are used as given (the
protection is then absent; the lock and the other checks remain).
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from ..errors import FolderError

__all__ = ["hold", "drop", "via", "via_dir", "folder_key"]

_PROC = "/proc/self/fd"
#: abspath of a held folder (as the caller named it) -> its open descriptor.
_HELD: dict[str, int] = {}
#: (held folder, relative path of a folder below it) -> (descriptor, device, inode).
_SUB: dict[tuple[str, str], tuple[int, int, int]] = {}
_DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0) | \
    getattr(os, "O_CLOEXEC", 0)


def hold(folder: str | Path, fd: int) -> None:
    """Send the writes inside ``folder`` through the open directory descriptor ``fd``."""
    _HELD[os.path.abspath(folder)] = fd


def drop(folder: str | Path) -> None:
    """Stop translating paths inside ``folder`` (its descriptor is the caller's to close;
    the descriptors of the folders pinned below it are closed here)."""
    base = os.path.abspath(folder)
    _HELD.pop(base, None)
    for key in [k for k in _SUB if k[0] == base]:
        _close(key)


def _close(key: tuple[str, str]) -> None:
    fd = _SUB.pop(key)[0]
    try:
        os.close(fd)
    except OSError:
        pass


def _base(absolute: str) -> str | None:
    return max((b for b in _HELD if absolute == b or absolute.startswith(b.rstrip(os.sep)
                                                                         + os.sep)),
               key=len, default=None)


def _refuse(base: str, rel: str, now: str) -> FolderError:
    return FolderError(os.path.join(base, rel),
                       f"was replaced while smcde was writing into it ({now}); smcde writes "
                       "only into the folder it opened, so it stopped and wrote nothing "
                       "elsewhere: put the folder back and run again (--resume keeps the "
                       "partial results)", what="output folder")


def _now(parent_fd: int, name: str) -> str | None:
    """What ``name`` in the folder ``parent_fd`` is now, if not a folder (None: a folder)."""
    try:
        st = os.stat(name, dir_fd=parent_fd, follow_symlinks=False)
    except FileNotFoundError:
        return "it is gone"
    except OSError as exc:
        return f"it cannot be examined: {exc.strerror}"
    if stat.S_ISLNK(st.st_mode):
        return "it is now a symbolic link"
    return None if stat.S_ISDIR(st.st_mode) else "it is now not a folder"


def _pinned(base: str, parts: list[str]) -> tuple[int, list[str]]:
    """The descriptor of the deepest folder of ``parts`` below ``base`` that exists, each
    one pinned and checked, and the parts left (not yet made)."""
    parent = _HELD[base]
    for i, name in enumerate(parts):
        rel = os.sep.join(parts[:i + 1])
        key = (base, rel)
        cached = _SUB.get(key)
        if cached is not None:
            fd, dev, ino = cached
            try:
                st = os.stat(name, dir_fd=parent, follow_symlinks=False)
                same = (st.st_dev, st.st_ino) == (dev, ino) and stat.S_ISDIR(st.st_mode)
            except FileNotFoundError:
                st, same = None, False
            if same:
                parent = fd
                continue
            if os.fstat(fd).st_nlink > 0:  # the folder opened is still there, elsewhere
                raise _refuse(base, rel, _now(parent, name) or "it is now another folder")
            _close(key)  # it was removed: open what is there now, afresh
        try:
            fd = os.open(name, _DIR_FLAGS, dir_fd=parent)
        except FileNotFoundError:
            return parent, parts[i:]
        except OSError as exc:
            if exc.errno in (errno.ENOTDIR, errno.ELOOP):
                now = _now(parent, name)
                if now == "it is now a symbolic link":
                    raise FolderError(os.path.join(base, rel),
                                      "is a symbolic link; smcde writes only into folders "
                                      "it can open itself, never through a link: remove it "
                                      "or choose another folder", what="output folder") \
                        from None
            return parent, parts[i:]
        st = os.fstat(fd)
        _SUB[key] = (fd, st.st_dev, st.st_ino)
        parent = fd
    return parent, []


def _through(path: str | Path, *, whole: bool) -> str:
    text = os.fspath(path)
    if not _HELD or not os.path.isdir(_PROC):
        return text
    absolute = os.path.abspath(text)
    base = _base(absolute)
    if base is None:
        return text
    rest = absolute[len(base.rstrip(os.sep)):].strip(os.sep)
    parts = [p for p in rest.split(os.sep) if p]
    last = [] if whole or not parts else parts[-1:]
    fd, left = _pinned(base, parts if whole or not parts else parts[:-1])
    tail = os.sep.join(left + last)
    return f"{_PROC}/{fd}" + (f"/{tail}" if tail else "")


def via(path: str | Path) -> str:
    """``path``, through the descriptor of the held folder that contains it, if any
    (every folder between them pinned and checked; the last name is the caller's).

    Raises
    ------
    FolderError
        A folder on the way was replaced since it was opened, or is a symbolic link.

    Examples
    --------
    >>> via("/not/held/file.txt")
    '/not/held/file.txt'
    """
    return _through(path, whole=False)


def via_dir(folder: str | Path) -> str:
    """Like :func:`via` for a folder that is itself used (listed, written into): the
    folder too is pinned and checked."""
    return _through(folder, whole=True)


def folder_key(folder: str | Path) -> str:
    """What identifies a folder in this process: its device and inode (its real path
    if it cannot be examined)."""
    try:
        st = os.stat(via_dir(folder))
    except OSError:
        return os.path.realpath(folder)
    return f"{st.st_dev}:{st.st_ino}"
