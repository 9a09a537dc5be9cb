"""The examples of the front page and of the Python API page run as written.

README.md is a front page (at most 250 lines): its Python block runs, its "bring your own
plant" scenario is a valid scenario (the one docs/byop.md walks through in depth), and
every command the two walkthroughs name is a command of the parser. docs/python-api.md holds one example of every public function: the block runs
and names every public function.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

import smcde
from smcde.cli.main import _parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
API_PAGE = ROOT / "docs" / "python-api.md"
BYOP = ROOT / "docs" / "byop.md"


def _blocks(path: Path, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def test_the_readme_is_a_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; the front page holds 250"


def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    (code,) = _blocks(README, "python")
    assert len(code.strip().splitlines()) <= 10, "the front page's example is ten lines"
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "trajectory.csv").is_file()


def test_the_readme_walkthrough_scenario_is_valid(tmp_path):
    (text,) = _blocks(README, "toml")
    path = tmp_path / "my-arm.toml"
    path.write_text(text, encoding="utf-8")
    scenario = smcde.load_scenario(path)  # every key checked: a misspelt key is an error
    assert scenario.sensor.present and scenario.plant.order == 2
    assert set(tomllib.loads(text)["tune"]["bounds"]) == {"eta", "c"}


def test_the_walkthrough_in_depth_is_the_front_page_scenario(tmp_path):
    """docs/byop.md's scenario plus its [estimation] and [tune] tables: a valid scenario,
    the front page's scenario with the estimation added."""
    blocks = _blocks(BYOP, "toml")
    assert len(blocks) == 3
    full = "\n".join(blocks)
    path = tmp_path / "my-arm.toml"
    path.write_text(full, encoding="utf-8")
    smcde.load_scenario(path)
    (front,) = _blocks(README, "toml")
    readme, byop = tomllib.loads(front), tomllib.loads(full)
    assert {k: v for k, v in byop.items() if k != "estimation"} == readme


def test_the_walkthrough_commands_are_commands_of_the_parser():
    commands = []
    for page in (README, BYOP):
        commands += [line.split("#")[0].split() for block in _blocks(page, "bash")
                     for line in block.splitlines() if line.startswith("smcde ")]
        prose = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        commands += [span.split() for span in re.findall(r"`(smcde [^`]+)`", prose)
                     if len(span.split()) >= 3]  # a whole command, not a name
    assert len(commands) >= 15
    parser = _parser()
    for words in commands:
        parsed = parser.parse_args(words[1:])  # SystemExit on a wrong command or flag
        assert parsed is not None, words


def test_the_api_examples_run(tmp_path, monkeypatch):
    pytest.importorskip("control")
    pytest.importorskip("pandas")
    monkeypatch.chdir(tmp_path)
    (code,) = _blocks(API_PAGE, "python")
    exec(compile(code, "docs/python-api.md", "exec"), {})
    assert (tmp_path / "c-out" / "smcde_controller.c").is_file()
    assert (tmp_path / "figs" / "fig4_control.png").is_file()


def test_every_public_name_is_in_the_api_block():
    (code,) = _blocks(API_PAGE, "python")
    functions = [n for n in smcde.__all__ if n[0].islower()]
    missing = [n for n in functions if f"smcde.{n}(" not in code]
    assert not missing, missing
