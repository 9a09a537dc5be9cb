"""Monte-Carlo studies, end to end on short scenarios."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from smcde.cli import main
from smcde.errors import ResumeError
from smcde.studies.montecarlo import montecarlo, read_variants_csv
from smcde.studies.sampling import parse_vary

from ..conftest import short


def test_montecarlo_is_deterministic_and_counts_successes():
    sc = short("paper-motor-feasible", 4.0, controller__b_hat=23.0)
    dists = [parse_vary("b=uniform(15,30)")]
    a = montecarlo(sc, dists, 60, rng=5)
    b = montecarlo(sc, dists, 60, rng=5)
    np.testing.assert_array_equal(a.batch.variants["plant.b"], b.batch.variants["plant.b"])
    m = a.batch.metrics
    assert a.success_rate == pytest.approx(np.mean(m["max_abs_tracking_error_second_half"]
                                                   <= sc.reference.mu))
    # with b_hat fixed at 23, plants with b well below 23 lose authority: fewer successes
    low = a.batch.variants["plant.b"] < 18
    assert m["success"][~low].mean() > m["success"][low].mean()
    assert set(a.quantiles()["rms_tracking_error"]) == {"q05", "q25", "q50", "q75", "q95"}


def test_cli_montecarlo_end_to_end(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 2.0).to_toml())
    out = tmp_path / "mc"
    assert main(["montecarlo", str(path), "--samples", "50", "--vary", "b=uniform(15,30)",
                 "--vary", "u_max=normal(0.5,0.02)", "--seed", "2", "--out", str(out)]) == 0
    assert "success rate" in capsys.readouterr().out
    rows = (out / "variants.csv").read_text().splitlines()
    assert len(rows) == 51 and rows[0].startswith("variant,plant.b,plant.u_max,")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 50 and 0 <= summary["success_rate"] <= 1
    assert (out / "histograms.png").exists() and (out / "worst_cases.png").exists()


# -- partial results are this run's, intact, or refused (issue 13, point 3) --

def _interrupted(tmp_path, seed=1, name="p"):
    """A 40-variant study stopped after its first chunk of 20; its partial folder."""
    def stop(done, total):
        raise KeyboardInterrupt
    sc = short("paper-motor-feasible", 0.2, controller__b_hat=23.0)
    dists = [parse_vary("b=uniform(15,30)")]
    with pytest.raises(KeyboardInterrupt):
        montecarlo(sc, dists, 40, rng=seed, chunk_size=20, checkpoint_dir=tmp_path / name,
                   progress=stop)
    assert len(list((tmp_path / name).glob("chunk_*.npz"))) == 1
    return sc, dists, tmp_path / name


def _resume(sc, dists, partial, seed=1):
    return montecarlo(sc, dists, 40, rng=seed, chunk_size=20, checkpoint_dir=partial,
                      resume=True)


def test_an_edited_chunk_is_refused(tmp_path):
    sc, dists, partial = _interrupted(tmp_path)
    (chunk,) = partial.glob("chunk_*.npz")
    with np.load(chunk) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["success"] = np.ones_like(arrays["success"])  # a better success rate, by hand
    np.savez(chunk, **arrays)
    with pytest.raises(ResumeError, match=rf"{chunk.name}: its content was changed after it "
                                          "was written"):
        _resume(sc, dists, partial)


def test_a_chunk_of_another_seed_is_refused(tmp_path):
    """The attack: seed-1 metrics beside seed-2 parameters; now refused, never mixed."""
    sc, dists, partial = _interrupted(tmp_path, seed=2)
    _, _, other = _interrupted(tmp_path, seed=1, name="other")
    (chunk,) = other.glob("chunk_*.npz")
    shutil.copy(chunk, partial / chunk.name)
    with pytest.raises(ResumeError, match=rf"{chunk.name}: belongs to another run"):
        _resume(sc, dists, partial, seed=2)


def test_a_manifest_with_a_changed_seed_is_refused(tmp_path):
    sc, dists, partial = _interrupted(tmp_path, seed=1)
    manifest = partial / "manifest.json"
    saved = json.loads(manifest.read_text())
    saved["fingerprint"]["seed"] = 2
    manifest.write_text(json.dumps(saved))
    with pytest.raises(ResumeError, match=r"manifest\.json: was changed after it was written"):
        _resume(sc, dists, partial, seed=2)


def test_resuming_an_intact_run_still_works(tmp_path):
    sc, dists, partial = _interrupted(tmp_path)
    resumed = _resume(sc, dists, partial)
    full = montecarlo(sc, dists, 40, rng=1, chunk_size=20)
    np.testing.assert_array_equal(resumed.batch.metrics["rms_tracking_error"],
                                  full.batch.metrics["rms_tracking_error"])


def test_each_quantile_says_how_many_variants_it_covers(tmp_path, capsys):
    """Issue 19 point 5: settling-time quantiles over the variants that settled, said."""
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 2.0, controller__b_hat=23.0).to_toml())
    out = tmp_path / "mc"
    assert main(["montecarlo", str(path), "--samples", "40", "--vary", "b=uniform(8,30)",
                 "--seed", "3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    col = read_variants_csv(out / "variants.csv")
    live = ~col["diverged"]
    settled = int(np.sum(live & np.isfinite(col["time_to_accuracy"])))
    assert 0 < settled < 40  # the case of the issue: quantiles over part of the variants
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quantile_variants"]["time_to_accuracy"] == settled
    assert summary["quantile_variants"]["rms_tracking_error"] == int(live.sum())
    never = int(np.sum(live & np.isnan(col["time_to_accuracy"])))
    assert re.search(rf"time_to_accuracy +{settled} of 40, {never} never within mu: q05 ",
                     printed)
    assert re.search(rf"rms_tracking_error +{int(live.sum())} of 40: q05 ", printed)
    q = summary["quantiles"]["time_to_accuracy"]
    assert q["q50"] == pytest.approx(np.quantile(col["time_to_accuracy"][
        live & np.isfinite(col["time_to_accuracy"])], 0.5), rel=1e-9)


def test_flags_in_variants_csv_are_true_or_false_and_read_back(tmp_path):
    """Issue 28 point 6: diverged, success, ... as true / false (were 0.0 / 1.0), numbers
    as before (bit for bit), and both read back (read_variants_csv, pandas)."""
    import pandas as pd

    result = montecarlo(short("paper-motor-feasible", 0.3, controller__b_hat=23.0),
                        [parse_vary("b=uniform(8,30)")], 12, rng=5)
    path = result.write_csv(tmp_path / "variants.csv")
    header, *rows = path.read_text().splitlines()
    names = header.split(",")
    flags = [n for n in names if result.batch.columns().get(n, np.zeros(1)).dtype == bool]
    assert {"diverged", "success", "settled"} <= set(flags)
    for row in rows:
        cells = dict(zip(names, row.split(",")))
        assert all(cells[f] in ("true", "false") for f in flags)
        assert all(cells[n] not in ("true", "false") for n in names if n not in flags)
    back = read_variants_csv(path)
    for name, values in result.batch.columns().items():
        if values.dtype == bool:
            np.testing.assert_array_equal(back[name], values)
            assert back[name].dtype == bool
        else:
            np.testing.assert_array_equal(back[name].view(np.uint64),
                                          np.asarray(values, float).view(np.uint64))
    frame = pd.read_csv(path)
    assert frame["diverged"].dtype == bool and frame["success"].dtype == bool


def test_a_bad_cell_in_variants_csv_is_a_one_line_error(tmp_path):
    from smcde.errors import DataError

    path = tmp_path / "v.csv"
    path.write_text("variant,diverged\n0.0,maybe\n")
    with pytest.raises(DataError, match=r"'maybe' is neither a number nor true/false"):
        read_variants_csv(path)
