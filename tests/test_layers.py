"""The package layout: imports only run down the layers, no cycles, modules small.

Layers, bottom first (README "How the code is organised"): errors, files and runtime;
scenario; model; engine; estimation; api, studies and export; reports; cli; the package
itself. A module may import its own layer or a lower one, never a higher one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import smcde

SRC = Path(smcde.__file__).resolve().parent
RANK = {"errors": 0, "files": 0, "runtime": 0, "scenario": 1, "model": 2, "engine": 3,
        "estimation": 4, "api": 5, "studies": 5, "export": 5, "reports": 6, "cli": 7, "__init__": 8,
        "__main__": 8}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path, top_level_only: bool) -> set[str]:
    """smcde modules imported by a module, as names relative to the package."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join([*base, *(node.module.split(".") if node.module else [])])
            elif node.module and node.module.startswith("smcde"):
                target = node.module[len("smcde."):] if node.module != "smcde" else ""
            else:
                continue
            for alias in node.names:
                full = f"{target}.{alias.name}" if target else alias.name
                found.add(full if full in MODULES else target)
        elif isinstance(node, ast.Import):
            found |= {a.name[len("smcde."):] for a in node.names if a.name.startswith("smcde.")}
    return {m for m in found if m in MODULES and m != name}


def _layer(name: str) -> int:
    return RANK[name.split(".")[0]] if name else RANK["__init__"]


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_imports_only_run_down_the_layers(name):
    upward = [m for m in _imports(name, MODULES[name], top_level_only=False)
              if _layer(m) > _layer(name)]
    assert not upward, f"{name} imports from a higher layer: {upward}"


def test_no_import_cycles():
    graph = {n: _imports(n, p, top_level_only=True) for n, p in MODULES.items()}
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*trail, node, nxt]))
            if nxt not in state:
                visit(nxt, [*trail, node])
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, [])


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_modules_are_under_400_lines(name):
    lines = len(MODULES[name].read_text(encoding="utf-8").splitlines())
    assert lines <= 400, f"{name} has {lines} lines"


def test_top_level_is_the_layers_only():
    flat = sorted(p.stem for p in SRC.glob("*.py") if p.stem not in ("__init__", "__main__"))
    assert flat == ["api", "errors"]  # files became a subpackage (smcde.files)


def test_every_module_sets_all():
    missing = [n for n, p in MODULES.items()
               if n and not n.endswith("__main__") and "__all__" not in p.read_text()]
    assert not missing, f"modules without __all__: {missing}"
