"""The command line under hostile input: folders it writes, option ranges, errors that
smcde does not name, and a closed stdout (``smcde ... | head``)."""

from __future__ import annotations

import csv
import importlib
import json
import os
import shutil
import subprocess
import sys

import pytest

from smcde.cli import main
from smcde.cli.options import default_out, folder_name, unexpected
from smcde.errors import OutputDirError
from smcde.reports.outputs import prepare_out_dir

from .test_main import THIRD_ORDER

cli_main = importlib.import_module("smcde.cli.main")  # smcde.cli.main is also the function


def _scenario(path, name="my-third-order", *, simulation="t_final = 0.1"):
    """THIRD_ORDER with another name (TOML basic string: JSON escapes are valid TOML)."""
    text = THIRD_ORDER.replace('name = "my-third-order"', f"name = {json.dumps(name)}")
    text = text.replace("t_final = 2.0", simulation)
    path.write_text(text)
    return path


def _tree(root):
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


@pytest.mark.filterwarnings("ignore:Glyph")  # the NUL in the figure titles
@pytest.mark.parametrize("name", ["../../../trav", "ABSOLUTE", "a\x00b\nc", "..", "x" * 300],
                         ids=["dotdot", "absolute", "nul-newline", "only-dots", "long"])
def test_default_folder_stays_inside_smcde_out(tmp_path, monkeypatch, capsys, name):
    if name == "ABSOLUTE":
        name = str(tmp_path / "elsewhere")
    path = _scenario(tmp_path / "scenario.toml", name)
    cwd = tmp_path / "a" / "b" / "c"  # "../../../" from here would land in tmp_path
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    before, parent_before = _tree(tmp_path), set(os.listdir(tmp_path.parent))
    assert main(["simulate", str(path)]) == 0, capsys.readouterr().err
    new = _tree(tmp_path) - before
    assert new and all(p.startswith("a/b/c/smcde-out") for p in new), sorted(new)
    folders = os.listdir(cwd / "smcde-out")
    assert len(folders) == 1 and len(folders[0]) <= 80
    assert (cwd / "smcde-out" / folders[0] / "metrics.json").is_file()
    assert set(os.listdir(tmp_path.parent)) == parent_before


@pytest.mark.parametrize(("name", "suffix", "expected"), [
    ("../../../trav", "", "smcde-out/_.._.._trav"),
    ("/etc/passwd", "tune", "smcde-out/_etc_passwd-tune"),
    ("", "estimate", "smcde-out/unnamed-estimate"),
    ("..", "", "smcde-out/unnamed"),
    ("paper-motor", "compare", "smcde-out/paper-motor-compare"),
    ("mötor 1", "", "smcde-out/m_tor_1"),
], ids=["dotdot", "absolute", "empty", "only-dots", "plain", "non-ascii"])
def test_default_out(name, suffix, expected):
    assert default_out(name, suffix).as_posix() == expected


def test_folder_name_is_bounded():
    assert len(folder_name("y" * 1000)) == 80


def _no_run(*args, **kwargs):
    raise AssertionError("the run started although --out cannot be written")


def test_out_under_a_file_fails_before_the_run(tmp_path, monkeypatch, capsys):
    """A folder below a file cannot be created, by root either (CI runs as root)."""
    path = _scenario(tmp_path / "s.toml")
    (tmp_path / "file").write_text("x")
    monkeypatch.setattr(cli_main, "run_problem", _no_run)
    assert main(["simulate", str(path), "--out", str(tmp_path / "file" / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be created or written to" in err, err
    assert err.startswith(f"error: --out {tmp_path / 'file' / 'sub'}")


def test_read_only_out_fails_before_the_run(tmp_path, monkeypatch, capsys):
    path = _scenario(tmp_path / "s.toml")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("this user (root?) can write to a read-only folder")
        monkeypatch.setattr(cli_main, "run_problem", _no_run)
        assert main(["simulate", str(path), "--out", str(locked / "out")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Permission denied" in err, err
    finally:
        locked.chmod(0o700)


def test_prepare_out_dir_leaves_no_probe(tmp_path):
    out = prepare_out_dir(tmp_path / "new" / "out")
    # only the lock of the run (smcde's bookkeeping, harmless once the process ends)
    assert out.is_dir() and [p.name for p in out.iterdir()] == [".smcde.lock"]
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputDirError, match="cannot be created or written to") as info:
        prepare_out_dir(tmp_path / "f" / "x")
    assert info.value.reason == "not writable"


MC = ["montecarlo", "paper-motor", "--samples", "1", "--vary", "b=uniform(15,30)"]


@pytest.mark.parametrize(("argv", "flag", "minimum"), [
    (MC + ["--seed", "-1"], "--seed", 0),
    (["compare", "paper-motor", "--repeats", "0"], "--repeats", 1),
    (["compare", "paper-motor", "--repeats", "-2"], "--repeats", 1),
    (["reproduce", "--repeats", "0"], "--repeats", 1),
    (["tune", "paper-motor", "--workers", "0"], "--workers", 1),
    (MC + ["--workers", "0"], "--workers", 1),
    (["montecarlo", "paper-motor", "--samples", "0", "--vary", "b=uniform(15,30)"],
     "--samples", 1),
    (["tune", "paper-motor", "--threads", "0"], "--threads", 1),
    (MC + ["--threads", "two"], "--threads", 1),
], ids=["seed-1", "repeats0", "repeats-2", "reproduce-repeats0", "tune-workers0",
        "mc-workers0", "samples0", "threads0", "threads-text"])
def test_numeric_options_are_range_checked(argv, flag, minimum, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    bounded = flag == "--workers"  # from 1 to 4 per core (issue 20)
    assert f"error: argument {flag}: expected an integer " + (
        f"from {minimum} to " if bounded else f">= {minimum}, got") in err, err
    assert err.count("\n") == 1, err


# The three below fail below smcde's own checks today (schema.py's round(inf), the TOML
# parser's recursion, the csv module's field limit): main() maps them to one line and exit 2.
# A later check in the scenario or data layer may name them as SmcdeError instead: the
# assertions hold either way.
@pytest.mark.parametrize("simulation", ["t_final = 2.0\nsample_time = 5e-324",
                                        "t_final = 1e308"], ids=["tiny-step", "huge-t-final"])
def test_overflowing_times_exit_2(tmp_path, capsys, simulation):
    path = _scenario(tmp_path / "s.toml", simulation=simulation)
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err, err
    with pytest.raises((OverflowError, ValueError)):
        main(["--debug", "simulate", str(path), "--out", str(tmp_path / "o2")])


def test_deeply_nested_array_exits_2(tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text(THIRD_ORDER.replace("c = [16.0, 8.0, 1.0]",
                                        "c = " + "[" * 50_000 + "]" * 50_000))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err, err
    assert "nested deeper than 32 levels" in err and err.count("\n") == 1, err


def test_huge_csv_field_exits_2(tmp_path, capsys):
    data = tmp_path / "big.csv"
    data.write_text("t,u,y\n" + "1" * 140_000 + ",1,1\n")
    assert main(["estimate", "liu-motor", "--data", str(data), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "field" in err and "Traceback" not in err, err
    assert "big.csv, line 2: not a valid CSV file: field larger than field limit" in err, err


@pytest.mark.parametrize(("exc", "line", "status"), [
    (OverflowError("cannot convert float infinity to integer"),
     "error: OverflowError: cannot convert float infinity to integer", 2),
    (RecursionError("maximum recursion depth exceeded"),
     "error: RecursionError: maximum recursion depth exceeded", 2),
    (csv.Error("field larger than field limit (131072)"),
     "error: csv.Error: field larger than field limit (131072)", 2),
    (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"),
     "error: UnicodeDecodeError: 'utf-8' codec can't decode byte 0xff in position 0: "
     "invalid start byte", 2),
    (PermissionError(13, "Permission denied"),
     "error: PermissionError: [Errno 13] Permission denied", 2),
    (ValueError("a\nb"), "error: ValueError: a b", 2),
    (MemoryError("Unable to allocate 8 TiB"), "error: MemoryError: Unable to allocate 8 TiB", 1),
], ids=["overflow", "recursion", "csv", "unicode", "permission", "value", "memory"])
def test_unexpected_errors_are_one_line(tmp_path, monkeypatch, capsys, exc, line, status):
    def fail(*args, **kwargs):
        raise exc
    monkeypatch.setattr(cli_main, "run_problem", fail)
    path = _scenario(tmp_path / "s.toml")
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == status
    assert capsys.readouterr().err == line + "\n"
    with pytest.raises(type(exc)):
        main(["--debug", "simulate", str(path), "--out", str(tmp_path / "o"), "--force"])


def test_unexpected_message_is_one_bounded_line():
    message, status = unexpected(ValueError("first\nsecond " + "z" * 1000))
    assert status == 2 and "\n" not in message and len(message) < 320
    assert message.startswith("ValueError: first second z")


def _closed_pipe_run(command, env):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has gone before the first byte: every write fails
    try:
        return subprocess.run(command, stdout=write_end, stderr=subprocess.PIPE, text=True,
                              timeout=120, env=env)
    finally:
        os.close(write_end)


@pytest.mark.parametrize("how", ["script-buffered", "python-m-unbuffered"])
def test_closed_stdout_exits_quietly(how):
    """``smcde scenarios | head``: a reader that has gone is not an error.

    Buffered, the error shows at the final flush; unbuffered, at the first print.
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if how == "script-buffered":
        exe = shutil.which("smcde")
        if exe is None:
            pytest.skip("the console script is not installed")
        command = [exe, "scenarios"]
    else:
        env["PYTHONUNBUFFERED"] = "1"
        command = [sys.executable, "-m", "smcde", "scenarios"]
    done = _closed_pipe_run(command, env)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr
    assert done.stderr == ""


# -- every path and name printed is escaped, the newline too (issue 31, point 7) --

HOSTILE_NAME = "out\nerror: fake\t\u202etxt.\x1b[2J"
HOSTILE_SHOWN = "out\\x0aerror: fake\\x09\\u202etxt.\\x1b[2J"


@pytest.mark.parametrize("command", ["simulate", "compensation"])
def test_a_newline_in_out_is_printed_escaped_on_one_line(tmp_path, capsys, command):
    path = _scenario(tmp_path / "s.toml", "name\nwith a newline\u200f")
    out = tmp_path / HOSTILE_NAME
    assert main([command, str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    wrote = [line for line in printed.splitlines() if line.startswith("wrote ")]
    assert wrote == [line for line in printed.splitlines() if "wrote" in line], printed
    assert len(wrote) == 1 and f"wrote {tmp_path}/{HOSTILE_SHOWN}/ (" in wrote[0], printed
    assert "name\\x0awith a newline\\u200f" in printed
    assert not any(c in printed for c in "\t\u202e\u200f\x1b")
    assert not any(line.startswith("error: fake") for line in printed.splitlines())
    assert (out / {"simulate": "metrics.json", "compensation": "compensation.json"}[command]
            ).is_file()


def test_an_error_naming_a_path_with_a_newline_is_one_line(tmp_path, capsys):
    path = _scenario(tmp_path / "s.toml")
    out = tmp_path / HOSTILE_NAME
    out.write_text("a file, not a folder")
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and HOSTILE_SHOWN in err, err


@pytest.mark.parametrize("signum", ["SIGTERM", "SIGINT"])
def test_a_signal_during_a_jit_compile_ends_with_one_line_and_130(tmp_path, capsys,
                                                                  monkeypatch, signum):
    import signal

    import numpy as np

    from tests.runtime.test_threads import _fresh_kernel, _SignalDuringCompile

    real = cli_main.compute_metrics

    def compiling_metrics(result):  # a kernel compiled mid-command, the signal inside it
        with _SignalDuringCompile(getattr(signal, signum)):
            _fresh_kernel()(np.arange(3.0))
        return real(result)
    monkeypatch.setattr(cli_main, "compute_metrics", compiling_metrics)
    path = _scenario(tmp_path / "s.toml")
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 130
    captured = capsys.readouterr()
    assert captured.err == "interrupted\n", captured.err
    assert not (tmp_path / "out" / "metrics.json").exists()


@pytest.mark.parametrize(("extra", "message"), [
    (["--repeats", "1000000000", "--max-time", "5"], "memory: this run needs about"),
    (["--repeats", "1000000", "--max-time", "5", "--max-memory", "64G"],
     "time: this run is predicted to take"),
    (["--repeats", "100000", "--max-memory", "64M"], "above the limit of 64 MiB"),
])
def test_compare_is_checked_before_it_runs(tmp_path, capsys, extra, message):
    """Issue 31, point 3: `compare --repeats 1000000000 --max-time 5` ran until killed."""
    out = tmp_path / "out"
    assert main(["compare", "paper-motor", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "--repeats" in err, err
    assert not (out / "comparison.json").exists()
