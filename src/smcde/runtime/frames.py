"""pandas DataFrames of results (the optional extra ``smcde[pandas]``), and their HTML.

Every result with a table has ``to_dataframe()``; they all build it here, so the
check for pandas and its message live in one place.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import DependencyError

__all__ = ["dataframe", "require_pandas", "html_table"]


def require_pandas():
    """The pandas module, or an error saying how to install it."""
    try:
        import pandas
    except ImportError:
        raise DependencyError("to_dataframe() needs pandas: "
                              "pip install \"smcde[pandas]\"") from None
    return pandas


def dataframe(columns: Mapping[str, Any], **kwargs):
    """A DataFrame of named columns (1-D arrays of one length), in the given order."""
    return require_pandas().DataFrame(dict(columns), **kwargs)


def html_table(title: str, rows) -> str:
    """A small HTML table of (name, value) rows with a caption, for ``_repr_html_``.

    Examples
    --------
    >>> html_table("run", [("b_hat", 23.0)])
    '<table><caption>run</caption><tr><th>b_hat</th><td>23</td></tr></table>'
    """
    from html import escape

    def show(value) -> str:
        return f"{value:.6g}" if isinstance(value, float) else str(value)

    body = "".join(f"<tr><th>{escape(str(k))}</th><td>{escape(show(v))}</td></tr>"
                   for k, v in rows)
    return f"<table><caption>{escape(title)}</caption>{body}</table>"
