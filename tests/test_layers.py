"""The package layout: imports only run down the layers, no cycles, modules sized by concept.

Layers, bottom first: errors, files and runtime (infrastructure); scenario (schema,
expressions and their compiled programs); control (the controller's arithmetic and
declarations); model (plant, reference, the resolved problem and its resolver, built
from the plant and the controller's declarations); analysis (questions asked of a
resolved problem: feasibility); engine (kernel, runs, batches, metrics with their
problem's feasibility); estimation; api, studies and export; reports; cli; the package
itself (its ``__init__``, ``__main__`` and the build's warm-up). A module may import its
own layer or a lower one, never a higher one, and never the package from inside: every
import counts, those inside functions too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import smcde

SRC = Path(smcde.__file__).resolve().parent
PACKAGE = "__init__"
RANK = {"errors": 0, "files": 0, "runtime": 0, "scenario": 1, "control": 2, "model": 3,
        "analysis": 4, "engine": 5, "estimation": 6, "api": 7, "studies": 7, "export": 7,
        "reports": 8, "cli": 9, PACKAGE: 10, "__main__": 10, "warmup": 10}
#: What a module may take from the package itself: the version literal, which
#: ``smcde/__init__.py`` sets before it imports any submodule (the CLI's ``--version``).
PACKAGE_LITERALS = {"__version__"}
#: Lines a module may have: one concept, as long as it needs (not a third of one).
MAX_LINES = 800


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """smcde modules a module imports anywhere in it, as names relative to the package
    (:data:`PACKAGE` for the package itself)."""
    return _imports_in(name, path.read_text(encoding="utf-8"), path.name == "__init__.py")


def _imports_in(name: str, source: str, is_init: bool) -> set[str]:
    tree = ast.parse(source)
    if name == PACKAGE:
        package: list[str] = []
    else:
        package = name.split(".") if is_init else name.split(".")[:-1]
    nodes = list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join([*base, *(node.module.split(".") if node.module else [])])
            elif node.module and (node.module == "smcde" or node.module.startswith("smcde.")):
                target = node.module[len("smcde."):] if node.module != "smcde" else ""
            else:
                continue
            for alias in node.names:
                full = f"{target}.{alias.name}" if target else alias.name
                if full in MODULES:
                    found.add(full)
                elif target:
                    found.add(target)
                elif alias.name not in PACKAGE_LITERALS:
                    found.add(PACKAGE)  # from smcde import simulate: the package
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "smcde":
                    found.add(PACKAGE)
                elif alias.name.startswith("smcde."):
                    found.add(alias.name[len("smcde."):])
    return {m for m in found if m in MODULES and m != name}


def _layer(name: str) -> int:
    return RANK[name.split(".")[0]]


def test_every_subpackage_has_a_layer():
    assert not {n.split(".")[0] for n in MODULES} - set(RANK)


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_imports_only_run_down_the_layers(name):
    upward = [m for m in _imports(name, MODULES[name]) if _layer(m) > _layer(name)]
    assert not upward, f"{name} imports from a higher layer: {upward}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if _layer(n) < RANK[PACKAGE]),
                         ids=str)
def test_no_module_imports_the_package(name):
    assert PACKAGE not in _imports(name, MODULES[name]), (
        f"{name} imports the package smcde (an arrow up to the top of the house)")


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*trail, node, nxt]
            if nxt not in state:
                found = visit(nxt, [*trail, node])
                if found:
                    return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def test_no_import_cycles():
    """Lazy imports (inside functions) count: they close a circle as well."""
    graph = {n: _imports(n, p) for n, p in MODULES.items()}
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_checks_see_lazy_imports_and_the_package():
    """The walker itself: an import inside a function, and each way of naming the package."""
    lazy = {"a": {"b"}, "b": {"a"}}
    assert _cycle(lazy) == ["a", "b", "a"]
    lazy_only = "def f():\n    from ..engine.simulate import run_problem\n"
    assert _imports_in("runtime.threads", lazy_only, False) == {"engine.simulate"}
    for line in ("import smcde", "from smcde import simulate", "from .. import simulate",
                 "def f():\n    import smcde\n"):
        assert _imports_in("runtime.threads", line, False) == {PACKAGE}, line
    assert _imports_in("cli.main", "from .. import __version__", False) == set()


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_modules_are_sized_by_their_concept(name):
    lines = len(MODULES[name].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{name} has {lines} lines"


def test_top_level_is_the_layers_only():
    flat = sorted(p.stem for p in SRC.glob("*.py") if p.stem not in ("__init__", "__main__"))
    assert flat == ["api", "errors", "warmup"]  # files became a subpackage (smcde.files)


def test_every_module_sets_all():
    missing = [n for n, p in MODULES.items()
               if n and not n.endswith("__main__") and "__all__" not in p.read_text()]
    assert not missing, f"modules without __all__: {missing}"
