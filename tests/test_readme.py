"""The README's Python API block runs as written (every public function, one example)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(heading: str) -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split(heading, 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_api_examples_run(tmp_path, monkeypatch):
    pytest.importorskip("control")
    pytest.importorskip("pandas")
    monkeypatch.chdir(tmp_path)
    code = _block("## The Python API, one example each")
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "c-out" / "smcde_controller.c").is_file()
    assert (tmp_path / "figs" / "fig4_control.png").is_file()


def test_every_public_name_is_in_the_api_block():
    import smcde

    code = _block("## The Python API, one example each")
    functions = [n for n in smcde.__all__ if n[0].islower()]
    missing = [n for n in functions if f"smcde.{n}(" not in code]
    assert not missing, missing
