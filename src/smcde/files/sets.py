"""Writing a set of output files as one (all or nothing), and finishing what a killed
run left."""

from __future__ import annotations

import contextlib
import os
import signal
import uuid
from collections.abc import Iterator
from pathlib import Path

from .book import (
    JOURNAL,
    TEMP_PREFIX,
    Stage,
    current_stage,
    file_id,
    read_files,
    read_sealed,
    record,
    refuse,
    run_token,
    write_json,
)
from .held import folder_key, via, via_dir
from .seal import plain_name, untrusted_reason

__all__ = ["output_set", "recover"]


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


def _exists(path: Path) -> bool:
    try:
        os.lstat(via(path))
    except FileNotFoundError:
        return False
    return True


def _apply(folder: Path, journal: dict) -> None:
    """Do the renames and removals of a committed set (again after a kill: idempotent).

    A file of an earlier run is removed only if it is still the file smcde wrote
    (same identity as in the list); anything else under that name stays.
    """
    for name, tmp in journal["renames"].items():
        source = folder / tmp
        if _exists(source) and untrusted_reason(source) is None:
            os.replace(via(source), via(folder / name))
    for name, ident in journal["remove"].items():
        if file_id(folder / name) == ident:
            os.unlink(via(folder / name))
    record(folder, set(journal["renames"]), journal["token"], set(journal["remove"]))
    os.unlink(via(folder / JOURNAL))


def _checked_journal(folder: Path, journal: dict) -> dict:
    """The journal if every name in it is a plain name of this folder; else refused."""
    renames, remove = journal.get("renames"), journal.get("remove")
    ok = isinstance(journal.get("token"), str) and isinstance(renames, dict) and \
        isinstance(remove, dict) and \
        all(plain_name(n) and not n.startswith(".smcde") and plain_name(t) and
            isinstance(t, str) and t.startswith(TEMP_PREFIX) for n, t in renames.items()) and \
        all(plain_name(n) and not n.startswith(".smcde") and isinstance(i, list) and
            len(i) == 4 and all(type(v) is int for v in i) for n, i in remove.items())
    if not ok:
        raise refuse(folder, JOURNAL, "names something that is not a file of this folder")
    return journal


def _commit(stage: Stage) -> None:
    folder = stage.folder
    if not stage.record:  # the renames only: no journal, no list, nothing removed
        with _held_signals():
            for name, tmp in stage.staged.items():
                os.replace(tmp, via(folder / name))
            stage.staged.clear()
        return
    token = run_token(folder) or uuid.uuid4().hex
    old = {name: entry.get("id") for name, entry in read_files(folder, strict=False).items()
           if entry["run"] != token and name not in stage.staged}
    journal = {"token": token, "renames": {n: Path(t).name for n, t in stage.staged.items()},
               "remove": dict(sorted(old.items()))}
    with _held_signals():
        write_json(folder / JOURNAL, journal)
        stage.staged.clear()  # from here on the set is committed: recover() completes it
        _apply(folder, journal)


@contextlib.contextmanager
def output_set(folder: str | Path, *, record: bool = True) -> Iterator[Path]:
    """Write the files of ``folder`` made inside the block as one set (all or nothing).

    Inside the block, :func:`atomic_writer`, :func:`atomic_write_text` and
    :func:`atomic_write_with` into ``folder`` write temporary files only; at the end
    of the block they are renamed into place together, signals held back, and the
    files smcde wrote there in an earlier run that the set does not rewrite are
    removed (each only if it is still the file smcde wrote). If the block raises
    (or is interrupted), the temporary files are removed and the folder keeps its
    old set. A set inside a set of the same folder joins the outer one.

    ``record = False`` keeps no bookkeeping in the folder (no file list, no journal:
    for folders whose every file is the user's to copy, such as the C export); the
    renames still happen together with signals held back, but a kill between two of
    them can leave a mix, and files of an earlier run are never removed.
    """
    folder = Path(folder)
    Path(via(folder)).mkdir(parents=True, exist_ok=True)
    outer = current_stage.get()
    if outer is not None and outer.key == folder_key(folder):
        yield folder
        return
    stage = Stage(folder, record=record)
    reset = current_stage.set(stage)
    try:
        yield folder
        current_stage.reset(reset)
        reset = None
        _commit(stage)
    finally:
        if reset is not None:
            current_stage.reset(reset)
        for tmp in stage.staged.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def recover(folder: str | Path) -> list[str]:
    """Finish or clean what a killed run left in ``folder``; the names handled.

    A set whose renames had begun (its sealed journal is there) is completed;
    every other temporary file (``.smcde-tmp.*``) is removed. Call it only while
    holding the folder's lock: another run's temporary files would go too.

    Raises
    ------
    FolderError
        The file list or the journal is not smcde's (a link, another user's file,
        no valid seal, a name outside the folder): refused before anything is
        touched.
    """
    folder = Path(folder)
    read_files(folder, strict=True)
    journal = read_sealed(folder, JOURNAL)
    done = []
    if journal is not None:
        _apply(folder, _checked_journal(folder, journal))
        done.append(JOURNAL)
    with os.scandir(via_dir(folder)) as entries:
        for entry in entries:
            if entry.name.startswith(TEMP_PREFIX) and entry.is_file(follow_symlinks=False):
                os.unlink(via(folder / entry.name))
                done.append(entry.name)
    return done

