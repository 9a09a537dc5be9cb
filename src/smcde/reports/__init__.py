"""Reports: figures, output folders (atomic files, metrics.json, comparison.json) and
``smcde reproduce`` with its REPORT.md (:mod:`smcde.reports.reproduce`)."""

__all__: list[str] = []
