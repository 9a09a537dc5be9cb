"""Checkpoints: parts on disk, damaged or foreign parts, and when a run may resume."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from smcde.errors import FolderError, FolderLockedError, ResumeError, ScenarioError
from smcde.files import TEMP_PREFIX
from smcde.runtime.checkpoint import Checkpoint, identity
from smcde.runtime.lock import FolderLock

FINGERPRINT = {"kind": "montecarlo", "seed": 3, "samples": 100, "vary": ["b=uniform(1, 2)"]}


def test_save_load_round_trip(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    arrays = {"rms": np.array([0.1, np.nan, np.inf]), "success": np.array([True, False, True]),
              "count": np.array(7), "table": np.arange(6.0).reshape(2, 3)}
    cp.save("chunk_0", arrays)
    loaded = cp.load("chunk_0")
    assert set(loaded) == set(arrays)
    for key, value in arrays.items():
        assert loaded[key].dtype == value.dtype and loaded[key].shape == value.shape
        np.testing.assert_array_equal(loaded[key], value)
    assert not list((tmp_path / "cp").glob(".part.*"))  # no temporary file left behind


def test_a_part_is_replaced_by_a_later_save(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("de_state", {"generation": np.array(1)})
    cp.save("de_state", {"generation": np.array(2)})
    assert int(cp.load("de_state")["generation"]) == 2


def test_a_missing_part_loads_as_none(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    assert cp.load("chunk_000000000000") is None


@pytest.mark.parametrize("damage", [b"not a zip file at all", b"", b"PK\x03\x04" + b"\x00" * 40],
                         ids=["garbage", "empty", "truncated-zip"])
def test_a_damaged_part_is_refused_naming_the_file(tmp_path, damage):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.ones(3)})
    (tmp_path / "cp" / "chunk_0.npz").write_bytes(damage)
    with pytest.raises(ResumeError, match=r"chunk_0\.npz: cannot be read .*delete it"):
        cp.load("chunk_0")


def test_a_part_cut_short_is_refused(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.arange(1000.0)})
    path = tmp_path / "cp" / "chunk_0.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ResumeError, match="cannot be read"):
        cp.load("chunk_0")


def test_resume_keeps_the_parts_of_the_same_run(tmp_path):
    Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False).save("chunk_0", {"a": np.ones(2)})
    # a fingerprint is compared as JSON: a tuple and a list are the same run
    again = Checkpoint(tmp_path / "cp", {**FINGERPRINT, "vary": ("b=uniform(1, 2)",)},
                       resume=True)
    np.testing.assert_array_equal(again.load("chunk_0")["a"], [1.0, 1.0])


def test_resume_without_a_manifest_is_refused(tmp_path):
    (tmp_path / "cp").mkdir()
    with pytest.raises(ResumeError, match=r"cannot resume: no partial results in .*cp"):
        Checkpoint(tmp_path / "cp", FINGERPRINT, resume=True)
    with pytest.raises(ResumeError, match="cannot resume"):
        Checkpoint(tmp_path / "missing", FINGERPRINT, resume=True)


@pytest.mark.parametrize(("change", "named"), [({"seed": 4}, "seed"),
                                               ({"samples": 200, "seed": 9}, "samples, seed"),
                                               ({"extra": True}, "extra")],
                         ids=["seed", "two-keys", "new-key"])
def test_resume_with_another_fingerprint_is_refused(tmp_path, change, named):
    Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False).save("chunk_0", {"a": np.ones(2)})
    with pytest.raises(ResumeError, match=rf"cannot resume: .*other settings \({named} differ\)"):
        Checkpoint(tmp_path / "cp", {**FINGERPRINT, **change}, resume=True)
    # the refused resume leaves the parts alone
    assert (tmp_path / "cp" / "chunk_0.npz").is_file()


def test_resume_and_folder_errors_are_their_own_kind_with_exit_status_2():
    from smcde.cli.main import _explain
    from smcde.errors import OutputError, SmcdeError

    assert issubclass(ResumeError, SmcdeError) and not issubclass(ResumeError, ScenarioError)
    assert issubclass(FolderError, OutputError) and not issubclass(FolderError, ScenarioError)
    for exc in (ResumeError("cannot resume: no partial results"),
                FolderError("cp", "is a symbolic link")):
        message, status = _explain(exc)
        assert status == 2 and str(exc) in message


def test_not_resuming_clears_old_parts(tmp_path):
    old = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    old.save("chunk_0", {"a": np.ones(2)})
    (tmp_path / "cp" / f"{TEMP_PREFIX}chunk_1.npz.x").write_bytes(b"left by a kill")
    fresh = Checkpoint(tmp_path / "cp", {**FINGERPRINT, "seed": 5}, resume=False)
    assert fresh.load("chunk_0") is None
    assert sorted(p.name for p in (tmp_path / "cp").iterdir()) == ["manifest.json"]
    saved = json.loads((tmp_path / "cp" / "manifest.json").read_text())
    assert saved["fingerprint"]["seed"] == 5 and saved["identity"] == fresh.identity


def test_remove_deletes_the_folder(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.ones(2)})
    cp.remove()
    assert not (tmp_path / "cp").exists()
    cp.remove()  # twice is harmless


def test_remove_keeps_a_file_smcde_did_not_write(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.ones(2)})
    (tmp_path / "cp" / "notes.txt").write_text("mine")
    cp.remove()
    assert [p.name for p in (tmp_path / "cp").iterdir()] == ["notes.txt"]


# -- integrity: identity and digest of every part (issue 13, point 3) --

def _run(tmp_path, fingerprint=FINGERPRINT, name="cp"):
    cp = Checkpoint(tmp_path / name, fingerprint, resume=False)
    cp.save("chunk_0", {"a": np.arange(4.0), "ok": np.array([True, False, True, True])})
    return tmp_path / name


def test_an_edited_part_is_refused(tmp_path):
    folder = _run(tmp_path)
    with np.load(folder / "chunk_0.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["a"] = arrays["a"] + 1.0  # edited values, identity and digest kept
    np.savez(folder / "chunk_0.npz", **arrays)
    with pytest.raises(ResumeError, match=r"chunk_0\.npz: its content was changed after it was "
                                          r"written, or it was not written by this user's smcde"):
        Checkpoint(folder, FINGERPRINT, resume=True).load("chunk_0")


def test_a_part_of_another_run_is_refused(tmp_path):
    folder = _run(tmp_path)
    other = _run(tmp_path, {**FINGERPRINT, "seed": 1}, name="other")
    shutil.copy(other / "chunk_0.npz", folder / "chunk_0.npz")
    with pytest.raises(ResumeError, match=r"chunk_0\.npz: belongs to another run .*another seed"):
        Checkpoint(folder, FINGERPRINT, resume=True).load("chunk_0")


def test_a_part_without_identity_is_refused(tmp_path):
    folder = _run(tmp_path)
    np.savez(folder / "chunk_0.npz", a=np.arange(4.0))
    with pytest.raises(ResumeError, match="carries no run identity"):
        Checkpoint(folder, FINGERPRINT, resume=True).load("chunk_0")


def test_a_manifest_with_a_changed_seed_is_refused(tmp_path):
    """Editing the seed to match the next run must not make the old chunks usable."""
    folder = _run(tmp_path)
    manifest = folder / "manifest.json"
    saved = json.loads(manifest.read_text())
    saved["fingerprint"]["seed"] = 4
    manifest.write_text(json.dumps(saved))
    changed = {**FINGERPRINT, "seed": 4}
    with pytest.raises(ResumeError, match=r"manifest\.json: was changed after it was written"):
        Checkpoint(folder, changed, resume=True)
    # with its identity made to match too, its seal (of this user's key) does not
    saved["identity"] = identity(saved["fingerprint"])
    manifest.write_text(json.dumps(saved))
    with pytest.raises(ResumeError, match=r"manifest\.json: carries no seal of this user"):
        Checkpoint(folder, changed, resume=True)


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", '{"seed": 3}', "\udcff"],
                         ids=["not-json", "a-list", "old-format", "bad-utf8"])
def test_a_damaged_manifest_is_a_resume_error(tmp_path, text):
    folder = _run(tmp_path)
    (folder / "manifest.json").write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(ResumeError, match=r"cannot resume: .*manifest\.json: "):
        Checkpoint(folder, FINGERPRINT, resume=True)


def test_a_validator_sees_every_part(tmp_path):
    folder = _run(tmp_path)

    def refuse(path, arrays):
        raise ResumeError(f"{path.name}: a = {arrays['a'][0]}")
    with pytest.raises(ResumeError, match=r"chunk_0\.npz: a = 0\.0"):
        Checkpoint(folder, FINGERPRINT, resume=True, validate=refuse).load("chunk_0")


# -- starting afresh removes only smcde's files --

def test_afresh_refuses_a_folder_without_smcdes_manifest(tmp_path):
    user = tmp_path / "cp"
    user.mkdir()
    (user / "thesis.tex").write_text("two years of work")
    with pytest.raises(FolderError, match=r"partial-results folder .*cp: was not made by smcde "
                                          r"\(no manifest\.json\)"):
        Checkpoint(user, FINGERPRINT, resume=False)
    assert (user / "thesis.tex").read_text() == "two years of work"


def test_afresh_refuses_a_foreign_file_beside_smcdes_parts(tmp_path):
    folder = _run(tmp_path)
    (folder / "thesis.tex").write_text("mine")
    (folder / "sub").mkdir()
    with pytest.raises(FolderError, match="holds 'sub', which smcde did not write"):
        Checkpoint(folder, FINGERPRINT, resume=False)
    assert (folder / "chunk_0.npz").is_file() and (folder / "thesis.tex").is_file()


@pytest.mark.parametrize("resume", [False, True], ids=["afresh", "resume"])
def test_a_symlinked_partial_folder_is_refused(tmp_path, resume):
    target = _run(tmp_path, name="elsewhere")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "cp").symlink_to(target, target_is_directory=True)
    with pytest.raises(FolderError, match=r"cp: is a symbolic link"):
        Checkpoint(tmp_path / "out" / "cp", FINGERPRINT, resume=resume)
    assert (target / "chunk_0.npz").is_file()


def test_the_output_folder_is_locked_while_a_checkpoint_is_open(tmp_path):
    with FolderLock(tmp_path / "out"), pytest.raises(FolderLockedError, match=r"PID \d+"):
        Checkpoint(tmp_path / "out" / "partial", FINGERPRINT, resume=False)
    assert not (tmp_path / "out" / "partial").exists()
    cp = Checkpoint(tmp_path / "out" / "partial", FINGERPRINT, resume=False)
    with pytest.raises(FolderLockedError):
        FolderLock(tmp_path / "out").acquire()
    cp.close()
    FolderLock(tmp_path / "out").acquire().release()


def test_no_temporary_file_survives_a_failed_save(tmp_path, monkeypatch):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)

    def fail(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(np, "savez", fail)
    with pytest.raises(OSError, match="disk full"):
        cp.save("chunk_0", {"a": np.ones(2)})
    assert sorted(p.name for p in (tmp_path / "cp").iterdir()) == ["manifest.json"]
