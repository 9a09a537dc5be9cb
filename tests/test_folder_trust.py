"""Nothing found in an output folder is trusted (issue 20, point 1).

The attacks as a user meets them: forged bookkeeping (``.smcde-commit.json``,
``.smcde-files.json``) that names files outside ``--out`` or a user's own file,
the lock's name taken by a link, a hard link, a FIFO or a folder, and ``--out``
swapped for a symbolic link while a run writes. Each is refused with one line
and touches nothing, or (the swap) cannot redirect the outputs.
"""

from __future__ import annotations

import functools
import json
import os

import pytest

import smcde
from smcde.cli import main
from smcde.errors import FolderError
from smcde.files import (
    FILES_MANIFEST,
    JOURNAL,
    TEMP_PREFIX,
    output_set,
    recover,
    smcde_files,
    start_run,
)
from smcde.files import atomic_write_text as write
from smcde.files.book import write_json
from smcde.reports.outputs import prepare_out_dir, write_simulation
from smcde.runtime.lock import LOCK_NAME, FolderLock, release_folder

from .conftest import short


@pytest.fixture
def scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor", 0.05).to_toml())
    return path


def _simulate(path, out, *extra):
    return main(["simulate", str(path), "--out", str(out), "--no-trajectory", *extra])


def _one_line(err):
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture
def victims(tmp_path):
    """A user's files outside --out and inside it, with their contents."""
    outside = tmp_path / "thesis.tex"
    outside.write_text("two years of work")
    return {outside: "two years of work"}


def _untouched(files):
    for path, text in files.items():
        assert path.is_file() and path.read_text() == text, path


@pytest.mark.parametrize("journal", [
    {"token": "x", "renames": {"../thesis.tex": f"{TEMP_PREFIX}a"}, "remove": []},
    {"token": "x", "renames": {}, "remove": ["../thesis.tex"]},
    {"content": {"token": "x", "renames": {}, "remove": {"../thesis.tex": [0, 0, 0, 0]}},
     "seal": "0" * 64},
], ids=["rename-over-outside", "remove-outside", "forged-seal"])
def test_a_forged_commit_journal_is_refused_and_nothing_is_touched(
        tmp_path, scenario_file, victims, capsys, journal):
    out = tmp_path / "out"
    out.mkdir()
    (out / f"{TEMP_PREFIX}a").write_text("attacker's content")
    (out / JOURNAL).write_text(json.dumps(journal))
    assert _simulate(scenario_file, out) == 2  # no --force needed: bookkeeping is not a file
    err = _one_line(capsys.readouterr().err)
    assert f"output folder {out}: {JOURNAL} carries no seal of this user" in err, err
    _untouched(victims)
    assert sorted(p.name for p in out.iterdir()) == sorted([JOURNAL, f"{TEMP_PREFIX}a"])


def test_a_sealed_journal_naming_a_file_outside_is_still_refused(tmp_path, victims):
    """Names are checked even under a valid seal: only plain names of the folder act."""
    out = tmp_path / "out"
    out.mkdir()
    write_json(out / JOURNAL, {"token": "x", "renames": {}, "remove": {
        str(tmp_path / "thesis.tex"): [0, 0, 0, 0]}})
    with pytest.raises(FolderError, match="names something that is not a file of this"):
        recover(out)
    _untouched(victims)


@pytest.mark.parametrize("listed", ["../thesis.tex", "notes.txt"])
def test_a_forged_file_list_deletes_nothing(tmp_path, scenario_file, victims, capsys, listed):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    victims = {**victims, out / "notes.txt": "mine"}
    (out / FILES_MANIFEST).write_text(json.dumps({"files": {listed: "old-run"}}))
    assert _simulate(scenario_file, out, "--force") == 2
    err = _one_line(capsys.readouterr().err)
    assert f"{FILES_MANIFEST} carries no seal of this user" in err, err
    _untouched(victims)


@pytest.mark.parametrize("replaced", [False, True], ids=["smcde's-file-goes",
                                                         "user's-file-stays"])
def test_only_the_very_file_smcde_wrote_is_removed(tmp_path, replaced):
    """A file of an earlier run that the new set does not write again goes, but only
    while it is still the file smcde wrote: a user's file put in its place stays."""
    out = tmp_path / "out"
    prepare_out_dir(out)
    try:
        with output_set(out):
            write(out / "a.txt", "1")
            write(out / "b.txt", "1")
        assert set(smcde_files(out)) == {"a.txt", "b.txt"}
        if replaced:
            (out / "b.txt").unlink()
            (out / "b.txt").write_text("my own measurements")
        start_run(out)  # the next run of the folder
        with output_set(out):
            write(out / "a.txt", "2")
        left = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
        assert left == (["a.txt", "b.txt"] if replaced else ["a.txt"])
        if replaced:
            assert (out / "b.txt").read_text() == "my own measurements"
        assert set(smcde_files(out)) == {"a.txt"}
    finally:
        release_folder(out, all_holds=True)


def _lock_as(kind, out, target):
    path = out / LOCK_NAME
    if kind == "symlink":
        os.symlink(target, path)
    elif kind == "hardlink":
        os.link(target, path)
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()


@pytest.mark.parametrize("kind", ["symlink", "hardlink", "fifo", "folder"])
def test_the_lock_is_never_written_through(tmp_path, scenario_file, victims, capsys, kind):
    out = tmp_path / "out"
    out.mkdir()
    _lock_as(kind, out, tmp_path / "thesis.tex")
    assert _simulate(scenario_file, out) == 2
    err = _one_line(capsys.readouterr().err)
    assert f"output folder {out}: {LOCK_NAME} " in err and "never writes through it" in err, err
    _untouched(victims)
    assert not (out / "metrics.json").exists()


def test_a_folder_swapped_mid_run_cannot_redirect_the_outputs(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    result = smcde.simulate(short("paper-motor", 0.05))
    prepare_out_dir(out)
    try:
        os.rename(out, tmp_path / "out.moved")  # the swap, after the folder was opened
        os.symlink(elsewhere, out)
        write_simulation(result, smcde.compute_metrics(result), out, figures=False)
    finally:
        release_folder(out, all_holds=True)
    assert not list(elsewhere.iterdir())
    moved = tmp_path / "out.moved"
    assert (moved / "metrics.json").is_file() and (moved / "trajectory.csv").is_file()
    assert not (moved / LOCK_NAME).exists()  # released through the descriptor too


def test_the_lock_refuses_before_writing_a_byte(tmp_path):
    target = tmp_path / "victim"
    target.write_text("keep")
    (tmp_path / "out").mkdir()
    os.symlink(target, tmp_path / "out" / LOCK_NAME)
    with pytest.raises(FolderError, match="is a symbolic link"):
        FolderLock(tmp_path / "out").acquire()
    assert target.read_text() == "keep"


def test_a_folder_made_by_its_lock_is_held_once_and_released(tmp_path):
    from smcde.runtime.lock import hold_folder

    out = tmp_path / "new" / "out"  # does not exist yet
    first = hold_folder(out)
    assert hold_folder(out) is first  # the second hold counts, it does not lock again
    release_folder(out)
    assert (out / LOCK_NAME).is_file()
    release_folder(out)
    assert not (out / LOCK_NAME).exists()


def test_no_bookkeeping_is_left_in_an_export_folder_or_after_a_command(tmp_path):
    """Issue 22: hidden .smcde.lock and .smcde-files.json were left in every folder, the
    C export's included. The lock goes at the end of a command (the exit handler,
    called here as the interpreter would), the export folder holds its C files only."""
    from smcde.runtime import lock

    c_out, sim_out = tmp_path / "c", tmp_path / "sim"
    assert main(["export", "c", "liu-motor", "--out", str(c_out), "--no-check"]) == 0
    assert main(["simulate", "liu-motor", "--out", str(sim_out), "--no-trajectory"]) == 0
    assert (sim_out / LOCK_NAME).is_file()  # held until the process ends
    lock._release_all()  # what atexit runs at a normal exit
    assert sorted(p.name for p in c_out.iterdir()) == ["smcde_controller.c",
                                                      "smcde_controller.h"]
    assert not (sim_out / LOCK_NAME).exists() and (sim_out / FILES_MANIFEST).is_file()


# -- every folder below --out is pinned: a swap mid-run is refused (issue 31, point 1) --

def _swap(folder, victim):
    """The attack: ``mv out/partial out/p2; ln -s $PWD/victim out/partial``."""
    os.rename(folder, folder.with_name(folder.name + ".moved"))
    os.symlink(victim, folder)


def _swapping(folder, victim, at=1):
    """A progress callback that swaps ``folder`` at its ``at``-th call."""
    calls = []

    def progress(done, total):
        calls.append(done)
        if len(calls) == at:
            _swap(folder, victim)
    return progress, calls


def test_montecarlo_partial_swapped_mid_run_is_refused_from_the_cli(tmp_path, capsys,
                                                                    monkeypatch):
    from smcde.cli import studies

    path = tmp_path / "s.toml"
    path.write_text(short("paper-motor-feasible", 0.1).to_toml())
    out, victim = tmp_path / "out", tmp_path / "victim"
    victim.mkdir()
    progress, calls = _swapping(out / "partial", victim)
    monkeypatch.setattr(studies, "terminal_progress", lambda what: progress)
    monkeypatch.setattr(studies, "montecarlo",
                        functools.partial(studies.montecarlo, chunk_size=100))
    code = main(["montecarlo", str(path), "--samples", "300", "--vary", "b=uniform(15,30)",
                 "--threads", "1", "--out", str(out)])
    err = _one_line(capsys.readouterr().err)
    assert code == 2 and calls, (code, calls)
    assert f"output folder {out / 'partial'}: was replaced while smcde was writing into it " \
           "(it is now a symbolic link)" in err, err
    assert not list(victim.iterdir())  # nothing landed in the link's target
    assert (out / "partial.moved" / "manifest.json").is_file()  # what was written is there
    assert not (out / "summary.json").exists()


def test_tune_partial_swapped_mid_run_is_refused(tmp_path):
    from smcde.studies.tune import tune

    out, victim = tmp_path / "out", tmp_path / "victim"
    victim.mkdir()
    sc = short("paper-motor-feasible", 0.2, controller__b_hat=23.0, controller__switching="sat",
               tune__population=6, tune__generations=4,
               tune__bounds={"eta": [10.0, 20.0]})
    progress, calls = _swapping(out / "partial", victim)
    try:
        with pytest.raises(FolderError, match=r"partial: was replaced while smcde was writing "
                                              r"into it \(it is now a symbolic link\)"):
            tune(sc, checkpoint_dir=out / "partial", progress=progress)
    finally:
        release_folder(out, all_holds=True)
    assert len(calls) == 1 and not list(victim.iterdir())
    assert (out / "partial.moved" / "manifest.json").is_file()


def test_a_study_folder_swapped_between_writes_is_refused(tmp_path):
    """The per-variant folders (``reproduce`` writes ``out/compensation``, ``out/<name>``):
    a swap between two writes of a compensation study is refused; a folder that was
    removed is made afresh, a folder that is a link from the start is refused."""
    from smcde.reports.compensation_report import write_compensation_study
    from smcde.studies.compensation import compare_compensation

    study = compare_compensation(short("paper-motor", 0.05))
    out, victim = tmp_path / "out", tmp_path / "victim"
    victim.mkdir()
    prepare_out_dir(out)
    try:
        write_compensation_study(study, out / "compensation", figures=False)
        _swap(out / "compensation", victim)
        with pytest.raises(FolderError, match="compensation: was replaced while smcde was "
                                              "writing into it"):
            write_compensation_study(study, out / "compensation", figures=False)
        os.unlink(out / "compensation")
        os.rename(out / "compensation.moved", out / "compensation")  # put back: accepted
        write_compensation_study(study, out / "compensation", figures=False)
        os.symlink(victim, out / "linked")
        with pytest.raises(FolderError, match="linked: is a symbolic link"):
            write_compensation_study(study, out / "linked", figures=False)
        for _ in range(2):  # removed, then made again by name: accepted
            write_compensation_study(study, out / "second", figures=False)
            (out / "second" / "compensation.json").unlink()
            (out / "second").rmdir()
    finally:
        release_folder(out, all_holds=True)
    assert not list(victim.iterdir())
    assert json.loads((out / "compensation" / "compensation.json").read_text())["variants"]


def test_a_subfolder_replaced_by_another_folder_is_refused_and_writes_stay_pinned(tmp_path):
    from smcde.files.held import via_dir

    out = tmp_path / "out"
    prepare_out_dir(out)
    try:
        write(out / "sub" / "a.txt", "first")
        pinned = via_dir(out / "sub")
        os.rename(out / "sub", out / "sub.moved")
        (out / "sub").mkdir()  # a real folder this time, not a link
        with pytest.raises(FolderError, match=r"was replaced .* \(it is now another folder\)"):
            write(out / "sub" / "b.txt", "second")
        assert pinned.startswith("/proc/self/fd/")
    finally:
        release_folder(out, all_holds=True)
    assert not list((out / "sub").iterdir())
    assert (out / "sub.moved" / "a.txt").read_text() == "first"


def test_a_figure_folder_swapped_while_a_figure_is_drawn_is_refused_not_a_warning(tmp_path):
    """A figure that fails is a warning (the data files stay); a folder swapped under it is
    not a figure's failure: it is refused like every other write."""
    import warnings

    from smcde.files import atomic_write_with
    from smcde.reports.plots import drawn

    out, victim = tmp_path / "out", tmp_path / "victim"
    victim.mkdir()
    prepare_out_dir(out)
    try:
        write(out / "figures" / "data.csv", "t,y\n")

        def swap_then_save(target):
            _swap(out / "figures", victim)
            atomic_write_with(target, lambda tmp: open(tmp, "wb").write(b"png"))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no FigureWarning
            with pytest.raises(FolderError, match="figures: was replaced"):
                drawn(out / "figures" / "plot.png", swap_then_save)
    finally:
        release_folder(out, all_holds=True)
    assert not list(victim.iterdir())
