"""Checkpoints: parts on disk, damaged parts, and when a run may resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smcde.engine.checkpoint import Checkpoint
from smcde.errors import ResumeError, ScenarioError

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
def test_a_damaged_part_loads_as_none(tmp_path, damage):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.ones(3)})
    (tmp_path / "cp" / "chunk_0.npz").write_bytes(damage)
    assert cp.load("chunk_0") is None


def test_a_part_cut_short_loads_as_none(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.arange(1000.0)})
    path = tmp_path / "cp" / "chunk_0.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert cp.load("chunk_0") is None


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


def test_resume_error_is_a_scenario_error():
    assert issubclass(ResumeError, ScenarioError)


def test_not_resuming_clears_old_parts(tmp_path):
    old = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    old.save("chunk_0", {"a": np.ones(2)})
    (tmp_path / "cp" / "stray.txt").write_text("left over")
    fresh = Checkpoint(tmp_path / "cp", {**FINGERPRINT, "seed": 5}, resume=False)
    assert fresh.load("chunk_0") is None
    assert sorted(p.name for p in (tmp_path / "cp").iterdir()) == ["manifest.json"]
    assert json.loads((tmp_path / "cp" / "manifest.json").read_text())["seed"] == 5


def test_remove_deletes_the_folder(tmp_path):
    cp = Checkpoint(tmp_path / "cp", FINGERPRINT, resume=False)
    cp.save("chunk_0", {"a": np.ones(2)})
    cp.remove()
    assert not (tmp_path / "cp").exists()
    cp.remove()  # twice is harmless
