"""Saved Monte-Carlo chunks are checked as data before they are used (issue 20, point 3).

A digest proves nothing against someone who can recompute it: the seal needs this
user's key, and past the seal the chunk's content is checked (schema, types,
ranges, consistency) and one row, chosen at random, is run again.
"""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.engine.batch import load_batch_chunk as load_chunk
from smcde.engine.variants import BATCH_METRICS, FLAGS, prepare_batch, run_chunk
from smcde.errors import ResumeError
from smcde.runtime.checkpoint import Checkpoint, content_digest
from smcde.runtime.chunks import chunk_name
from smcde.runtime.lock import release_folder

from ..conftest import short

ROWS = 5
FINGERPRINT = {"kind": "montecarlo", "seed": 1}


@pytest.fixture
def saved(tmp_path):
    """A prepared batch of ROWS variants and its chunk saved in a checkpoint."""
    problem = smcde.resolve(short("paper-motor-feasible", 1.0))
    prep = prepare_batch(problem, {"plant.b": np.linspace(20.0, 30.0, ROWS)})
    part = run_chunk(prep.shared, prep.variants, prep.disturbance_bound)
    folder = tmp_path / "out" / "partial"
    Checkpoint(folder, FINGERPRINT, resume=False).save(chunk_name(0), part)
    yield prep, part, folder
    release_folder(tmp_path / "out", all_holds=True)


def _load(prep, folder):
    return load_chunk(Checkpoint(folder, FINGERPRINT, resume=True), prep, 0, ROWS)


def _resealed(folder, change):
    """Change the chunk and seal it again with this user's key (past the seal)."""
    cp = Checkpoint(folder, FINGERPRINT, resume=True)
    part = cp.load(chunk_name(0))
    change(part)
    cp.save(chunk_name(0), part)


def test_an_intact_chunk_is_used_as_saved(saved):
    prep, part, folder = saved
    loaded = _load(prep, folder)
    for key in BATCH_METRICS:
        assert np.array_equal(loaded[key], part[key], equal_nan=key not in FLAGS), key


def test_a_digest_recomputed_without_the_key_is_refused(saved):
    prep, _, folder = saved
    path = folder / f"{chunk_name(0)}.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["success"] = np.ones(ROWS, bool)
    plain = {k: v for k, v in arrays.items() if not k.startswith("__smcde")}
    arrays["__smcde_seal__"] = np.array(content_digest(plain))  # what an attacker can do
    np.savez(path, **arrays)
    with pytest.raises(ResumeError, match="its seal does not match"):
        _load(prep, folder)


def _set(key, row, value):
    return lambda part: part[key].__setitem__(row, value)


@pytest.mark.parametrize(("change", "message"), [
    (_set("rms_tracking_error", 1, np.nan), r"rms_tracking_error = nan in row 1, outside"),
    (_set("max_abs_tracking_error", 0, -1.0), r"max_abs_tracking_error = -1.0 in row 0"),
    (_set("saturated_fraction", 2, 7.0), r"saturated_fraction = 7.0 in row 2, outside"),
    (lambda p: p.pop("success"), r"it lacks success"),
    (lambda p: p.__setitem__("extra", np.zeros(ROWS)), r"it holds extra, which is no batch"),
    (lambda p: p.__setitem__("success", p["success"].astype(float)),
     r"success has shape \(5,\) and type float64, expected \(5,\) and bool"),
    (lambda p: p.__setitem__("diverged", np.ones(ROWS, bool)), r"row 0 has .*"),
    (_set("time_to_accuracy", 0, np.nan),
     r"row 0 has time_to_accuracy and settled in disagreement"),
], ids=["nan-error", "negative-error", "700-percent-saturated", "missing-key", "extra-key",
        "flag-as-float", "diverged-but-settled", "settled-without-time"])
def test_a_sealed_chunk_that_cannot_be_metrics_is_refused(saved, change, message):
    prep, part, folder = saved
    assert part["settled"].all()  # the consistency cases below rely on it
    _resealed(folder, change)
    with pytest.raises(ResumeError, match=r"cannot resume: the saved chunk at row 0 in .* "
                                          r"cannot be metrics of this run: " + message):
        _load(prep, folder)


def test_plausible_but_wrong_metrics_are_caught_by_running_a_row_again(saved):
    prep, _, folder = saved
    _resealed(folder, lambda p: p.__setitem__("rms_tracking_error",
                                              p["rms_tracking_error"] * 0.5))
    with pytest.raises(ResumeError, match=r"row \d run again gives other rms_tracking_error "
                                          r"than saved"):
        _load(prep, folder)
