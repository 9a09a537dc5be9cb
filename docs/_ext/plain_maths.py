"""Read the docstrings' plain-text maths as text, not as reStructuredText markup.

smcde's docstrings write maths as plain text, so that ``help()`` shows it as written:
``|y - y_d|``, ``|b| min(u_max, -u_min)``. reStructuredText reads ``|...|`` as a
substitution reference (an error: "Undefined substitution referenced"). This handler of
``autodoc-process-docstring`` escapes those bars in running text before the docstring
is parsed; inline literals (````...````), literal blocks (after ``::``), doctest blocks
(``>>>``) and directive contents are left as they are (no docstring uses tables or
line blocks, which need bars). The source docstrings are not changed.
"""

from __future__ import annotations

import re

__all__ = ["escape_bars", "process_docstring", "setup"]

_LITERAL = re.compile(r"(``.+?``)")


def _escape_text(line: str) -> str:
    parts = _LITERAL.split(line)
    # odd indices are the inline literals found by the capturing split
    return "".join(p if i % 2 else p.replace("\\|", "|").replace("|", "\\|")
                   for i, p in enumerate(parts))


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def escape_bars(lines: list[str]) -> list[str]:
    """``lines`` with the ``|`` of running text escaped (see the module docstring)."""
    out: list[str] = []
    literal_indent: int | None = None  # inside a literal block: the indent of its parent
    doctest = False
    pending_literal: int | None = None
    for line in lines:
        stripped = line.strip()
        if literal_indent is not None:
            if stripped and _indent(line) <= literal_indent:
                literal_indent = None
            else:
                out.append(line)
                continue
        if pending_literal is not None:
            if not stripped:
                out.append(line)
                continue
            if _indent(line) > pending_literal:
                literal_indent = pending_literal
                pending_literal = None
                out.append(line)
                continue
            pending_literal = None
        if doctest:
            if not stripped:
                doctest = False
            out.append(line)
            continue
        if stripped.startswith(">>>"):
            doctest = True
            out.append(line)
            continue
        out.append(_escape_text(line))
        if stripped.endswith("::") and not stripped.startswith(".."):
            pending_literal = _indent(line)
        elif stripped.startswith("..") and "::" in stripped:
            pending_literal = _indent(line)  # a directive's content is left alone too
    return out


def process_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    lines[:] = escape_bars(lines)


def setup(app):
    # before numpydoc (priority 500) turns the sections into reST
    app.connect("autodoc-process-docstring", process_docstring, priority=400)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
