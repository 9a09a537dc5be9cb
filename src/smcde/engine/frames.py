"""pandas DataFrames of results (the optional extra ``smcde[pandas]``).

Every result with a table has ``to_dataframe()``; they all build it here, so the
check for pandas and its message live in one place.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import DependencyError

__all__ = ["dataframe", "require_pandas"]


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
