"""Interrupted runs keep their completed work, and --resume gives the same result."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from smcde.engine.batch import BATCH_METRICS
from smcde.errors import ResumeError
from smcde.studies.montecarlo import montecarlo
from smcde.studies.sampling import parse_vary
from smcde.studies.tune import tune

from ..conftest import short


class Stop(Exception):
    pass


def _stop_after(calls: int):
    seen = [0]

    def progress(done, total):
        seen[0] += 1
        if seen[0] == calls:
            raise KeyboardInterrupt
    return progress


def test_montecarlo_resume_equals_an_uninterrupted_run(tmp_path):
    sc = short("paper-motor-feasible", 1.0, controller__b_hat=23.0)
    dists = [parse_vary("b=uniform(15,30)"), parse_vary("eta=uniform(9,13)")]
    full = montecarlo(sc, dists, 500, rng=4, chunk_size=100)
    partial = tmp_path / "partial"
    with pytest.raises(KeyboardInterrupt):
        montecarlo(sc, dists, 500, rng=4, chunk_size=100, checkpoint_dir=partial,
                   progress=_stop_after(2))
    assert len(list(partial.glob("chunk_*.npz"))) == 2
    resumed = montecarlo(sc, dists, 500, rng=4, chunk_size=100, checkpoint_dir=partial,
                         resume=True)
    for key in BATCH_METRICS:
        np.testing.assert_array_equal(full.batch.metrics[key], resumed.batch.metrics[key])


def test_resume_refuses_other_settings(tmp_path):
    sc = short("paper-motor-feasible", 0.5, controller__b_hat=23.0)
    dists = [parse_vary("b=uniform(15,30)")]
    montecarlo(sc, dists, 50, rng=1, chunk_size=25, checkpoint_dir=tmp_path / "p")
    with pytest.raises(ResumeError, match="other settings .*seed"):
        montecarlo(sc, dists, 50, rng=2, chunk_size=25, checkpoint_dir=tmp_path / "p",
                   resume=True)
    with pytest.raises(ResumeError, match="no partial results"):
        montecarlo(sc, dists, 50, rng=1, checkpoint_dir=tmp_path / "none", resume=True)


def test_tune_resume_equals_an_uninterrupted_run(tmp_path):
    sc = short("paper-motor-feasible", 0.5, controller__b_hat=23.0,
               controller__switching="sat", tune__population=8, tune__generations=6,
               tune__bounds={"c": [2.0, 30.0], "eta": [10.0, 16.0]})
    full = tune(sc)
    with pytest.raises(KeyboardInterrupt):
        tune(sc, checkpoint_dir=tmp_path / "p", progress=_stop_after(3))
    resumed = tune(sc, checkpoint_dir=tmp_path / "p", resume=True)
    np.testing.assert_array_equal(full.history, resumed.history)
    assert full.x == resumed.x and full.nfev == resumed.nfev


def test_sigterm_keeps_partial_results_and_resume_completes(tmp_path, monkeypatch, capsys):
    """SIGTERM right after the first chunk is saved (a deterministic trigger: this process
    signals itself from the save), then --resume completes the run."""
    from smcde.cli import main
    from smcde.runtime.checkpoint import Checkpoint

    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 0.3, controller__b_hat=23.0).to_toml())
    out = tmp_path / "mc"
    args = ["montecarlo", str(path), "--samples", "6000", "--vary", "b=uniform(15,30)",
            "--seed", "9", "--out", str(out), "--threads", "2"]
    save, saved = Checkpoint.save, []

    def save_then_terminate(self, name, data):
        save(self, name, data)
        saved.append(name)
        if len(saved) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(Checkpoint, "save", save_then_terminate)
    assert main(args) == 130
    err = capsys.readouterr().err
    assert "interrupted:" in err and "--resume" in err and str(out / "partial") in err
    assert len(saved) == 1 and len(list((out / "partial").glob("chunk_*.npz"))) == 1
    assert not (out / "variants.csv").exists()
    monkeypatch.setattr(Checkpoint, "save", save)
    assert main([*args, "--resume"]) == 0
    rows = (out / "variants.csv").read_text().splitlines()
    assert len(rows) == 6001
    assert not (out / "partial").exists()
    # the resumed run is the uninterrupted one
    whole = tmp_path / "whole"
    assert main([*args[:-4], "--out", str(whole), "--threads", "2"]) == 0
    assert (whole / "variants.csv").read_text() == (out / "variants.csv").read_text()


def test_resume_refuses_a_nearly_equal_distribution(tmp_path):
    sc = short("paper-motor-feasible", 0.3, controller__b_hat=23.0)
    montecarlo(sc, [parse_vary("b=uniform(100,160)")], 40, rng=1, chunk_size=20,
               checkpoint_dir=tmp_path / "p")
    with pytest.raises(ResumeError, match="other settings .*vary"):
        montecarlo(sc, [parse_vary("b=uniform(100,160.0000001)")], 40, rng=1, chunk_size=20,
                   checkpoint_dir=tmp_path / "p", resume=True)


def test_resume_refuses_chunks_of_another_size(tmp_path):
    from smcde import simulate_batch
    from smcde.runtime.checkpoint import Checkpoint

    sc = short("liu-motor", 0.2)
    variants = {"plant.b": np.linspace(100.0, 160.0, 30)}
    simulate_batch(sc, variants, chunk_size=10,
                   checkpoint=Checkpoint(tmp_path / "p", {"k": 1}, resume=False))
    with pytest.raises(ResumeError, match="another size"):
        simulate_batch(sc, variants, chunk_size=15,
                       checkpoint=Checkpoint(tmp_path / "p", {"k": 1}, resume=True))


def test_sigterm_during_a_long_chunk_is_honoured_at_once(tmp_path):
    """A real SIGTERM while the kernel runs a chunk of about a minute (issue 20: it used to
    be ignored until the chunk ended, 558 s, and the chunk was then lost anyway): the
    process stops within seconds, with exit 130 and the resume hint."""
    import subprocess
    import sys
    import time

    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor", 200.0).to_toml())  # ~0.02 s per variant
    out = tmp_path / "mc"
    proc = subprocess.Popen([sys.executable, "-m", "smcde", "montecarlo", str(path),
                             "--samples", "2000", "--vary", "b=uniform(15,30)",
                             "--out", str(out), "--threads", "1"],
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "partial" / "manifest.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # inside the chunk's compiled call now
    assert proc.poll() is None, proc.stderr.read()
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=30)[1]
    waited = time.monotonic() - sent
    assert proc.returncode == 130, err
    assert "interrupted:" in err and "--resume" in err, err
    assert waited < 10.0, f"SIGTERM took {waited:.1f} s (the chunk is ~40 s of work)"


@pytest.mark.figures
def test_a_figure_matplotlib_cannot_draw_costs_no_computed_run(tmp_path, capsys):
    # before: b in [1e308, 1.7e308] crashed in Matplotlib's tick locator and wrote nothing
    from smcde.cli import main

    out = tmp_path / "mc"
    assert main(["montecarlo", "liu-motor", "--vary", "b=uniform(1e308,1.7e308)",
                 "--samples", "8", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    warned = [line for line in captured.err.splitlines() if line.startswith("warning: ")]
    assert warned and all(" not drawn (" in line for line in warned), captured.err
    failed = {line.split()[1] for line in warned}
    written = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    assert {"variants.csv", "summary.json", "scenario.toml"} <= written
    assert not failed & written and failed | written >= {"histograms.png", "worst_cases.png"}
    assert len((out / "variants.csv").read_text().splitlines()) == 9
    listed = captured.out.split("wrote ")[1]
    assert all(name in listed for name in written) and not any(n in listed for n in failed)
