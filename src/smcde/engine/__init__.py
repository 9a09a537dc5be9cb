"""The engine: a resolved problem -> the compiled program of f, the kernel, one run,
batches of runs (locally or on a Dask cluster), and the metrics of the kernel's
accumulators."""

from .batch import BatchResult, run_variants
from .metrics import Metrics, compute_metrics
from .simulate import SimulationResult, csv_columns, run_problem

__all__ = ["BatchResult", "Metrics", "SimulationResult", "compute_metrics", "csv_columns",
           "run_problem", "run_variants"]
