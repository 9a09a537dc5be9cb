"""Reports: figures, output folders (atomic files, metrics.json, comparison.json) and
``smcde reproduce`` with its REPORT.md."""

from .reproduce import Reproduction, reproduce

__all__ = ["Reproduction", "reproduce"]
