"""What smcde trusts of what it finds in a folder: sealed bookkeeping, plain names,
regular files of this user.

smcde's bookkeeping (the file list, the commit journal, checkpoints) is sealed
with an HMAC-SHA256 under a key of this user, kept outside every output folder in
``$SMCDE_STATE_DIR`` (default ``$XDG_STATE_HOME/smcde``, i.e.
``~/.local/state/smcde``), file ``key`` (32 random bytes, mode 0600, made on first
use). The key is opened without following a link and without waiting (a FIFO cannot
hang a command) and checked before it is read: a regular file of this user with one
name, that nobody else can read or write; the state folder must be this user's and
not writable by others. Anything else is refused with one line saying how to fix it
(a warning would not do: with a key others can read or replace, every seal can be
forged). Anyone who can write into an output folder but cannot read that key cannot
forge bookkeeping smcde will act on: a list that names files outside the folder,
a journal that renames over them, a checkpoint whose digest was recomputed. If
the key cannot be stored (no writable state folder), a key of this process is
used: bookkeeping is then trusted only within the process that wrote it.
"""

from __future__ import annotations

import errno
import hashlib
import hmac
import json
import os
import stat
from pathlib import Path

from ..errors import SmcdeError
from .held import via

__all__ = ["KEY_ENV", "key_path", "user_key", "seal", "is_sealed", "plain_name",
           "untrusted_reason"]

#: Environment variable naming the folder of smcde's key.
KEY_ENV = "SMCDE_STATE_DIR"
_KEY_BYTES = 32
_KEY: list[bytes] = []


def key_path() -> Path:
    """Where this user's key is kept (see the module docstring)."""
    folder = os.environ.get(KEY_ENV)
    if not folder:
        state = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                 ".local", "state")
        folder = os.path.join(state, "smcde")
    return Path(folder) / "key"


_KEY_FLAGS = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | \
    getattr(os, "O_CLOEXEC", 0)


def _key_error(path: Path, reason: str, fix: str) -> SmcdeError:
    return SmcdeError(f"smcde's key {path} {reason}, so seals made with it prove nothing: "
                      f"{fix}")


def _check_folder(folder: Path) -> None:
    """Refuse a state folder that another user owns or that others can write (they could
    put a key of theirs in it, or remove this one)."""
    st = os.stat(folder)
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        raise SmcdeError(f"smcde's state folder {folder} belongs to another user (uid "
                         f"{st.st_uid}), who could replace the key in it: set {KEY_ENV} to a "
                         "folder of your own")
    if st.st_mode & 0o022:
        raise SmcdeError(f"smcde's state folder {folder} can be written by others (mode "
                         f"{stat.filemode(st.st_mode)}), who could replace the key in it: "
                         f"chmod go-w {folder} (or set {KEY_ENV} to a private folder)")


def _being_made(path: Path, st: os.stat_result) -> bool:
    """Whether the key's second name is the temporary file of a process making it now
    (:func:`_make_key` links the temporary file, then removes it)."""
    if st.st_nlink != 2:
        return False
    try:
        with os.scandir(path.parent) as entries:
            return any(e.name.startswith(".key.") and
                       os.path.samestat(e.stat(follow_symlinks=False), st) for e in entries)
    except OSError:
        return False


def _read_key(path: Path) -> bytes:
    """The key at ``path``: opened without following a link and without waiting (a FIFO
    cannot hang it), and checked before a byte is read: a regular file of this user,
    with one name, readable by nobody else, of :data:`_KEY_BYTES` bytes."""
    try:
        fd = os.open(path, _KEY_FLAGS)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _key_error(path, "is a symbolic link",
                             "remove the link and smcde makes a new key") from None
        raise
    try:
        st = os.fstat(fd)
        remove = "remove it and smcde makes a new one"
        if not stat.S_ISREG(st.st_mode):
            raise _key_error(path, "is not a regular file (a FIFO, a device or a folder)",
                             remove)
        if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
            raise _key_error(path, f"belongs to another user (uid {st.st_uid})", remove)
        if st.st_nlink != 1 and not _being_made(path, st):
            raise _key_error(path, f"is a hard link ({st.st_nlink} names; another name "
                                   "may be somewhere others can read or replace it)", remove)
        if st.st_mode & 0o077:
            raise _key_error(path, f"can be read or written by others (mode "
                                   f"{stat.filemode(st.st_mode)})",
                             f"chmod 600 {path} if nobody else has read it, else {remove}")
        if st.st_size != _KEY_BYTES:
            raise _key_error(path, f"holds {st.st_size} bytes, not {_KEY_BYTES}", remove)
        data = os.read(fd, _KEY_BYTES)
    finally:
        os.close(fd)
    if len(data) != _KEY_BYTES:
        raise _key_error(path, f"could not be read whole ({len(data)} bytes)",
                         "remove it and smcde makes a new one")
    return data


def _make_key(path: Path) -> bytes | None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None
    _check_folder(path.parent)
    try:
        try:
            return _read_key(path)
        except FileNotFoundError:
            pass
        tmp = path.with_name(f".key.{os.getpid()}.{os.urandom(4).hex()}")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, os.urandom(_KEY_BYTES))
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)  # all or nothing: another process may have made it first
        except FileExistsError:
            pass
        finally:
            os.unlink(tmp)
        return _read_key(path)
    except OSError:
        return None


def user_key() -> bytes:
    """This user's key (made on first use), or a key of this process if none can be kept."""
    if not _KEY:
        _KEY.append(_make_key(key_path()) or os.urandom(_KEY_BYTES))
    return _KEY[0]


def seal(data: object) -> str:
    """HMAC-SHA256 (hex) of the canonical JSON of ``data`` under :func:`user_key`."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hmac.new(user_key(), text.encode("utf-8"), hashlib.sha256).hexdigest()


def is_sealed(data: object, mac: object) -> bool:
    """Whether ``mac`` is :func:`seal` of ``data`` (compared in constant time)."""
    return isinstance(mac, str) and hmac.compare_digest(seal(data), mac)


def plain_name(name: object) -> bool:
    """Whether ``name`` names an entry of a folder itself: no separator, not ``.``/``..``.

    Examples
    --------
    >>> [plain_name(n) for n in ("a.csv", "../a.csv", "/etc/passwd", "..", "")]
    [True, False, False, False, False]
    """
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name \
        and "\0" not in name and os.sep not in name and \
        (os.altsep is None or os.altsep not in name)


def untrusted_reason(path: str | Path) -> str | None:
    """Why smcde must not read ``path`` as its own file, or None if it may.

    A regular file, not a symbolic link, with one name only (no hard link) and
    owned by this user may be read; anything else is named (a link, a FIFO, ...).
    A missing file gives None (the caller checks existence).
    """
    try:
        st = os.lstat(via(path))
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"cannot be examined ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if st.st_nlink > 1:
        return f"is a hard link ({st.st_nlink} names)"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return f"belongs to another user (uid {st.st_uid})"
    return None
