"""Fuzzing the command line's arguments: whatever the argument list, ``main()`` returns
an int and writes at most one line to stderr, never a traceback.

The argument lists mix the real commands, flags and values (good and bad) with random
text. The runs themselves are replaced by a stub that stops with an error once the
arguments, the scenario, the memory check and the output folder have been handled,
so the budget (a fixed number of examples, a few seconds) goes to the argument
handling; ``--debug`` (which re-raises on purpose) is left out.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from smcde.errors import SmcdeError
from smcde.scenario.load import load_scenario

cli_main = importlib.import_module("smcde.cli.main")
cli_studies = importlib.import_module("smcde.cli.studies")
cli_compensation = importlib.import_module("smcde.cli.compensation")
cli_export = importlib.import_module("smcde.cli.export")

COMMANDS = ["simulate", "feasibility", "estimate", "compare", "reproduce", "montecarlo",
            "tune", "compensation", "scenarios", "bogus"]


def _every_flag() -> list[str]:
    """Every option string of the parser and of each subcommand's parser (nested too)."""
    import argparse

    found, todo = set(), [cli_main._parser()]
    while todo:
        parser = todo.pop()
        for action in parser._actions:
            found.update(action.option_strings)
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return sorted(found)


#: every flag the command line knows (read from the parser, so a new flag is fuzzed too)
FLAGS = [*_every_flag(), "--"]
VALUES = ["0", "-1", "1", "3", "1000000000", "1e9", "4G", "10K", "0K", "abc", "", " ",
          "b=uniform(15,30)", "b=uniform(30,15)", "eta=normal(0.5,-1)", "nope=uniform(1,2)",
          "notanaddress", "tcp://127.0.0.1", "de", "pso", "lstsq", "smc,super-twisting",
          "paper-motor", "liu-motor", "third-order", "no-such-scenario", "a\x00b", "../..",
          "-", "--out=", "--samples=2"]
FILES = ["scenario.toml", "deep.toml", "broken.toml", "log.csv", "bad.csv", "missing.csv",
         "out", "file"]


class _Stop(SmcdeError):
    """Where a real run would start."""


def _stop(*args, **kwargs):
    raise _Stop("stub: the run would start here")


@contextlib.contextmanager
def _no_cluster(*args, **kwargs):
    raise _Stop("stub: no cluster in the fuzz test")
    yield  # pragma: no cover


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz-cli")
    (root / "scenario.toml").write_text(load_scenario("paper-motor").to_toml())
    (root / "deep.toml").write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    (root / "broken.toml").write_text("[plant\norder = ")
    (root / "log.csv").write_text("t,u,y\n0,1,2\n1,1,3\n2,0,1\n")
    (root / "bad.csv").write_text("t,u,y\n0,nan,2\n")
    (root / "file").write_text("not a folder")
    return root


@pytest.fixture(scope="module")
def stubbed():
    """The runs replaced by _stop (module scope: hypothesis reuses one setup)."""
    patch = pytest.MonkeyPatch()
    cached = functools.lru_cache(maxsize=None)(load_scenario)  # frozen results: safe to share
    for module in (cli_main, cli_studies, cli_compensation):
        patch.setattr(module, "load_scenario", cached)
    for name in ("resolve", "run_problem", "smcde_estimate", "compare_optimizers",
                 "reproduce", "feasibility_report"):
        patch.setattr(cli_main, name, _stop)
    for name in ("montecarlo", "tune"):
        patch.setattr(cli_studies, name, _stop)
    patch.setattr(cli_studies, "cluster_client", _no_cluster)
    patch.setattr(cli_compensation, "compare_compensation", _stop)
    yield
    patch.undo()


def _token(folder):
    return st.one_of(st.sampled_from(COMMANDS), st.sampled_from(FLAGS), st.sampled_from(VALUES),
                     st.sampled_from(FILES).map(lambda name: str(folder / name)),
                     st.text(max_size=12))


def _argv(folder):
    """Half random tokens; half a command, a scenario and flags with values (which get
    past the parser more often and reach the scenario, memory and folder checks)."""
    value = st.one_of(st.sampled_from(VALUES),
                      st.sampled_from(FILES).map(lambda name: str(folder / name)))
    option = st.one_of(st.tuples(st.sampled_from(FLAGS)), st.tuples(st.sampled_from(FLAGS),
                                                                   value))
    scenario = st.sampled_from(["paper-motor", "liu-motor", "no-such", str(folder / "deep.toml"),
                                str(folder / "broken.toml"), str(folder / "scenario.toml")])
    structured = st.tuples(st.sampled_from(COMMANDS), scenario, st.lists(option, max_size=4)
                           ).map(lambda t: [t[0], t[1], *(x for pair in t[2] for x in pair)])
    loose = st.lists(_token(folder), max_size=8)
    return st.one_of(structured, loose)


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_cli_arguments(data, folder, stubbed, capsys):
    argv = data.draw(_argv(folder), label="argv")
    capsys.readouterr()
    cwd = os.getcwd()
    os.chdir(folder)  # default output folders land in the fuzz folder
    try:
        status = cli_main.main(argv)
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err
    event(f"exit {status}" + (" (stub reached)" if "stub:" in err else ""))
    assert isinstance(status, int) and status in (0, 1, 2, 3, 4), (argv, status)
    assert err.count("\n") <= 1 and "Traceback" not in err, (argv, err)
    if status != 0:
        assert err.startswith(("error: ", "smcde")), (argv, err)


def _commands() -> list[tuple[tuple[str, ...], bool, list[str]]]:
    """(subcommand path, takes a scenario, its flags) for every (sub)subcommand."""
    import argparse

    found, todo = [], [((), cli_main._parser())]
    while todo:
        path, parser = todo.pop()
        positional = [a.dest for a in parser._actions if not a.option_strings
                      and not isinstance(a, argparse._SubParsersAction)]
        found.append((path, "scenario" in positional,
                      sorted(s for a in parser._actions for s in a.option_strings)))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(((*path, name), sub) for name, sub in action.choices.items())
    return sorted(found)


#: hostile values for every flag: empty, negative, zero, a 400-digit number (an
#: OverflowError of --max-memory before), text, a terminal escape, a NUL, a flag
HOSTILE = ["", "-1", "0", "9" * 400, "abc", "\x1b]0;title\x07\x1b[2J", "a\x00b", "--out"]


@pytest.mark.parametrize(("path", "scenario", "flags"), _commands(),
                         ids=lambda v: " ".join(v) or "smcde" if isinstance(v, tuple) else None)
def test_every_flag_of_every_subcommand_with_hostile_values(path, scenario, flags, folder,
                                                            stubbed, capsys, monkeypatch):
    for name in ("export_c", "resolve"):
        monkeypatch.setattr(cli_export, name, _stop)
    monkeypatch.chdir(folder)
    head = [*path, "paper-motor"] if scenario else list(path)
    for flag in flags:
        for value in [None, *HOSTILE]:
            argv = [*head, flag] + ([] if value is None else [value])
            status = cli_main.main(argv)
            out, err = capsys.readouterr()
            assert isinstance(status, int) and status in (0, 1, 2, 3, 4), (argv, status)
            assert err.count("\n") <= 1 and "Traceback" not in err, (argv, err)
            assert "\x1b" not in out + err and "\x00" not in out + err, (argv, out, err)
            if status != 0:
                assert err.startswith(("error: ", "smcde")), (argv, err)
