"""Writing one output file atomically: a temporary file in the same folder, then a
rename, so the destination keeps its old content or gets the complete new one."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from .book import TEMP_PREFIX, current_stage, record, run_token
from .held import via, via_dir

__all__ = ["atomic_writer", "atomic_write_text", "atomic_write_with"]


def _umask() -> int:
    """The process umask (reading it means setting it; set it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp(path: Path, suffix: str = ".tmp") -> str:
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", suffix=suffix,
                               dir=via_dir(path.parent))
    try:  # mkstemp makes 0600; an output file gets what open() would give: 0666 & ~umask
        os.fchmod(fd, 0o666 & ~_umask())
    finally:
        os.close(fd)
    return tmp


def _finish(path: Path, tmp: str) -> None:
    """Rename ``tmp`` over ``path`` now, or at the end of the current set."""
    stage = current_stage.get()
    if stage is not None and stage.owns(path):
        old = stage.staged.pop(path.name, None)
        if old is not None:
            with contextlib.suppress(OSError):
                os.unlink(old)
        stage.staged[path.name] = tmp
        return
    os.replace(tmp, via(path))
    token = run_token(path.parent)
    if token is not None:
        record(path.parent, {path.name}, token)


def _make_parent(path: Path) -> None:
    Path(via(path.parent)).mkdir(parents=True, exist_ok=True)


@contextlib.contextmanager
def atomic_writer(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it over ``path``."""
    path = Path(path)
    _make_parent(path)
    tmp = _temp(path)
    try:
        with open(tmp, mode, **({"encoding": "utf-8", "newline": ""} if "b" not in mode
                                else {})) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _finish(path, tmp)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_writer(path) as handle:
        handle.write(text)
    return Path(path)


def atomic_write_with(path: str | Path, write: Callable[[str], None]) -> Path:
    """Let ``write(tmp_path)`` produce the file (e.g. ``savefig``), then rename it."""
    path = Path(path)
    _make_parent(path)
    tmp = _temp(path, path.suffix)
    try:
        write(tmp)
        _finish(path, tmp)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path
