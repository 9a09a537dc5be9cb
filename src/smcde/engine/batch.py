"""Batches of closed-loop runs: B variants of one scenario, metrics per variant.

``simulate_batch(scenario, {"plant.b": b_values, "controller.eta": eta_values})``
runs the compiled loop of :mod:`smcde.kernel` once per row, in parallel threads,
and returns the tracking metrics per variant without storing trajectories, so
memory grows with B only through the metrics. Each variant runs exactly the code
of :func:`smcde.simulate` with its values, so the metrics equal those of
one-by-one runs (to summation rounding).

With ``controller.b_hat = "estimate"`` the estimate is computed once, on the
nominal scenario, and every variant's controller uses it: a robustness study
asks how a controller tuned on the nominal plant copes with other plants.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ..model.auxiliary import lambda1_rows, zoh_discretization
from .checkpoint import Checkpoint
from .inputs import LoopInputs, loop_inputs
from ..errors import ScenarioError
from .kernel import METRIC_FIELDS, run_batch
from ..scenario.spec import Scenario
from ..scenario.schema import suggest
from .simulate import resolve_controller

__all__ = ["BatchResult", "simulate_batch", "VARIABLE_KEYS", "BATCH_METRICS", "prepare_batch",
           "run_prepared", "hurwitz_rows", "chunk_name", "load_chunk"]

#: Keys a batch can vary; vector keys take (B, n) arrays.
VARIABLE_KEYS = ("plant.b", "controller.b_hat", "plant.u_max", "plant.u_min", "controller.eta",
                 "controller.k", "controller.c", "controller.m", "controller.boundary_layer",
                 "plant.disturbance_scale", "plant.x0")
_VECTOR_KEYS = ("controller.c", "controller.m", "plant.x0")

#: Metric names of a batch result (the scalar ``metrics.json`` keys, and more).
BATCH_METRICS = ("rms_tracking_error", "max_abs_tracking_error", "rms_tracking_error_second_half",
                 "max_abs_tracking_error_second_half", "time_to_accuracy", "saturated_fraction",
                 "control_total_variation", "max_abs_lambda_1", "integral_squared_error",
                 "diverged", "diverged_at", "success", "authority_exceeds_disturbance",
                 "eta_covers_disturbance")


@dataclass(frozen=True)
class BatchResult:
    """Metrics of B variants of a scenario.

    Attributes
    ----------
    scenario : Scenario
        The nominal scenario.
    variants : dict of str to ndarray
        The varied values, shape (B,) or (B, n), as given, plus ``plant.u_min`` when it
        was derived from a varied ``plant.u_max`` (symmetric actuator).
    metrics : dict of str to ndarray, shape (B,)
        See :data:`BATCH_METRICS`. ``time_to_accuracy`` is NaN where never reached;
        ``success`` means not diverged and max |y - y_d| <= mu over the second half;
        ``integral_squared_error`` is sum (y - y_d)^2 Ts.
    b_hat : float
        The nominal controller's b_hat (used where ``controller.b_hat`` is not varied).
    params_hat : dict of str to float
        The controller's values of f's parameters (estimated or ``controller.params``).
    """

    scenario: Scenario
    variants: dict[str, NDArray]
    metrics: dict[str, NDArray]
    b_hat: float
    params_hat: dict[str, float]

    @property
    def size(self) -> int:
        """B."""
        return len(self.metrics["success"])

    def scenario_of(self, index: int) -> Scenario:
        """The scenario of one variant, to re-run it with :func:`smcde.simulate`."""
        values = {}
        for key, column in self.variants.items():
            value = column[index]
            if key == "plant.disturbance_scale":
                raise ScenarioError("plant.disturbance_scale has no scenario key; scale "
                                    "plant.disturbance by hand")
            values[key] = value.tolist() if np.ndim(value) else float(value)
        # the controller every variant ran with: b_hat and f-hat parameters pinned, so
        # neither a defaulted b_hat (= b) nor a new estimation changes them
        values.setdefault("controller.b_hat", self.b_hat)
        if self.params_hat:
            values["controller.params"] = dict(self.params_hat)
        return self.scenario.with_values(values)


@dataclass(frozen=True)
class PreparedBatch:
    """Per-variant kernel arguments (see :func:`prepare_batch`)."""

    inputs: LoopInputs
    arrays: dict[str, np.ndarray]
    disturbance_bound: float
    derived: dict[str, np.ndarray]
    params_hat: dict[str, float]

    @property
    def size(self) -> int:
        return len(self.arrays["b"])


def _column(key: str, values: ArrayLike, size: int | None, n: int) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"variants[{key!r}]: expected numbers, got {values!r:.60}") from None
    vector = key in _VECTOR_KEYS
    if arr.ndim != (2 if vector else 1) or (vector and arr.shape[1] != n):
        shape = f"(B, {n})" if vector else "(B,)"
        raise ScenarioError(f"variants[{key!r}]: shape {arr.shape}, expected {shape}")
    if size is not None and arr.shape[0] != size:
        raise ScenarioError(f"variants[{key!r}]: {arr.shape[0]} rows, expected {size} like "
                            "the other keys")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1))
        raise ScenarioError(f"variants[{key!r}]: non-finite values at rows {bad[:5].tolist()}")
    return arr


_RULES: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]] = {
    "plant.b": (lambda a: a != 0, "nonzero"),
    "controller.b_hat": (lambda a: a != 0, "nonzero"),
    "plant.u_max": (lambda a: a > 0, "positive"),
    "plant.u_min": (lambda a: a < 0, "negative"),
    "controller.eta": (lambda a: a >= 0, ">= 0"),
    "controller.k": (lambda a: a >= 0, ">= 0"),
    "controller.boundary_layer": (lambda a: a > 0, "positive"),
    "plant.disturbance_scale": (lambda a: np.ones_like(a, dtype=bool), "any number"),
    "controller.m": (lambda a: np.all(a > 0, axis=1), "positive in every column"),
    "controller.c": (lambda a: hurwitz_rows(a), "positive, c_n = 1 and Hurwitz"),
    "plant.x0": (lambda a: np.ones(len(a), dtype=bool), "finite"),
}


def hurwitz_rows(c: np.ndarray) -> np.ndarray:
    """Per row of c (B, n): positive, c_n = 1, and c_n s^(n-1) + ... + c_1 Hurwitz."""
    ok = np.all(c > 0, axis=1) & (c[:, -1] == 1.0)
    n = c.shape[1]
    if n > 1:
        companion = np.zeros((len(c), n - 1, n - 1))
        companion[:, 0, :] = -c[:, -2::-1]
        companion[:, np.arange(1, n - 1), np.arange(n - 2)] = 1.0
        ok &= np.all(np.linalg.eigvals(companion).real < 0, axis=1)
    return ok


def prepare_batch(scenario: Scenario, variants: Mapping[str, ArrayLike]) -> PreparedBatch:
    """Validate variants and build every per-variant kernel argument.

    Raises
    ------
    ScenarioError
        Unknown key, wrong shape, rows that disagree, or an invalid value (the
        message names the key, the first bad rows and the expectation).
    """
    if not variants:
        raise ScenarioError("variants: give at least one key, e.g. {'plant.b': [20.0, 23.0]}")
    n = scenario.plant.order
    cols: dict[str, np.ndarray] = {}
    size = None
    for key, values in variants.items():
        if key not in VARIABLE_KEYS:
            raise ScenarioError(f"variants[{key!r}]: not a batch key{suggest(key, VARIABLE_KEYS)}"
                                f"; batch keys: {', '.join(VARIABLE_KEYS)}")
        cols[key] = _column(key, values, size, n)
        size = len(cols[key])
        if size == 0:
            raise ScenarioError(f"variants[{key!r}]: no rows; give at least one variant")
        ok, expected = _RULES[key]
        bad = np.flatnonzero(~ok(cols[key]))
        if bad.size:
            raise ScenarioError(f"variants[{key!r}]: rows {bad[:5].tolist()} (e.g. "
                                f"{cols[key][bad[0]].tolist()}) are invalid: expected {expected}")
    b_hat, params_hat, _ = resolve_controller(scenario)
    inp = loop_inputs(scenario, b_hat=b_hat, params_hat=params_hat)

    def get(key: str, default) -> np.ndarray:
        if key in cols:
            return np.ascontiguousarray(cols[key])
        return np.ascontiguousarray(np.broadcast_to(default, (size, *np.shape(default))))

    u_max = get("plant.u_max", inp.u_max)
    if "plant.u_max" in cols and "plant.u_min" not in cols and scenario.plant.u_min == \
            -scenario.plant.u_max:
        u_min = -u_max  # a symmetric actuator stays symmetric
        derived = {"plant.u_min": u_min}
    else:
        derived = {}
        u_min = get("plant.u_min", inp.u_min)
    if np.any(u_min >= u_max):
        raise ScenarioError("variants: u_min must stay below u_max in every row")
    m = get("controller.m", np.array(scenario.controller.m))
    rows, phi_m, gamma = _auxiliary(m, inp.ts, scenario.controller.auxiliary)
    arrays = {
        "x0": get("plant.x0", inp.x0), "b": get("plant.b", inp.b),
        "b_hat": get("controller.b_hat", inp.b_hat), "u_min": u_min, "u_max": u_max,
        "eta": get("controller.eta", inp.eta), "k": get("controller.k", inp.k),
        "c": get("controller.c", inp.c), "rows": rows, "phi_m": phi_m, "gamma": gamma,
        "phi_bl": get("controller.boundary_layer", inp.phi_bl),
        "d_scale": get("plant.disturbance_scale", 1.0),
    }
    bound = scenario.plant.disturbance_bound
    if bound is None:
        bound = float(np.max(np.abs(inp.d_fine)))
    return PreparedBatch(inputs=inp, arrays=arrays, disturbance_bound=float(bound),
                         derived=derived, params_hat=dict(params_hat))


def _auxiliary(m: np.ndarray, ts: float, active: bool) -> tuple[np.ndarray, ...]:
    """rows, Phi and Gamma for every variant, computed once per distinct m.

    The same quantities as :func:`smcde.auxiliary.lambda1_rows` and
    :func:`smcde.auxiliary.zoh_discretization`, for a stack of m at once.
    """
    unique, inverse = np.unique(m, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if len(unique) == 1:
        rows = lambda1_rows(unique[0])[None]
        phi, gamma = (a[None] for a in zoh_discretization(unique[0], ts))
    else:
        rows, phi, gamma = _auxiliary_stack(unique, ts)
    if not active:
        gamma = np.zeros_like(gamma)
    return (np.ascontiguousarray(rows[inverse]), np.ascontiguousarray(phi[inverse]),
            np.ascontiguousarray(gamma[inverse]))


def _auxiliary_stack(m: np.ndarray, ts: float) -> tuple[np.ndarray, ...]:
    count, n = m.shape
    a = np.zeros((count, n, n))
    a[:, np.arange(n), np.arange(n)] = -m
    a[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    rows = np.empty((count, n + 1, n))
    power = np.broadcast_to(np.eye(n), (count, n, n))
    for i in range(n + 1):
        rows[:, i] = power[:, 0]
        power = power @ a
    aug = np.zeros((count, n + 1, n + 1))
    aug[:, :n, :n] = a * ts
    aug[:, n - 1, n] = ts
    big = expm(aug)
    return rows, big[:, :n, :n], big[:, :n, n]


def run_prepared(prep: PreparedBatch, start: int = 0, stop: int | None = None
                 ) -> dict[str, np.ndarray]:
    """Run rows ``start:stop`` of a prepared batch; returns the metrics of those rows."""
    inp, a = prep.inputs, prep.arrays
    sl = slice(start, prep.size if stop is None else stop)
    rows = len(a["b"][sl])
    n = inp.x0.shape[0]
    metrics = np.empty((rows, len(METRIC_FIELDS)))
    final = np.empty((rows, n))
    status = np.empty(rows, dtype=np.int64)
    part = {k: np.ascontiguousarray(v[sl]) for k, v in a.items()}
    run_batch(part["x0"], part["b"], part["b_hat"], part["u_min"], part["u_max"], part["eta"],
              part["k"], part["c"], part["rows"], part["phi_m"], part["gamma"], inp.kind,
              part["phi_bl"], inp.yd, inp.d_fine, part["d_scale"], inp.ts, inp.substeps,
              inp.limit, inp.program.code, inp.program.consts, inp.p_true, inp.p_hat, inp.mu,
              metrics, final, status)
    return _metrics(metrics, status, part, inp, prep.disturbance_bound)


def _metrics(raw: np.ndarray, status: np.ndarray, part: dict[str, np.ndarray],
             inp: LoopInputs, bound: float) -> dict[str, np.ndarray]:
    f = {name: raw[:, i] for i, name in enumerate(METRIC_FIELDS)}
    count = inp.yd.shape[0]
    samples = f["samples"]
    last = f["last_outside"]
    tta = np.where(last < 0, 0.0, (last + 1) * inp.ts)
    tta[last >= count - 1] = np.nan
    diverged = status != 0
    tta[diverged] = np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        out = {
            "rms_tracking_error": np.sqrt(f["sum_sq"] / samples),
            "max_abs_tracking_error": f["max_abs"].copy(),
            "rms_tracking_error_second_half": np.sqrt(f["sum_sq_half"] / f["count_half"]),
            "max_abs_tracking_error_second_half": np.where(f["count_half"] > 0,
                                                           f["max_abs_half"], np.nan),
            "time_to_accuracy": tta,
            "saturated_fraction": f["saturated"] / samples,
            "control_total_variation": f["total_variation"].copy(),
            "max_abs_lambda_1": f["max_abs_lambda_1"].copy(),
            "integral_squared_error": f["sum_sq"] * inp.ts,
        }
    scaled = bound * np.abs(part["d_scale"])
    out["diverged"] = diverged
    out["diverged_at"] = f["diverged_at"].copy()
    out["success"] = ~diverged & (out["max_abs_tracking_error_second_half"] <= inp.mu)
    authority = np.abs(part["b"]) * np.minimum(part["u_max"], -part["u_min"])
    out["authority_exceeds_disturbance"] = authority > scaled
    out["eta_covers_disturbance"] = part["eta"] >= scaled
    return out


def simulate_batch(scenario: Scenario, variants: Mapping[str, ArrayLike], *,
                   workers: int | None = None, chunk_size: int = 8192,
                   progress: Callable[[int, int], None] | None = None,
                   scheduler: object | None = None,
                   checkpoint: Checkpoint | None = None) -> BatchResult:
    """Run B variants of a scenario and return their metrics.

    Parameters
    ----------
    scenario : Scenario
    variants : mapping of str to array_like
        Dotted keys of :data:`VARIABLE_KEYS` to arrays with B rows ((B, n) for
        ``controller.c``, ``controller.m``, ``plant.x0``). ``plant.disturbance_scale``
        multiplies d(t) (and D). Varying ``plant.u_max`` of a symmetric actuator
        alone keeps it symmetric.
    workers : int, optional
        Threads on this machine (default: all cores).
    chunk_size : int
        Variants per call of the kernel (progress is reported per chunk).
    progress : callable, optional
        ``progress(done, total)`` after each chunk.
    scheduler : str or dask.distributed.Client, optional
        Run the chunks on a Dask cluster (see :mod:`smcde.cluster`).
    checkpoint : Checkpoint, optional
        Save every completed chunk there, and reuse the chunks already saved.

    Returns
    -------
    BatchResult

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("liu-motor").with_values({"simulation.t_final": 1.0})
    >>> res = smcde.simulate_batch(sc, {"plant.b": [100.0, 133.0, 160.0]})
    >>> res.metrics["success"].tolist()
    [True, True, True]
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ScenarioError(f"chunk_size = {chunk_size!r}: expected a positive integer")
    prep = prepare_batch(scenario, variants)
    if scheduler is not None:
        from .cluster import run_on_dask
        metrics = run_on_dask(scenario, prep, scheduler, chunk_size=max(chunk_size, 1000),
                              progress=progress, checkpoint=checkpoint)
    else:
        metrics = _run_local(prep, workers, chunk_size, progress, checkpoint)
    given = {k: np.asarray(v, dtype=float) for k, v in variants.items()}
    return BatchResult(scenario=scenario, variants={**given, **prep.derived}, metrics=metrics,
                       b_hat=prep.inputs.b_hat, params_hat=prep.params_hat)


def chunk_name(start: int) -> str:
    """Checkpoint part name of the chunk starting at row ``start``."""
    return f"chunk_{start:012d}"


def load_chunk(checkpoint: Checkpoint | None, start: int, rows: int
               ) -> dict[str, np.ndarray] | None:
    """A saved chunk of ``rows`` rows, or None; a chunk of another size is an error."""
    part = checkpoint.load(chunk_name(start)) if checkpoint else None
    if part is not None and any(len(v) != rows for v in part.values()):
        raise ScenarioError(f"--resume: the saved chunk at row {start} in "
                            f"{checkpoint.directory} has another size than {rows} rows "
                            "(other chunk size?); run without --resume")
    return part


def _run_local(prep: PreparedBatch, workers: int | None, chunk_size: int,
               progress: Callable[[int, int], None] | None,
               checkpoint: Checkpoint | None) -> dict[str, np.ndarray]:
    import numba

    previous = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(max(1, min(int(workers), numba.config.NUMBA_NUM_THREADS)))
    try:
        parts = []
        for start in range(0, prep.size, chunk_size):
            part = load_chunk(checkpoint, start, min(chunk_size, prep.size - start))
            if part is None:
                part = run_prepared(prep, start, start + chunk_size)
                if checkpoint:
                    checkpoint.save(chunk_name(start), part)
            parts.append(part)
            if progress is not None:
                progress(min(start + chunk_size, prep.size), prep.size)
    finally:
        numba.set_num_threads(previous)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
