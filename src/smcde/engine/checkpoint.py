"""Partial results of long runs on disk, so an interrupted run loses nothing.

A checkpoint is a folder holding ``manifest.json`` (what the run is: scenario,
settings, seed; a resumed run must match it exactly) and numbered parts written
atomically as they complete: chunks of Monte-Carlo variants, or the DE state after
each tuning generation. Resuming loads the parts and continues; the final
result equals that of an uninterrupted run with the same seed.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ResumeError

__all__ = ["Checkpoint"]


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

    Raises
    ------
    ScenarioError
        ``resume`` with no partial results, or with results of other settings.
    """

    def __init__(self, directory: str | Path, fingerprint: dict[str, Any], *, resume: bool):
        self.directory = Path(directory)
        self.fingerprint = json.loads(json.dumps(fingerprint))
        manifest = self.directory / "manifest.json"
        if resume:
            if not manifest.is_file():
                raise ResumeError(f"cannot resume: no partial results in {self.directory}")
            saved = json.loads(manifest.read_text())
            if saved != self.fingerprint:
                keys = sorted(k for k in set(saved) | set(self.fingerprint)
                              if saved.get(k) != self.fingerprint.get(k))
                raise ResumeError(f"cannot resume: the partial results in {self.directory} "
                                  f"were made with other settings ({', '.join(keys)} "
                                  "differ); start afresh instead")
        else:
            if self.directory.exists():
                shutil.rmtree(self.directory)
            self.directory.mkdir(parents=True)
            self._write(manifest, json.dumps(self.fingerprint, indent=2).encode())

    def _write(self, path: Path, data: bytes) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".part.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def _path(self, name: str) -> Path:
        return self.directory / f"{name}.npz"

    def save(self, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Write one part atomically."""
        fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".part.", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, **arrays)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, self._path(name))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def load(self, name: str) -> dict[str, np.ndarray] | None:
        """One part, or None if it was not written."""
        path = self._path(name)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            return None  # a damaged part (e.g. a crash of the machine): computed again

    def remove(self) -> None:
        """Delete the folder once the final results are written."""
        shutil.rmtree(self.directory, ignore_errors=True)
