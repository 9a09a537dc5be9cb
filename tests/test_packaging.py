"""Packaging: one version, the licence, the test configuration, and the SymPy pin.

The bit-exact C export no longer depends on how a SymPy printer orders terms: the
simulation computes y_d^(i) and f-hat by the stack program of the tree SymPy holds,
and the C printer prints that same tree (tests/export/test_c_printer.py checks the two
bit for bit). The pin stays the range the suite was verified with.
"""

from __future__ import annotations

import ast
import json
import os
import tomllib
import warnings
from importlib import metadata
from pathlib import Path

import pytest
import sympy as sp
from packaging.requirements import Requirement
from packaging.version import Version

import smcde

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]


# --- the version --------------------------------------------------------------------


def test_the_version_is_the_installed_one():
    installed = metadata.version("smcde")
    assert smcde.__version__ == installed, (
        f"smcde.__version__ is {smcde.__version__} but the installed metadata says "
        f"{installed}: reinstall (pip install -e .) after changing the version")
    Version(smcde.__version__)  # a valid PEP 440 version


def test_the_version_is_written_once():
    assert "version" not in PROJECT, "pyproject.toml must not repeat the version"
    assert "version" in PROJECT["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "smcde.__version__"}
    # setuptools reads the attribute without importing smcde only if it is a literal
    tree = ast.parse((ROOT / "src" / "smcde" / "__init__.py").read_text(encoding="utf-8"))
    values = [node.value for node in tree.body if isinstance(node, ast.Assign)
              and any(getattr(t, "id", None) == "__version__" for t in node.targets)]
    assert len(values) == 1, "__version__ must be assigned once in smcde/__init__.py"
    assert isinstance(values[0], ast.Constant) and isinstance(values[0].value, str), (
        "__version__ must stay a plain string literal: setuptools reads it statically")
    assert values[0].value == smcde.__version__


# --- the licence and the metadata ---------------------------------------------------


def test_the_license_is_mit_and_shipped():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Copyright (c) 2026 The smcde developers" in text
    assert "Permission is hereby granted, free of charge" in text
    assert PROJECT["license"] == "MIT"
    assert PROJECT["license-files"] == ["LICENSE"]
    # PEP 639: no licence classifier beside a licence expression
    assert not [c for c in PROJECT["classifiers"] if c.startswith("License ::")]


def test_the_installed_sympy_is_within_the_pin():
    pins = [Requirement(r) for r in PROJECT["dependencies"]]
    sympy_pin = next(r for r in pins if r.name == "sympy")
    assert any(s.operator == "<" for s in sympy_pin.specifier), "sympy needs an upper bound"
    assert sympy_pin.specifier.contains(sp.__version__), (
        f"SymPy {sp.__version__} is outside {sympy_pin}")


def test_deprecations_reached_from_smcde_fail():
    """The filterwarnings of pyproject.toml are in force (a warning made in smcde.*)."""
    with pytest.raises(DeprecationWarning):
        warnings.warn_explicit("old API", DeprecationWarning, "x.py", 1,
                               module="smcde.engine.simulate")
    with pytest.raises(FutureWarning):
        warnings.warn_explicit("changing API", FutureWarning, "x.py", 1, module="smcde")




# --- the loops compiled at build time (setup.py, smcde/warmup.py) ---------------------


def test_the_build_requires_the_runtime_dependencies_with_the_same_bounds():
    """The build imports smcde to compile the first call's loops: every runtime
    dependency is a build dependency, with the same specifier."""
    build = {Requirement(r).name: str(Requirement(r).specifier)
             for r in PYPROJECT["build-system"]["requires"]}
    for text in PROJECT["dependencies"]:
        req = Requirement(text)
        assert build.get(req.name) == str(req.specifier), req.name


def test_a_stamp_of_other_versions_drops_the_builds_entries(tmp_path):
    from smcde.runtime.stamp import STAMP, check_stamp, versions

    (tmp_path / "engine" / "__pycache__").mkdir(parents=True)
    entries = [tmp_path / "engine" / "__pycache__" / name
               for name in ("kernel.run-1.py311.nbi", "kernel.run-1.py311.1.nbc")]
    for entry in entries:
        entry.write_bytes(b"compiled")
    stamp = tmp_path / STAMP
    stamp.write_text(json.dumps({"versions": versions()}))
    assert not check_stamp(tmp_path) and all(e.exists() for e in entries)  # same: kept
    stamp.write_text(json.dumps({"versions": {**versions(), "numpy": "0.0.1"}}))
    assert check_stamp(tmp_path)
    assert not any(e.exists() for e in entries) and not stamp.exists()
    assert not check_stamp(tmp_path)  # no stamp (a source tree): nothing to do


@pytest.mark.skipif(Path(smcde.__file__).resolve().parent == ROOT / "src" / "smcde"
                    or os.environ.get("SMCDE_BUILD_KERNELS") == "0",
                    reason="smcde runs from its source tree (an editable installation)")
def test_an_installed_wheel_carries_its_compiled_loops():
    """Installed from a wheel built here (CI's pip install): the build compiled the
    loops (a silent failure of setup.py's step would otherwise go unnoticed)."""
    package = Path(smcde.__file__).parent
    assert (package / "_kernels.json").exists(), "the build did not compile the loops"
    record = json.loads((package / "_kernels.json").read_text())
    from smcde.runtime.stamp import versions
    assert record["versions"] == versions()
    assert list((package / "engine" / "__pycache__").glob("kernel.run-*.nbi"))
