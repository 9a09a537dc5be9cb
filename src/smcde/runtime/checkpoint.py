"""Partial results of long runs on disk, so an interrupted run loses nothing.

A checkpoint is a folder holding ``manifest.json`` (what the run is: scenario,
settings, seed; a resumed run must match it exactly) and numbered parts written
atomically as they complete: chunks of Monte-Carlo variants, or the DE state after
each tuning generation. Resuming loads the parts and continues; the final
result equals that of an uninterrupted run with the same seed.

Integrity: the manifest stores the *identity* of the run, the SHA-256 of its
canonical fingerprint JSON, sealed with this user's key
(:mod:`smcde.files.seal`: an HMAC under a key kept outside the folder), and every
part stores that identity and the seal of the SHA-256 of its own arrays. A digest
alone proves nothing against someone who can recompute it; the seal cannot be
recomputed without the key. On resume a manifest edited after it was written, a
part of another run (another seed, another scenario), a part whose content
changed or whose seal is not this user's are refused with
:class:`~smcde.errors.ResumeError` naming the file and the reason; they are never
used and never silently recomputed (delete the file to compute that part again).
Each part is then checked as data by the caller's ``validate`` (schema, types,
ranges; the Monte-Carlo chunks also recompute a randomly chosen row). The
folder's parent (the run's output folder) is locked for this process
(:func:`smcde.runtime.lock.hold_folder`) from the moment the checkpoint is
opened, so a second run cannot write into it.

Starting afresh removes only what smcde wrote there (the manifest, its parts,
temporary files) and refuses a folder it did not make: a symbolic link, a folder
without smcde's manifest, or one holding anyone else's file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FolderError, ResumeError
from ..files import TEMP_PREFIX, recover, untrusted_reason, via
from ..files.held import via_dir
from ..files.seal import is_sealed, seal
from .lock import hold_folder, release_folder

__all__ = ["Checkpoint", "remove_partial", "identity", "content_digest", "MANIFEST", "FORMAT"]

#: The manifest of a checkpoint folder.
MANIFEST = "manifest.json"
#: The manifest's ``format``: marks a folder as smcde's partial results.
FORMAT = "smcde-checkpoint-3"
#: Entries a part carries besides its arrays.
_IDENTITY, _DIGEST = "__smcde_identity__", "__smcde_seal__"
_PART = re.compile(r"[A-Za-z0-9_]+\.npz")
_DAMAGED = (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError)


def identity(fingerprint: dict[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of a fingerprint: sorted keys, no spaces."""
    text = json.dumps(fingerprint, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def content_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) of named arrays: names, dtypes, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        for item in (key, value.dtype.str, repr(value.shape)):
            digest.update(item.encode("utf-8") + b"\0")
        digest.update(value.tobytes())
    return digest.hexdigest()


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text[:100]}"


class Checkpoint:
    """A folder of partial results.

    Parameters
    ----------
    directory : path
        The folder (created).
    fingerprint : dict
        JSON-ready description of the run; a resumed run must have the same one.
    resume : bool
        Keep and use existing parts (True), or start afresh (False: old parts go).
    validate : callable, optional
        ``validate(path, arrays)`` is called on every part loaded and raises
        :class:`ResumeError` if its content cannot belong to this run (e.g. a DE
        state outside the bounds).

    Raises
    ------
    ResumeError
        ``resume`` with no partial results, with results of other settings, or with a
        manifest that was changed after it was written.
    FolderError
        The folder is a symbolic link or, when starting afresh, not smcde's.
    FolderLockedError
        Another process holds the output folder (the checkpoint folder's parent).
    """

    def __init__(self, directory: str | Path, fingerprint: dict[str, Any], *, resume: bool,
                 validate: Callable[[Path, dict[str, np.ndarray]], None] | None = None):
        self.directory = Path(directory)
        self.fingerprint = json.loads(json.dumps(fingerprint))
        self.identity = identity(self.fingerprint)
        self.validate = validate
        if self.directory.is_symlink():
            raise FolderError(self.directory, "is a symbolic link; smcde keeps partial results "
                                              "only in a folder it made itself",
                              what="partial-results folder")
        self._holding = self.directory.parent
        hold_folder(self._holding)
        if resume:
            saved = self._manifest(for_resume=True)
            if saved["fingerprint"] != self.fingerprint:
                keys = sorted(k for k in set(saved["fingerprint"]) | set(self.fingerprint)
                              if saved["fingerprint"].get(k) != self.fingerprint.get(k))
                raise ResumeError(f"cannot resume: the partial results in {self.directory} "
                                  f"were made with other settings ({', '.join(keys)} "
                                  "differ); start afresh instead")
            recover(self.directory)
        else:
            if os.path.lexists(via(self.directory)):
                self._clear()
            Path(via(self.directory)).mkdir(parents=True, exist_ok=True)
            text = json.dumps({"format": FORMAT, "identity": self.identity,
                               "seal": seal(self.identity),
                               "fingerprint": self.fingerprint}, indent=2)
            self._write(self.directory / MANIFEST, lambda h: h.write(text.encode()))

    def _manifest(self, *, for_resume: bool) -> dict[str, Any]:
        """The saved manifest, checked; ResumeError (resume) or FolderError (afresh)."""
        path = self.directory / MANIFEST

        def refuse(reason: str):
            if for_resume:
                return ResumeError(f"cannot resume: {path}: {reason}")
            return FolderError(self.directory, f"was not made by smcde ({reason}); smcde "
                                               "removes only partial results it wrote: "
                                               "remove it yourself or choose another folder",
                               what="partial-results folder")
        if not os.path.lexists(via(path)):
            if for_resume:
                raise ResumeError(f"cannot resume: no partial results in {self.directory}")
            raise refuse(f"no {MANIFEST}")
        reason = untrusted_reason(path)
        if reason is not None:
            raise refuse(f"{MANIFEST} {reason}")
        try:
            saved = json.loads(Path(via(path)).read_text(encoding="utf-8"))
        except _DAMAGED as exc:
            raise refuse(f"cannot be read ({_short(exc)})") from None
        if not isinstance(saved, dict) or saved.get("format") != FORMAT or \
                not isinstance(saved.get("fingerprint"), dict):
            raise refuse(f"not a manifest of smcde's partial results (expected format "
                         f"{FORMAT!r})")
        if for_resume and saved.get("identity") != identity(saved["fingerprint"]):
            raise refuse("was changed after it was written (its content does not match its "
                         "identity); start afresh instead")
        if for_resume and not is_sealed(saved["identity"], saved.get("seal")):
            raise refuse("carries no seal of this user (written by another user, on another "
                         "machine, or forged); start afresh instead")
        return saved

    def _clear(self) -> None:
        """Remove smcde's files from the folder; refuse a folder that is not smcde's."""
        if not os.path.isdir(via(self.directory)):
            raise FolderError(self.directory, "exists and is not a folder",
                              what="partial-results folder")
        self._manifest(for_resume=False)
        entries = [self.directory / name for name in sorted(os.listdir(via_dir(self.directory)))]
        foreign = [p.name for p in entries
                   if not (_regular(p) and
                           (p.name == MANIFEST or _PART.fullmatch(p.name) or
                            p.name.startswith(TEMP_PREFIX)))]
        if foreign:
            raise FolderError(self.directory, f"holds {foreign[0]!r}, which smcde did not "
                                              "write; smcde removes only its own partial "
                                              "results: move that file away or choose "
                                              "another folder", what="partial-results folder")
        for path in entries:
            if path.name != MANIFEST:
                os.unlink(via(path))
        os.unlink(via(self.directory / MANIFEST))

    def _write(self, path: Path, write: Callable[[Any], object]) -> None:
        fd, name = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.",
                                    dir=via_dir(self.directory))
        tmp = Path(name)
        try:
            with os.fdopen(fd, "wb") as handle:
                write(handle)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, via(path))
        finally:
            tmp.unlink(missing_ok=True)

    def _path(self, name: str) -> Path:
        if not _PART.fullmatch(f"{name}.npz"):
            raise ValueError(f"checkpoint part name {name!r}: expected letters, digits, _")
        return self.directory / f"{name}.npz"

    def save(self, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Write one part atomically, with the run's identity and the seal of its digest."""
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        if _IDENTITY in arrays or _DIGEST in arrays:
            raise ValueError(f"checkpoint part {name!r}: {_IDENTITY} and {_DIGEST} are reserved")
        meta = {_IDENTITY: np.array(self.identity),
                _DIGEST: np.array(self._seal(arrays))}
        self._write(self._path(name), lambda h: np.savez(h, **arrays, **meta))

    def load(self, name: str) -> dict[str, np.ndarray] | None:
        """One part, or None if it was not written.

        Raises
        ------
        ResumeError
            The part cannot be read, belongs to another run, or its content was
            changed after it was written; or ``validate`` refused it.
        """
        path = self._path(name)
        if not os.path.lexists(via(path)):
            return None

        def refuse(reason: str) -> ResumeError:
            return ResumeError(f"cannot resume: {path}: {reason}; delete it to compute it "
                               "again")
        reason = untrusted_reason(path)
        if reason is not None:
            raise refuse(reason)
        try:
            with np.load(via(path), allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except _DAMAGED as exc:
            raise refuse(f"cannot be read ({_short(exc)})") from None
        try:
            saved_identity = str(arrays.pop(_IDENTITY)[()])
            saved_digest = str(arrays.pop(_DIGEST)[()])
        except (KeyError, IndexError, ValueError):
            raise refuse("carries no run identity (not written by this version of smcde's "
                         "checkpoints)") from None
        if saved_identity != self.identity:
            raise refuse(f"belongs to another run (identity {saved_identity[:12]}..., this "
                         f"run's manifest {self.identity[:12]}...: another seed, scenario or "
                         "setting)")
        if not is_sealed({"identity": self.identity, "sha256": content_digest(arrays)},
                         saved_digest):
            raise refuse("its content was changed after it was written, or it was not "
                         "written by this user's smcde (its seal does not match)")
        if self.validate is not None:
            self.validate(path, arrays)
        return arrays

    def _seal(self, arrays: dict[str, np.ndarray]) -> str:
        return seal({"identity": self.identity, "sha256": content_digest(arrays)})

    def close(self) -> None:
        """Release this checkpoint's hold of the output folder (the lock goes with the last)."""
        if self._holding is not None:
            release_folder(self._holding)
            self._holding = None

    def remove(self) -> None:
        """Delete smcde's files and the folder once the final results are written
        (:func:`remove_partial`)."""
        remove_partial(self.directory)


def _regular(path: Path) -> bool:
    """Whether ``path`` is a regular file (not a link), looked at through the held folder."""
    try:
        return stat.S_ISREG(os.lstat(via(path)).st_mode)
    except OSError:
        return False


def remove_partial(directory: str | Path) -> None:
    """Delete a partial-results folder smcde made: only its manifest, parts and temporary
    files go; a symbolic link is left alone, and so is a folder holding anything else
    (with that file)."""
    directory = Path(directory)
    try:
        if os.path.islink(via(directory)) or not os.path.isdir(via(directory)):
            return
        names = os.listdir(via_dir(directory))
    except (FolderError, OSError):  # replaced since it was opened: not smcde's to remove
        return
    for name in names:
        path = directory / name
        if _regular(path) and (
                name == MANIFEST or _PART.fullmatch(name) or name.startswith(TEMP_PREFIX)):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(via(path))
    try:
        os.rmdir(via(directory))
    except OSError:
        pass
