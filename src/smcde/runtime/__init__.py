"""Infrastructure below the computations: checkpoints of partial results, the output
folder's lock, memory predicted before a run, Dask clusters, thread policy, and the one
check of a public function's arguments (:mod:`smcde.runtime.arguments`).

Nothing here knows the control problem; the engine, the estimation and the studies
use it, and it imports only :mod:`smcde.errors` and :mod:`smcde.files`.
"""

__all__: list[str] = []
