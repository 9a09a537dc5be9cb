"""smcde's bookkeeping in an output folder: the list of the files it wrote and the
journal of a set being committed, both sealed (:mod:`smcde.files.seal`).

The file list ``.smcde-files.json`` records, for each file smcde wrote, the run
that wrote it and the file's identity when written (device, inode, size,
modification time). A file of an earlier run is removed only if it is still that
very file: a user's file put in its place, or a name the list never held, stays.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import tempfile
import uuid
from pathlib import Path

from ..errors import FolderError
from .held import folder_key, via, via_dir
from .seal import is_sealed, plain_name, seal, untrusted_reason

__all__ = ["TEMP_PREFIX", "FILES_MANIFEST", "JOURNAL", "start_run", "run_token", "Stage",
           "current_stage", "file_id", "read_files", "smcde_files", "record", "write_json",
           "read_sealed", "refuse"]

#: Every temporary file smcde creates starts with this.
TEMP_PREFIX = ".smcde-tmp."
#: The list of the files smcde wrote into an output folder, with the run of each.
FILES_MANIFEST = ".smcde-files.json"
#: The renames of a set being committed; present only while (or if killed while) committing.
JOURNAL = ".smcde-commit.json"

#: Folder key -> token of the run that holds it (set by :func:`start_run`, under its lock).
_RUNS: dict[str, str] = {}


class Stage:
    """The files of a set being written (see :func:`smcde.files.output_set`)."""

    def __init__(self, folder: Path, *, record: bool = True):
        self.folder = folder
        self.record = record  # False: no file list (an export folder holds its files only)
        self.key = folder_key(folder)
        self.staged: dict[str, str] = {}  # final name -> temporary path

    def owns(self, path: Path) -> bool:
        return folder_key(path.parent) == self.key


#: The set being written, if any.
current_stage: contextvars.ContextVar[Stage | None] = contextvars.ContextVar(
    "smcde_stage", default=None)


def start_run(folder: str | Path) -> str:
    """Mark ``folder`` as written by a new run (its files of earlier runs may go); a token."""
    token = uuid.uuid4().hex
    _RUNS[folder_key(folder)] = token
    return token


def run_token(folder: str | Path) -> str | None:
    """The token of the run that holds ``folder`` in this process, if any."""
    return _RUNS.get(folder_key(folder))


def file_id(path: str | Path) -> list[int] | None:
    """Device, inode, size and modification time (ns) of a regular file; None otherwise."""
    if untrusted_reason(path) is not None:
        return None
    try:
        st = os.lstat(via(path))
    except OSError:
        return None
    return [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns]


def refuse(folder: Path, name: str, reason: str) -> FolderError:
    """The one-line refusal of a bookkeeping file smcde did not write."""
    return FolderError(folder, f"{name} {reason}; smcde acts only on bookkeeping it wrote "
                               "itself, so it touched nothing: remove that file (your other "
                               "files stay) or choose another folder", what="output folder")


def read_sealed(folder: Path, name: str) -> dict | None:
    """A sealed bookkeeping file of ``folder`` (its content without the seal), or None
    if absent.

    Raises
    ------
    FolderError
        It is not a regular file of this user with one name, cannot be read, or its
        seal is not this user's (it was not written by smcde, or was edited).
    """
    path = folder / name
    try:
        os.lstat(via(path))
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise refuse(folder, name, f"cannot be examined ({exc.strerror})") from None
    reason = untrusted_reason(path)
    if reason is not None:
        raise refuse(folder, name, reason)
    try:
        with open(via(path), encoding="utf-8") as handle:
            data = json.load(handle)
    except (OSError, ValueError) as exc:
        raise refuse(folder, name, f"cannot be read ({type(exc).__name__})") from None
    if not isinstance(data, dict) or not is_sealed(data.get("content"), data.get("seal")):
        raise refuse(folder, name, "carries no seal of this user (not written by smcde "
                                   "here, or edited since)")
    content = data["content"]
    if not isinstance(content, dict):
        raise refuse(folder, name, "holds no table")
    return content


def read_files(folder: str | Path, *, strict: bool = True) -> dict[str, dict]:
    """The entries of the file list: name -> ``{"run": token, "id": [...]}``.

    With ``strict`` a list smcde cannot trust raises :class:`FolderError`;
    otherwise it counts as empty (nothing it names is removed).
    """
    folder = Path(folder)
    try:
        content = read_sealed(folder, FILES_MANIFEST)
        files = {} if content is None else content.get("files")
        if not isinstance(files, dict) or not all(
                plain_name(k) and isinstance(v, dict) and isinstance(v.get("run"), str)
                for k, v in files.items()):
            raise refuse(folder, FILES_MANIFEST, "is not a list of file names of this folder")
    except FolderError:
        if strict:
            raise
        return {}
    return files


def smcde_files(folder: str | Path) -> dict[str, str]:
    """The files smcde wrote into ``folder`` (name -> run token), from its trusted list."""
    return {name: entry["run"] for name, entry in read_files(folder, strict=False).items()}


def write_json(path: Path, data: object, *, sealed: bool = True) -> None:
    """Write bookkeeping atomically (temporary file, fsync, rename), sealed."""
    payload = {"content": data, "seal": seal(data)} if sealed else data
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", dir=via_dir(path.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(payload, handle, indent=1)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, via(path))
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def record(folder: Path, names: set[str], token: str, gone: set[str] = frozenset()) -> None:
    """Add ``names`` (as written now by run ``token``) to the list, drop ``gone``."""
    files = read_files(folder, strict=False)
    for name in names:
        ident = file_id(folder / name)
        if ident is not None:
            files[name] = {"run": token, "id": ident}
    for name in gone:
        files.pop(name, None)
    write_json(folder / FILES_MANIFEST, {"files": dict(sorted(files.items()))})
