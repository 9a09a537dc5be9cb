"""Sphinx directives that write the API reference from the package itself.

``.. smcde-toplevel::``
    A summary table (autosummary) of every name in ``smcde.__all__``, then the autodoc
    entry of each, grouped into functions, classes and exceptions. A name added to
    ``__all__`` appears on the next build.

``.. smcde-modules:: smcde.engine``
    One section per module of the package (found with :mod:`pkgutil`, in name order),
    each an ``automodule`` with ``:members:`` (autodoc follows the module's ``__all__``).

Both generate reStructuredText and parse it in place, so they belong in ``.rst`` pages.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

__all__ = ["TopLevel", "Modules", "setup", "toplevel_rst", "modules_rst"]

#: Modules not documented: running them has side effects (``python -m smcde``).
SKIPPED = {"smcde.__main__"}


def _kind(obj: object) -> str:
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return "exception"
    if inspect.isclass(obj):
        return "class"
    return "function"


def toplevel_rst() -> str:
    """reST of the top-level API: a summary table, then one entry per name of __all__."""
    import smcde

    names = list(smcde.__all__)
    groups: dict[str, list[str]] = {"function": [], "class": [], "exception": []}
    for name in names:
        groups[_kind(getattr(smcde, name))].append(name)
    lines = [".. currentmodule:: smcde", "", ".. autosummary::", ""]
    lines += [f"   {name}" for name in names] + [""]
    titles = {"function": "Functions", "class": "Classes", "exception": "Exceptions"}
    for kind, members in groups.items():
        if not members:
            continue
        title = titles[kind]
        lines += [title, "-" * len(title), ""]
        for name in members:
            directive = {"function": "autofunction", "class": "autoclass",
                         "exception": "autoexception"}[kind]
            lines.append(f".. {directive}:: {name}")
            if kind == "class":
                lines.append("   :members:")
            if kind == "exception":
                lines.append("   :show-inheritance:")
            lines.append("")
    return "\n".join(lines)


def module_names(package: str) -> list[str]:
    """Every module below ``package`` (sub-packages included), in name order."""
    pkg = importlib.import_module(package)
    found = []
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if info.name not in SKIPPED:
            found.append(info.name)
    return sorted(found)


def _classes(module: str) -> tuple[list[str], list[str]]:
    """(exception classes, other classes) among the names of ``module.__all__``."""
    mod = importlib.import_module(module)
    kinds = {n: _kind(getattr(mod, n)) for n in getattr(mod, "__all__", [])}
    return ([n for n, k in kinds.items() if k == "exception"],
            [n for n, k in kinds.items() if k == "class"])


def modules_rst(package: str, names: list[str] | None = None) -> str:
    """reST of one section per module, each an automodule with its members."""
    lines = []
    for name in module_names(package) if names is None else names:
        lines += [f"``{name}``", "-" * (len(name) + 4), "",
                  f".. automodule:: {name}", "   :members:"]
        exceptions, others = _classes(name)
        if exceptions:  # their bases say what catches them; other classes have none to show
            lines.append("   :show-inheritance:")
            if others:
                lines.append(f"   :exclude-members: {', '.join(others)}")
        lines.append("")
        if exceptions:
            for other in others:
                lines += [f".. autoclass:: {name}.{other}", "   :members:", ""]
    return "\n".join(lines)


class TopLevel(SphinxDirective):
    """``.. smcde-toplevel::``"""

    def run(self) -> list[nodes.Node]:
        return self.parse_text_to_nodes(toplevel_rst(), allow_section_headings=True)


class Modules(SphinxDirective):
    """``.. smcde-modules:: PACKAGE`` (or ``.. smcde-modules:: MODULE [MODULE ...]``)."""

    required_arguments = 1
    optional_arguments = 20

    def run(self) -> list[nodes.Node]:
        first = importlib.import_module(self.arguments[0])
        if len(self.arguments) == 1 and hasattr(first, "__path__"):
            text = modules_rst(self.arguments[0])
        else:
            text = modules_rst("", names=list(self.arguments))
        return self.parse_text_to_nodes(text, allow_section_headings=True)


def setup(app):
    app.add_directive("smcde-toplevel", TopLevel)
    app.add_directive("smcde-modules", Modules)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
