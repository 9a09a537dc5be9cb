"""Writing output files atomically, one file or a whole set of them.

One file: a temporary file in the same folder, then a rename, so the destination
either keeps its old content or gets the complete new one. A set of files
(:func:`output_set`): every file of the set is written under a temporary name
first and the renames happen together at the end, with Ctrl-C and SIGTERM held
back, so an interruption leaves either the old set or the new one. Files of an
earlier run that the new set does not rewrite are removed then, but only files
smcde wrote (listed in the folder's ``.smcde-files.json``); a user's files stay.

Every temporary name starts with :data:`TEMP_PREFIX`, so leftovers of a process
that was killed (SIGKILL) can be recognised and removed by the next run
(:func:`recover`), which also completes a set whose renames had begun.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import signal
import tempfile
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_write_text", "atomic_writer", "atomic_write_with", "output_set",
           "start_run", "recover", "smcde_files", "TEMP_PREFIX", "FILES_MANIFEST",
           "JOURNAL"]

#: Every temporary file smcde creates starts with this.
TEMP_PREFIX = ".smcde-tmp."
#: The list of the files smcde wrote into an output folder, with the run of each.
FILES_MANIFEST = ".smcde-files.json"
#: The renames of a set being committed; present only while (or if killed while) committing.
JOURNAL = ".smcde-commit.json"

#: Folder -> token of the run that holds it (set by :func:`start_run`, under its lock).
_RUNS: dict[str, str] = {}
#: The set being written, if any (see :func:`output_set`).
_STAGE: contextvars.ContextVar[_Stage | None] = contextvars.ContextVar("smcde_stage",
                                                                       default=None)


def _key(folder: str | Path) -> str:
    return os.path.realpath(folder)


def start_run(folder: str | Path) -> str:
    """Mark ``folder`` as written by a new run (its files of earlier runs may go); a token."""
    token = uuid.uuid4().hex
    _RUNS[_key(folder)] = token
    return token


class _Stage:
    def __init__(self, folder: Path):
        self.folder = folder
        self.staged: dict[str, str] = {}  # final name -> temporary name

    def owns(self, path: Path) -> bool:
        return _key(path.parent) == _key(self.folder)


def _umask() -> int:
    """The process umask (reading it means setting it; set it straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp(path: Path, suffix: str = ".tmp") -> str:
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", suffix=suffix,
                               dir=path.parent)
    try:  # mkstemp makes 0600; an output file gets what open() would give: 0666 & ~umask
        os.fchmod(fd, 0o666 & ~_umask())
    finally:
        os.close(fd)
    return tmp


def _finish(path: Path, tmp: str) -> None:
    """Rename ``tmp`` over ``path`` now, or at the end of the current set."""
    stage = _STAGE.get()
    if stage is not None and stage.owns(path):
        old = stage.staged.pop(path.name, None)
        if old is not None:
            with contextlib.suppress(OSError):
                os.unlink(old)
        stage.staged[path.name] = tmp
        return
    os.replace(tmp, path)
    token = _RUNS.get(_key(path.parent))
    if token is not None:
        _record(path.parent, {path.name}, token)


@contextlib.contextmanager
def atomic_writer(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp(path, path.suffix)
    try:
        write(tmp)
        _finish(path, tmp)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def smcde_files(folder: str | Path) -> dict[str, str]:
    """The files smcde wrote into ``folder`` (name -> run token), from its manifest."""
    try:
        data = json.loads((Path(folder) / FILES_MANIFEST).read_text(encoding="utf-8"))
        files = data["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return {str(k): str(v) for k, v in files.items()} if isinstance(files, dict) else {}


def _write_json(path: Path, data: object) -> None:
    tmp = _temp(path)
    try:
        with open(tmp, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=1)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _record(folder: Path, names: set[str], token: str, gone: set[str] = frozenset()) -> None:
    files = smcde_files(folder)
    files.update(dict.fromkeys(names, token))
    for name in gone:
        files.pop(name, None)
    _write_json(folder / FILES_MANIFEST, {"files": dict(sorted(files.items()))})


def _held_signals() -> contextlib.AbstractContextManager:
    """Hold back Ctrl-C and SIGTERM (delivered when the block ends), where possible."""
    if not hasattr(signal, "pthread_sigmask"):
        return contextlib.nullcontext()

    @contextlib.contextmanager
    def held():
        wanted = {signal.SIGINT, signal.SIGTERM}
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, wanted)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return held()


def _apply(folder: Path, journal: dict) -> None:
    """Do the renames and removals of a committed set (again after a kill: idempotent)."""
    for name, tmp in journal["renames"].items():
        source = folder / Path(tmp).name
        if source.exists():
            os.replace(source, folder / name)
    for name in journal["remove"]:
        target = folder / name
        if target.is_file() and not target.is_symlink():
            target.unlink()
    _record(folder, set(journal["renames"]), journal["token"], set(journal["remove"]))
    (folder / JOURNAL).unlink(missing_ok=True)


def _commit(stage: _Stage) -> None:
    folder = stage.folder
    token = _RUNS.get(_key(folder)) or uuid.uuid4().hex
    old = {name for name, run in smcde_files(folder).items()
           if run != token and name not in stage.staged}
    journal = {"token": token, "renames": {n: Path(t).name for n, t in stage.staged.items()},
               "remove": sorted(old)}
    with _held_signals():
        _write_json(folder / JOURNAL, journal)
        stage.staged.clear()  # from here on the set is committed: recover() completes it
        _apply(folder, journal)


@contextlib.contextmanager
def output_set(folder: str | Path) -> Iterator[Path]:
    """Write the files of ``folder`` made inside the block as one set (all or nothing).

    Inside the block, :func:`atomic_writer`, :func:`atomic_write_text` and
    :func:`atomic_write_with` into ``folder`` write temporary files only; at the end
    of the block they are renamed into place together, signals held back, and the
    files smcde wrote there in an earlier run that the set does not rewrite are
    removed. If the block raises (or is interrupted), the temporary files are
    removed and the folder keeps its old set. A set inside a set of the same
    folder joins the outer one.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    outer = _STAGE.get()
    if outer is not None and _key(outer.folder) == _key(folder):
        yield folder
        return
    stage = _Stage(folder)
    reset = _STAGE.set(stage)
    try:
        yield folder
        _STAGE.reset(reset)
        reset = None
        _commit(stage)
    finally:
        if reset is not None:
            _STAGE.reset(reset)
        for tmp in stage.staged.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def recover(folder: str | Path) -> list[str]:
    """Finish or clean what a killed run left in ``folder``; the names handled.

    A set whose renames had begun (its journal is there) is completed; every other
    temporary file (``.smcde-tmp.*``) is removed. Call it only while holding the
    folder's lock: another run's temporary files would go too.
    """
    folder = Path(folder)
    done = []
    journal = folder / JOURNAL
    if journal.is_file():
        try:
            data = json.loads(journal.read_text(encoding="utf-8"))
            _apply(folder, data)
        except (OSError, ValueError, KeyError, TypeError):
            journal.unlink(missing_ok=True)  # written before its renames began: nothing done
        done.append(JOURNAL)
    for path in folder.glob(f"{TEMP_PREFIX}*"):
        if path.is_file() and not path.is_symlink():
            path.unlink(missing_ok=True)
            done.append(path.name)
    return done
