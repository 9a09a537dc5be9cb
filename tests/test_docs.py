"""The documentation site (docs/) builds without a single warning.

``python -m sphinx -W -b html docs OUT`` in a subprocess, as a user builds it, into a
temporary folder: every page and its links and formulas must parse, every docstring
must parse, the CLI reference is generated from the parser. About 20 s on a quiet machine.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NEEDED = ("sphinx", "myst_nb", "numpydoc")


def _missing() -> list[str]:
    return [name for name in NEEDED if importlib.util.find_spec(name) is None]


@pytest.mark.docs
@pytest.mark.skipif(bool(_missing()), reason=f"the docs need {', '.join(NEEDED)}; missing "
                    f"{', '.join(_missing())}: pip install '.[docs]'")
def test_docs_build_without_warnings(tmp_path):
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, f"sphinx failed ({proc.returncode}):\n{proc.stderr[-6000:]}"
    assert proc.stderr.strip() == "", proc.stderr[-6000:]
    for page in ("index", "getting-started", "tutorial", "cli", "api/toplevel", "scenarios",
                 "paper", "benchmarks", "byop", "observers", "outputs", "design"):
        assert (out / f"{page}.html").is_file(), page
    cli = (out / "cli.html").read_text(encoding="utf-8")
    for command in ("smcde simulate", "smcde montecarlo", "--vary", "--max-memory"):
        assert command in cli, f"{command!r} is not in the generated CLI reference"
    observers = (out / "observers.html").read_text(encoding="utf-8")
    assert 'class="math' in observers, "the observers' formulas are not rendered as maths"
    api = (out / "api" / "toplevel.html").read_text(encoding="utf-8")
    assert 'id="smcde.simulate"' in api and 'id="smcde.DiscreteController"' in api
