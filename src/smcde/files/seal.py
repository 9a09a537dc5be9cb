"""What smcde trusts of what it finds in a folder: sealed bookkeeping, plain names,
regular files of this user.

smcde's bookkeeping (the file list, the commit journal, checkpoints) is sealed
with an HMAC-SHA256 under a key of this user, kept outside every output folder in
``$SMCDE_STATE_DIR`` (default ``$XDG_STATE_HOME/smcde``, i.e.
``~/.local/state/smcde``), file ``key`` (32 random bytes, mode 0600, made on first
use). Anyone who can write into an output folder but cannot read that key cannot
forge bookkeeping smcde will act on: a list that names files outside the folder,
a journal that renames over them, a checkpoint whose digest was recomputed. If
the key cannot be stored (no writable state folder), a key of this process is
used: bookkeeping is then trusted only within the process that wrote it.
"""

from __future__ import annotations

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


def _read_key(path: Path) -> bytes:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size != _KEY_BYTES or \
                (hasattr(os, "geteuid") and st.st_uid != os.geteuid()) or \
                st.st_mode & 0o077:
            raise SmcdeError(f"smcde's key {path} is not a private file of this user of "
                             f"{_KEY_BYTES} bytes (mode {stat.filemode(st.st_mode)}); "
                             "remove it and smcde makes a new one")
        return os.read(fd, _KEY_BYTES)
    finally:
        os.close(fd)


def _make_key(path: Path) -> bytes | None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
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
