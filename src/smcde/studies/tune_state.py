"""The saved DE state of a tune, checked before a run resumes from it.

A state that is not intact, lies outside ``[tune.bounds]``, or whose best member's cost is
not that member's cost computed again, is refused (:class:`~smcde.errors.ResumeError`),
as is a generation, history, evaluation count or run count the run cannot have reached.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import ResumeError
from ..estimation.optimizers import FAILED

__all__ = ["state_check"]


def _progress_check(path: Path, state: dict[str, np.ndarray], rows: int, generations: int,
                    energies: np.ndarray, per_vector: int) -> None:
    """The saved generation, history, evaluation and run counts: whole, in range,
    consistent (``per_vector`` runs per gain vector: plants x noise seeds)."""
    gen, hist, nfev, runs = (state.get(k) for k in ("generation", "history", "nfev", "runs"))

    def whole(a: np.ndarray | None) -> bool:
        return a is not None and a.shape == () and a.dtype.kind in "iu"
    if not whole(gen) or not 0 <= int(gen) <= generations:
        raise ResumeError(f"cannot resume: {path}: the saved DE state is at generation "
                          f"{None if gen is None else gen.tolist()!r}, expected a whole number "
                          f"from 0 to tune.generations = {generations}")
    done = int(gen)
    if hist is None or hist.shape != (done + 1,) or hist.dtype.kind != "f" or \
            np.isnan(hist).any() or (np.diff(hist) > 0).any():
        raise ResumeError(f"cannot resume: {path}: the saved history of the best cost is not "
                          f"{done + 1} non-increasing costs (one per generation 0..{done})")
    best = float(np.min(energies))
    if not (hist[-1] == best or (best >= FAILED and np.isinf(hist[-1]))):
        raise ResumeError(f"cannot resume: {path}: the saved best cost {hist[-1]:.6g} is not "
                          f"the lowest cost of the saved population ({best:.6g})")
    if not whole(nfev) or not rows <= int(nfev) <= rows * (done + 1):
        raise ResumeError(f"cannot resume: {path}: the saved evaluation count "
                          f"{None if nfev is None else nfev.tolist()!r} is not possible after "
                          f"{done} generations of {rows} members (at most {rows * (done + 1)})")
    # the untuned gains' runs, then at most every evaluation's
    most = per_vector * (1 + int(nfev))
    if not whole(runs) or not per_vector <= int(runs) <= most:
        raise ResumeError(f"cannot resume: {path}: the saved run count "
                          f"{None if runs is None else runs.tolist()!r} is not possible after "
                          f"{int(nfev)} evaluations of {per_vector} run(s) each and the untuned "
                          f"gains' (from {per_vector} to {most})")


def state_check(names: list[str], lower: np.ndarray, upper: np.ndarray,
                 cost: Callable[[np.ndarray], np.ndarray], generations: int, per_vector: int
                 ) -> Callable[[Path, dict[str, np.ndarray]], None]:
    """A checkpoint validator: a saved DE state inside the bounds, with true energies, at a
    generation the run can have reached."""
    def check(path: Path, state: dict[str, np.ndarray]) -> None:
        pop, energies = state.get("population"), state.get("energies")
        if pop is None or energies is None or pop.ndim != 2 or pop.shape[1] != len(names) \
                or energies.shape != (pop.shape[0],) or pop.shape[0] == 0:
            raise ResumeError(f"cannot resume: {path}: the DE state holds population "
                              f"{None if pop is None else pop.shape} and energies "
                              f"{None if energies is None else energies.shape}, expected "
                              f"(NP, {len(names)}) and (NP,)")
        # SciPy's unit cube to gains, as SciPy scales them
        x = 0.5 * (lower + upper) + (pop - 0.5) * np.abs(upper - lower)
        outside = ~((pop >= 0.0) & (pop <= 1.0))  # NaN counts as outside
        if outside.any():
            row, col = np.argwhere(outside)[0]
            # the gain of a coordinate: c_2 (c_2 of one channel), eta_1 and c_1_2 (channel 1)
            gain = re.sub(r"(_\d+)+$", "", names[col])
            raise ResumeError(f"cannot resume: {path}: member {row} of the saved DE state has "
                              f"{names[col]} = {x[row, col]:.6g} outside tune.bounds.{gain} = "
                              f"[{lower[col]:g}, {upper[col]:g}]")
        if not np.all(energies >= 0.0):  # NaN too: every cost is a sum of terms >= 0
            row = int(np.flatnonzero(~(energies >= 0.0))[0])
            raise ResumeError(f"cannot resume: {path}: member {row} of the saved DE state has "
                              f"cost {energies[row]:.6g}; a cost is never negative")
        best = int(np.argmin(energies))
        saved, now = float(energies[best]), float(cost(x[best][None, :])[0])
        same = not np.isfinite(now) if saved >= FAILED else \
            bool(np.isclose(now, saved, rtol=1e-9, atol=1e-12))
        if not same:
            gains = ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, x[best]))
            raise ResumeError(f"cannot resume: {path}: the saved cost {saved:.6g} of the best "
                              f"member ({gains}) is not its cost computed now ({now:.6g})")
        _progress_check(path, state, pop.shape[0], generations, energies, per_vector)
    return check
