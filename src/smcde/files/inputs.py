"""Reading an input file that must be a regular file (a FIFO or a device could block
for ever, or never end)."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

__all__ = ["read_regular"]


def _kind(mode: int) -> str:
    return ("a FIFO" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode) else
            "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def read_regular(path: str | Path, limit: int) -> bytes:
    """Up to ``limit + 1`` bytes of the regular file ``path`` (more means: too large).

    Opened without blocking, then checked with ``fstat`` (no window between the
    check and the read), so a FIFO named as an input is refused at once.

    Raises
    ------
    OSError
        It cannot be opened or read, or it is not a regular file (``errno.EINVAL``,
        its ``strerror`` saying what it is: ``a FIFO, not a regular file``).
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = _kind(mode)
            raise OSError(errno.EINVAL, f"{kind}, not a regular file" if kind.startswith("a ")
                          else kind, str(path))
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)
