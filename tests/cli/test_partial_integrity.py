"""Partial results through the CLI: one run per --out, no foreign folder removed, no mix.

The attacks of issue 13 (item 3 and 6) as commands: a second run on a folder in
use, ``--force`` on a ``--out/partial`` that is a user's folder or a symbolic
link, and ``--resume`` on partial results that are not the run's.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from smcde.cli import main
from smcde.files import TEMP_PREFIX
from smcde.runtime.lock import FolderLock

from ..conftest import short


@pytest.fixture
def scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 0.2, controller__b_hat=23.0).to_toml())
    return path


def _montecarlo(path, out, *extra):
    return main(["montecarlo", str(path), "--samples", "20", "--vary", "b=uniform(15,30)",
                 "--seed", "1", "--out", str(out), "--threads", "1", *extra])


def _one_line(err):
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_a_second_run_on_a_folder_in_use_is_refused(tmp_path, scenario_file, capsys):
    out = tmp_path / "mc"
    with FolderLock(out):  # the first run, as another process holds it
        assert _montecarlo(scenario_file, out, "--force") == 2
        err = _one_line(capsys.readouterr().err)
        assert err.startswith(f"error: output folder {out}: in use by another smcde run "
                              f"(PID {os.getpid()})"), err
        assert not (out / "partial").exists() and not (out / "variants.csv").exists()


def test_force_refuses_a_partial_folder_smcde_did_not_make(tmp_path, scenario_file, capsys):
    out = tmp_path / "mc"
    (out / "partial").mkdir(parents=True)
    (out / "partial" / "thesis.tex").write_text("two years of work")
    assert _montecarlo(scenario_file, out, "--force") == 2
    err = _one_line(capsys.readouterr().err)
    assert f"partial-results folder {out / 'partial'}: was not made by smcde" in err, err
    assert (out / "partial" / "thesis.tex").read_text() == "two years of work"


@pytest.mark.parametrize("flag", ["--force", "--resume"])
def test_a_symlinked_partial_folder_is_refused(tmp_path, scenario_file, capsys, flag):
    target = tmp_path / "precious"
    target.mkdir()
    (target / "data.csv").write_text("1,2,3")
    out = tmp_path / "mc"
    out.mkdir()
    (out / "partial").symlink_to(target, target_is_directory=True)
    assert _montecarlo(scenario_file, out, flag) == 2
    err = _one_line(capsys.readouterr().err)
    assert f"{out / 'partial'}: is a symbolic link" in err, err
    assert (target / "data.csv").read_text() == "1,2,3"


def test_resume_with_an_edited_chunk_is_refused(tmp_path, scenario_file, capsys, monkeypatch):
    from smcde.cli import studies

    out = tmp_path / "mc"
    monkeypatch.setattr(studies, "terminal_progress", lambda what: _interrupt)
    assert _montecarlo(scenario_file, out, "--samples", "40") == 130
    monkeypatch.undo()
    (chunk,) = (out / "partial").glob("chunk_*.npz")
    with np.load(chunk) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["rms_tracking_error"] = arrays["rms_tracking_error"] * 0.5
    np.savez(chunk, **arrays)
    capsys.readouterr()
    assert _montecarlo(scenario_file, out, "--samples", "40", "--resume") == 2
    err = _one_line(capsys.readouterr().err)
    assert f"{chunk}: its content was changed after it was written" in err, err
    assert not (out / "variants.csv").exists()


def _interrupt(done, total):
    raise KeyboardInterrupt


def test_a_finished_run_leaves_no_temporary_file(tmp_path, scenario_file, monkeypatch):
    from smcde.cli import studies

    monkeypatch.setattr(studies, "write_montecarlo_figures", lambda result, out: [])  # speed
    out = tmp_path / "mc"
    (out).mkdir()
    (out / f"{TEMP_PREFIX}histograms.png.k1.png").write_bytes(b"left by a SIGKILL")
    assert _montecarlo(scenario_file, out, "--force") == 0
    assert not list(out.rglob(f"{TEMP_PREFIX}*")) and not (out / "partial").exists()
    assert (out / "variants.csv").is_file()
