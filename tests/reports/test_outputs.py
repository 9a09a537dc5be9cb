"""Output folders and files: JSON without NaN, refusing to overwrite, one comparison schema."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os

import numpy as np
import pytest

from smcde.cli import main
from smcde.errors import FigureWarning, FolderLockedError
from smcde.estimation.comparison import Comparison
from smcde.files import (
    JOURNAL,
    TEMP_PREFIX,
    atomic_write_text,
    atomic_write_with,
    output_set,
    smcde_files,
)
from smcde.reports import outputs, plots
from smcde.reports.outputs import (
    COMPARISON_ROWS,
    OutputDirError,
    comparison_rows,
    prepare_out_dir,
    to_json,
    write_comparison,
    write_simulation,
)
from smcde.runtime.lock import LOCK_NAME, FolderLock, release_folder

from ..conftest import short


@pytest.mark.parametrize(
    ("value", "expected"),
    [(math.nan, None), (math.inf, None), (-math.inf, None), (np.float64("nan"), None),
     (1.5, 1.5),
     ({"a": [1.0, math.nan, {"b": (math.inf, 2)}]}, {"a": [1.0, None, {"b": [None, 2]}]}),
     ({"ok": True, "none": None, "text": "NaN"}, {"ok": True, "none": None, "text": "NaN"})],
    ids=["nan", "inf", "minus-inf", "numpy-nan", "finite", "nested", "other-types"],
)
def test_to_json_writes_non_finite_floats_as_null(value, expected):
    text = to_json(value)
    assert json.loads(text) == expected
    assert text.endswith("\n")
    # strict JSON: Python's NaN / Infinity extensions never appear
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard constant {c}"))


def test_prepare_out_dir_creates_a_new_folder(tmp_path):
    out = prepare_out_dir(tmp_path / "a" / "b")
    assert out.is_dir() and out == tmp_path / "a" / "b"
    assert prepare_out_dir(out) == out  # an empty folder is fine


def test_prepare_out_dir_refuses_a_non_empty_folder_without_force(tmp_path):
    (tmp_path / "old.txt").write_text("keep me")
    with pytest.raises(OutputDirError, match="folder is not empty"):
        prepare_out_dir(tmp_path)
    assert prepare_out_dir(tmp_path, force=True) == tmp_path
    assert (tmp_path / "old.txt").read_text() == "keep me"  # force overwrites files, not all


@pytest.mark.parametrize("force", [False, True], ids=["no-force", "force"])
def test_prepare_out_dir_refuses_a_file(tmp_path, force):
    path = tmp_path / "file.txt"
    path.write_text("x")
    with pytest.raises(OutputDirError, match="exists and is not a folder"):
        prepare_out_dir(path, force=force)
    assert issubclass(OutputDirError, FileExistsError)


def _comparison(reached: bool) -> Comparison:
    """A comparison of 2 seeds built by hand (no optimiser run): J halves per generation."""
    history = np.array([0.5 ** np.arange(6), 0.5 ** np.arange(1, 7)])
    threshold = 0.1 if reached else 1e-10
    return Comparison(
        names=("b",), true_values=np.array([23.0]),
        histories={"de": history, "pso": 2 * history},
        estimates={"de": np.array([[23.1], [22.8]]), "pso": np.array([[24.0], [23.0]])},
        nfev={"de": np.array([30, 30]), "pso": np.array([30, 30])},
        wall_time={"de": np.array([0.01, 0.03]), "pso": np.array([0.02, 0.04])},
        population=5, threshold=threshold, lstsq=np.array([23.0]), data="by hand")


def _stub_figure(comparison):
    """Figure 3 costs about a second to draw; the reproduce test checks the real one."""
    from smcde.reports.plots import new_figure

    return new_figure()


@pytest.fixture
def no_figure(monkeypatch):
    monkeypatch.setattr(outputs, "figure_convergence", _stub_figure)


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """``smcde compare`` with R = 2 and G = 10: its output folder."""
    root = tmp_path_factory.mktemp("compare")
    path = root / "scenario.toml"
    path.write_text(short("paper-motor", 1.0, estimation__generations=10).to_toml())
    out = root / "out"
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()):
        patch.setattr(outputs, "figure_convergence", _stub_figure)
        assert main(["compare", str(path), "--repeats", "2", "--out", str(out)]) == 0
    return out


def test_compare_writes_its_files(compared):
    assert (compared / "fig3_convergence.png").is_file()
    assert "generations = 10" in (compared / "scenario.toml").read_text()
    data = json.loads((compared / "comparison.json").read_text())
    assert data["repeats"] == 2 and data["population"] == 50 and data["names"] == ["b"]
    assert data["seed"] == 1 and data["true_values"] == [23.0]
    assert data["lstsq"] == pytest.approx([23.0], rel=1e-12)


def test_write_comparison_has_the_keys_of_the_cli(compared, tmp_path, no_figure):
    # a comparison built by hand, with NaN medians (never reached), written directly
    written = write_comparison(_comparison(reached=False), tmp_path, seed=7)
    assert [p.name for p in written] == ["comparison.json", "fig3_convergence.png"]
    ours = json.loads((tmp_path / "comparison.json").read_text())
    cli = json.loads((compared / "comparison.json").read_text())
    assert set(ours) == set(cli)
    assert set(ours["summary"]) == set(cli["summary"]) == {"de", "pso"}
    for method in ("de", "pso"):
        assert set(ours["summary"][method]) == set(cli["summary"][method])
    assert set(ours["versions"]) == set(cli["versions"])
    assert ours["seed"] == 7 and ours["repeats"] == 2 and ours["data"] == "by hand"
    assert ours["summary"]["de"]["median_generations_to_threshold"] is None  # NaN -> null


def test_comparison_rows_has_a_row_per_entry():
    rows = comparison_rows(_comparison(reached=True))
    assert [r[0] for r in rows] == [label for _, label, _ in COMPARISON_ROWS]
    table = {label: (de, pso) for label, de, pso in rows}
    # DE: J = 0.5^g reaches 0.1 at g = 4 (0.0625) and 0.5^(g+1) at g = 3; PSO is twice DE
    assert table["share reaching the threshold"] == ("100%", "100%")
    assert table["median generations to threshold"] == ("3.5", "4.5")
    assert table["median evaluations to threshold"] == ("22.5", "27.5")  # (g + 1) NP
    assert table["worst max abs(theta_hat - theta)"] == ("0.2", "1")


def test_comparison_rows_say_never_for_nan():
    rows = comparison_rows(_comparison(reached=False))
    assert len(rows) == len(COMPARISON_ROWS)
    table = {label: (de, pso) for label, de, pso in rows}
    assert table["share reaching the threshold"] == ("0%", "0%")
    assert table["median generations to threshold"] == ("never", "never")
    assert table["median evaluations to threshold"] == ("never", "never")


# -- all-or-nothing output sets, smcde's files only, the lock (issue 13, point 3) --

def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _temporaries(folder):
    return [p.name for p in folder.rglob(f"{TEMP_PREFIX}*")]


@pytest.fixture
def stub_figures(monkeypatch):
    """Figures as small stub files (tagged), and a switch to fail at the n-th figure."""
    state = {"tag": b"old", "fail_at": None, "count": 0}

    def save(fig, path):
        state["count"] += 1
        if state["count"] == state["fail_at"]:
            raise KeyboardInterrupt  # what SIGTERM becomes in the CLI
        return atomic_write_with(path, lambda tmp: open(tmp, "wb").write(state["tag"]))
    monkeypatch.setattr(plots, "save_figure", save)
    return state


@pytest.fixture(scope="module")
def two_runs():
    from smcde import compute_metrics, simulate
    return [(r, compute_metrics(r)) for r in
            (simulate(short("liu-motor", 0.1)),
             simulate(short("liu-motor", 0.1, controller__eta=11.0)))]


def test_an_interrupted_overwrite_leaves_the_old_set(tmp_path, stub_figures, two_runs):
    (old, old_m), (new, new_m) = two_runs
    out = tmp_path / "out"
    write_simulation(old, old_m, out)
    before = _snapshot(out)
    assert {"metrics.json", "trajectory.csv", "fig4_control.png"} <= set(before)
    stub_figures.update(tag=b"new", fail_at=3, count=0)
    with pytest.raises(KeyboardInterrupt):
        write_simulation(new, new_m, out)  # data and two figures were written, then a signal
    assert _snapshot(out) == before and not _temporaries(out)
    stub_figures["fail_at"] = None
    write_simulation(new, new_m, out)
    after = _snapshot(out)
    assert set(after) == set(before)
    assert [n for n in after if after[n] == before[n]] == []  # every file is new
    assert not _temporaries(out)


def test_a_figure_that_fails_is_a_warning_and_the_run_is_kept(tmp_path, monkeypatch,
                                                               two_runs):
    # before: one Matplotlib error (e.g. ticks over b in [1e308, 1.7e308]) lost every file
    (run, metrics), _ = two_runs

    def broken(result):
        raise ValueError("arange: cannot compute length")
    monkeypatch.setattr(plots, "figure_error", broken)
    with pytest.warns(FigureWarning, match=r"^tracking_error.png not drawn "
                                                 r"\(ValueError: arange: cannot compute"):
        written = write_simulation(run, metrics, tmp_path / "out")
    names = {p.name for p in written}
    assert {"metrics.json", "trajectory.csv", "scenario.toml", "fig4_control.png"} <= names
    assert "tracking_error.png" not in names
    assert sorted(names) == sorted(p.name for p in (tmp_path / "out").iterdir()
                                   if not p.name.startswith("."))
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["run"]["b"] == 133


def test_a_new_set_removes_only_files_smcde_wrote(tmp_path):
    with output_set(tmp_path):
        atomic_write_text(tmp_path / "a.json", "1")
        atomic_write_text(tmp_path / "b.png", "2")
    (tmp_path / "notes.txt").write_text("the user's")
    assert set(smcde_files(tmp_path)) == {"a.json", "b.png"}
    with output_set(tmp_path):
        atomic_write_text(tmp_path / "a.json", "3")
        assert (tmp_path / "a.json").read_text() == "1"  # not yet: the set is not complete
    assert (tmp_path / "a.json").read_text() == "3"
    assert not (tmp_path / "b.png").exists()  # smcde's, from the earlier set
    assert (tmp_path / "notes.txt").read_text() == "the user's"
    assert set(smcde_files(tmp_path)) == {"a.json"}


class Killed(BaseException):
    """SIGKILL in the middle of the renames (no clean-up runs)."""


def test_a_set_killed_between_its_renames_is_completed_by_the_next_run(tmp_path, monkeypatch):
    names = ["metrics.json", "trajectory.csv", "fig4_control.png"]
    with output_set(tmp_path):
        for name in names:
            atomic_write_text(tmp_path / name, "old")
    real, calls = os.replace, [0]

    def replace(source, target):
        calls[0] += 1
        if calls[0] == 3:  # the journal, one rename, then killed
            raise Killed
        return real(source, target)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(Killed), output_set(tmp_path):
        for name in names:
            atomic_write_text(tmp_path / name, "new")
    monkeypatch.setattr(os, "replace", real)
    left = {n: (tmp_path / n).read_text() for n in names}
    assert sorted(left.values()) == ["new", "old", "old"]  # mixed, as after a real SIGKILL
    assert (tmp_path / JOURNAL).is_file() and _temporaries(tmp_path)
    prepare_out_dir(tmp_path, force=True, lock=True)  # the next run
    try:
        assert {n: (tmp_path / n).read_text() for n in names} == dict.fromkeys(names, "new")
        assert not (tmp_path / JOURNAL).exists() and not _temporaries(tmp_path)
    finally:
        release_folder(tmp_path, all_holds=True)


def test_temporaries_of_a_killed_write_are_removed_by_the_next_locked_run(tmp_path):
    (tmp_path / f"{TEMP_PREFIX}fig4_control.png.x1.png").write_bytes(b"half")
    (tmp_path / f"{TEMP_PREFIX}metrics.json.x2.tmp").write_bytes(b"{")
    assert prepare_out_dir(tmp_path, lock=True) == tmp_path  # leftovers do not count as files
    try:
        assert not _temporaries(tmp_path)
    finally:
        release_folder(tmp_path, all_holds=True)


def test_prepare_out_dir_with_lock_refuses_a_folder_in_use(tmp_path):
    with FolderLock(tmp_path / "out"):
        with pytest.raises(FolderLockedError, match=rf"output folder .*out: in use by another "
                                                    rf"smcde run \(PID {os.getpid()}\)"):
            prepare_out_dir(tmp_path / "out", force=True, lock=True)
    out = prepare_out_dir(tmp_path / "out", lock=True)
    try:
        assert (out / LOCK_NAME).is_file()
        assert prepare_out_dir(out) == out  # the lock file does not make it non-empty
    finally:
        release_folder(out, all_holds=True)
