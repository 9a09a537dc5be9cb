"""Memory a run needs, predicted before it allocates, and the limit it must stay under.

Every entry point that allocates in proportion to the size of a run calls
:func:`check_memory` with an estimate from this module before it allocates:
:func:`smcde.engine.simulate.run_problem` (the trajectory), :func:`smcde.simulate_batch`
(variants x metrics), :func:`smcde.estimate` (population x samples) and
:func:`smcde.tune` (population x plants per generation); the command line checks the
same estimates before it resolves a scenario. An estimate above the limit raises
:class:`~smcde.errors.ScenarioError` naming the estimate, the limit and the keys or
options that shrink the run, instead of a ``MemoryError`` (or the machine swapping)
later.

The limit is :data:`DEFAULT_FRACTION` of the physical memory unless a
``with memory_limit(...)`` block (the command line's ``--max-memory``) sets another.

The bytes per sample (or per variant, per population member and sample) are
calibrated with ``tracemalloc`` on medium runs (50 000 samples, orders 2 to 12,
1 to 8 RK4 substeps; 100 000 variants) and rounded up by about 10 %: they count every
copy the code makes (kernel outputs, the frozen result, the metrics' temporaries, the
``trajectory.csv`` table and the figures), not only the logged arrays.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError

__all__ = ["DEFAULT_FRACTION", "MemoryEstimate", "physical_memory", "default_memory_limit",
           "memory_limit", "current_memory_limit", "parse_size", "format_bytes",
           "simulation_bytes", "batch_bytes", "estimation_bytes", "comparison_bytes",
           "tune_bytes", "check_memory"]

#: Share of the physical memory a run may use unless told otherwise.
DEFAULT_FRACTION = 0.5

_DOUBLE = 8
# float64 values per sample of a single run, calibrated (see the module docstring): the run,
# its metrics and trajectory.csv measured ~ 20 + 5 n + 2 S; with the figures ~ 76 + 7.2 n + 2 S
_RUN = (26.0, 6.0, 2.5)        # constant, per state, per RK4 substep
_FIGURES = (84.0, 8.0, 2.0)
# float64 values per variant of a batch: kernel inputs (x0, c, rows of A^0..A^n, the ZOH
# matrices of Eq. 11, gains), the sampled columns and the metrics (and their concatenation);
# measured 50 (n = 2) and 366 (n = 12)
_VARIANT = (40.0, 4.0, 2.3)    # constant, per state, per state squared
# float64 values per population member and sample of J (Eq. 10): measured 2.0 (equation
# error: residuals and their squares) and n + 2.4 (output error: the simulated states too)
_EQUATION_ERROR = 3.0
_OUTPUT_ERROR_EXTRA = 3.0      # plus n

_LIMIT: contextvars.ContextVar[int | None] = contextvars.ContextVar("smcde_memory_limit",
                                                                    default=None)
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([KMGT]?)(?:I?B)?\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class MemoryEstimate:
    """The predicted memory of a run.

    Attributes
    ----------
    bytes : int
        Predicted peak bytes.
    what : str
        What the number counts, e.g. ``simulate: 2000001 samples x 171 values x 8 bytes``.
    keys : tuple of str
        The scenario keys and command-line options that shrink the run.
    """

    bytes: int
    what: str
    keys: tuple[str, ...]


def physical_memory() -> int | None:
    """Bytes of physical memory (``SC_PAGE_SIZE * SC_PHYS_PAGES``), or None if unknown."""
    try:
        size = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # not POSIX, or the name is unknown
        return None
    return size if size > 0 else None


def default_memory_limit() -> int | None:
    """:data:`DEFAULT_FRACTION` of the physical memory (None: unknown, no limit)."""
    total = physical_memory()
    return None if total is None else int(DEFAULT_FRACTION * total)


def current_memory_limit() -> int | None:
    """The limit in force: the innermost :func:`memory_limit`, else the default."""
    limit = _LIMIT.get()
    return default_memory_limit() if limit is None else limit


@contextlib.contextmanager
def memory_limit(limit: int | str | None) -> Iterator[int | None]:
    """Use another memory limit inside the block (None keeps the one in force).

    Parameters
    ----------
    limit : int, str or None
        Bytes, or a size such as ``"4G"`` (see :func:`parse_size`).

    Examples
    --------
    >>> with memory_limit("1M"):
    ...     current_memory_limit()
    1048576
    """
    if limit is None:
        yield current_memory_limit()
        return
    value = parse_size(limit) if isinstance(limit, str) else int(limit)
    if value <= 0:
        raise ScenarioError(f"memory limit = {limit!r}: expected a positive size")
    token = _LIMIT.set(value)
    try:
        yield value
    finally:
        _LIMIT.reset(token)


#: Sizes from 1 EiB up are refused: far beyond any machine, and near the end of int64.
MAX_SIZE = 2**60


def parse_size(text: str) -> int:
    """Bytes of a size: a number with an optional K, M, G or T (powers of 1024).

    ``B`` and ``iB`` may follow (``4G``, ``4GB`` and ``4GiB`` are all 4 * 2**30).

    Raises
    ------
    ValueError
        If the text is not such a size, or it is 0.

    Examples
    --------
    >>> parse_size("512M"), parse_size("1.5G"), parse_size("1000")
    (536870912, 1610612736, 1000)
    """
    match = _SIZE.match(str(text))
    if not match:
        raise ValueError(f"expected a size such as 4G, 512M or a number of bytes, got {text!r}")
    value = float(match.group(1)) * _UNITS[match.group(2).upper()]
    if not value < MAX_SIZE:  # a 400-digit number is inf as a float, and no machine's size
        raise ValueError(f"expected a size below 2**60 bytes (1 EiB), got {_shown(text)}")
    if int(value) <= 0:
        raise ValueError(f"expected a size above 0, got {text!r}")
    return int(value)


def _shown(text: object, limit: int = 40) -> str:
    """``repr(text)``, shortened to ``limit`` characters."""
    out = repr(text)
    return out if len(out) <= limit else out[:limit - 4] + "...'"


def format_bytes(size: float) -> str:
    """``1.5 GiB``, ``12 MiB``, ``800 bytes``."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{int(size)} bytes"


def _grid(scenario_or_problem) -> tuple[int, int, int]:
    """Samples N, order n and RK4 substeps S (1 for a scenario's "auto")."""
    if hasattr(scenario_or_problem, "yd"):  # a resolved Problem
        p = scenario_or_problem
        return int(p.yd.shape[0]), int(p.order), int(p.substeps)
    sim = scenario_or_problem.simulation
    substeps = sim.substeps if isinstance(sim.substeps, int) else 1
    return int(sim.n_samples), int(scenario_or_problem.plant.order), int(substeps)


_RUN_KEYS = ("simulation.t_final", "simulation.sample_time", "simulation.substeps")


def _run_values(n: int, substeps: int, sensor, coefficients: tuple[float, float, float]
                ) -> float:
    a, per_state, per_substep = coefficients
    values = a + per_state * n + per_substep * substeps
    if sensor is not None and sensor.present:  # measurement and x_hat, logged and copied
        values += per_state * (len(sensor.measured) + n)
    return values


def simulation_bytes(scenario_or_problem, *, figures: bool = False, runs: int = 1
                     ) -> MemoryEstimate:
    """Memory of closed-loop runs of N samples (every copy, see the module docstring).

    A scenario with ``simulation.substeps = "auto"`` counts one substep (the number
    is known once resolved): check a resolved :class:`~smcde.model.problem.Problem`
    again before it runs.

    Parameters
    ----------
    scenario_or_problem : Scenario or Problem
    figures : bool
        Include the figures of :func:`smcde.reports.write_simulation` (the run, its
        metrics and ``trajectory.csv`` are always counted).
    runs : int
        Trajectories kept at once (e.g. one per variant of ``smcde compensation``,
        which draws them all); the figures' extra memory counts once.
    """
    count, n, substeps = _grid(scenario_or_problem)
    scenario = getattr(scenario_or_problem, "scenario", scenario_or_problem)
    sensor = getattr(scenario, "sensor", None)
    run = _run_values(n, substeps, sensor, _RUN)
    values = runs * run + (_run_values(n, substeps, sensor, _FIGURES) - run if figures else 0)
    outputs = ", with figures" if figures else ""
    kept = f"{runs} runs" if runs != 1 else "a run"
    return MemoryEstimate(int(count * values * _DOUBLE),
                          f"{kept} of {count} samples x {values / runs:.0f} values x 8 bytes "
                          f"(order {n}, {substeps} RK4 substeps{outputs})", _RUN_KEYS)


def _variant_values(n: int) -> float:
    a, per_state, per_square = _VARIANT
    return a + per_state * n + per_square * n * n


def batch_bytes(problem, variants: Mapping | int, *, keys: tuple[str, ...] = ()
                ) -> MemoryEstimate:
    """Memory of a batch: B variants x (kernel inputs + metrics), plus the shared signals.

    Parameters
    ----------
    problem : Scenario or Problem
    variants : mapping of str to array_like, or int
        The variants (B is the length of the first column), or B itself.
    keys : tuple of str
        What shrinks B (default ``--samples``).
    """
    if isinstance(variants, Mapping):
        try:
            first = next(iter(variants.values()), ())
            size = int(np.shape(first)[0]) if np.ndim(first) else 0
        except (TypeError, ValueError, IndexError):  # prepare_batch names the bad column
            size = 0
    else:
        size = int(variants)
    count, n, substeps = _grid(problem)
    per_variant = _variant_values(n)
    shared = count * (n + 3 + 2 * substeps)  # y_d^(0..n), t, d, d at the RK4 stages
    return MemoryEstimate(int((size * per_variant + shared) * _DOUBLE),
                          f"a batch of {size} variants x {per_variant:.0f} values x 8 bytes "
                          f"(order {n}) and {count} samples of shared signals",
                          keys or ("--samples",))


def estimation_bytes(scenario, data=None) -> MemoryEstimate:
    """Memory of an estimation: population x samples of J (Eq. 10), and the data.

    Parameters
    ----------
    scenario : Scenario
    data : EquationErrorData or OutputErrorData, optional
        The data (their length and form); default the experiment of ``[estimation]``.
    """
    spec, n = scenario.estimation, int(scenario.plant.order)
    output_error = data is not None and hasattr(data, "y")
    samples = int(len(data.t)) if data is not None else int(spec.samples)
    per = (n + _OUTPUT_ERROR_EXTRA) if output_error else _EQUATION_ERROR
    population = int(spec.population)
    total = (population * samples * per + samples * (3 * n + 20)) * _DOUBLE
    source = "estimation.samples" if data is None else "fewer rows of the data (--data)"
    return MemoryEstimate(int(total),
                          f"an estimation of {population} candidates x {samples} samples x "
                          f"{per:.0f} values x 8 bytes",
                          ("estimation.population", source))


def comparison_bytes(scenario, repeats: int | None = None) -> MemoryEstimate:
    """Memory of a DE-versus-PSO comparison over R seeds: one estimation at a time (see
    :func:`estimation_bytes`), and what every seed keeps for both methods: its history of
    G + 1 best J, its estimate of k parameters, its evaluation count and wall time."""
    spec = scenario.estimation
    repeats = int(spec.repeats if repeats is None else repeats)
    one = estimation_bytes(scenario)
    kept = 2 * (int(spec.generations) + 1 + max(1, len(spec.parameters or ())) + 2)
    total = one.bytes + repeats * kept * _DOUBLE
    return MemoryEstimate(int(total), f"a comparison of {repeats} seeds x 2 methods x "
                                      f"{kept // 2} values x 8 bytes, and {one.what}",
                          ("--repeats", "estimation.generations") + one.keys)


def tune_bytes(scenario) -> MemoryEstimate:
    """Memory of a tune run: every generation is a batch of population x plants x noise
    seeds variants."""
    spec = scenario.tune
    seeds = int(getattr(spec, "noise_seeds", 1))
    size = int(spec.population) * max(int(spec.plants), 1) * seeds
    est = batch_bytes(scenario, size, keys=("tune.population", "tune.plants",
                                            *(("tune.noise_seeds",) if seeds > 1 else ()),
                                            "simulation.t_final"))
    return MemoryEstimate(est.bytes, f"tune: {spec.population} candidates x "
                                     f"{max(spec.plants, 1)} plants"
                                     + (f" x {seeds} noise seeds" if seeds > 1 else "")
                                     + f", {est.what}", est.keys)


def check_memory(*estimates: MemoryEstimate, limit: int | None = None) -> None:
    """Refuse a run whose largest estimate is above the memory limit.

    Parameters
    ----------
    *estimates : MemoryEstimate
        The stages of a run (they run one after the other: the largest counts).
    limit : int, optional
        Bytes; default :func:`current_memory_limit`.

    Raises
    ------
    ScenarioError
        The estimate, the limit and the keys or options that make the run smaller.

    Examples
    --------
    >>> check_memory(MemoryEstimate(10, "ten bytes", ("x",)), limit=100)
    """
    if not estimates:
        return
    default = limit is None and _LIMIT.get() is None
    limit = current_memory_limit() if limit is None else limit
    worst = max(estimates, key=lambda e: e.bytes)
    if limit is None or worst.bytes <= limit:
        return
    total = physical_memory()
    where = (f"{100 * DEFAULT_FRACTION:.0f} % of the {format_bytes(total)} of physical memory"
             if default and total else "set with --max-memory")
    keys = list(worst.keys)
    change = ", ".join(keys[:-1]) + " or " + keys[-1] if len(keys) > 1 else keys[0]
    raise ScenarioError(
        f"memory: this run needs about {format_bytes(worst.bytes)} ({worst.what}), above the "
        f"limit of {format_bytes(limit)} ({where}); to make it smaller change {change}, or "
        "raise the limit with --max-memory (smcde.runtime.resources.memory_limit in Python)")
