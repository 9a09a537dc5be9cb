"""Step-response metrics, when the reference is constant from some time on.

With t_s the first sample from which y_d stays at one value r to the end of the run
(and at least a quarter of the run left), the step goes from y_0 = y(t_s) to r:

* ``overshoot``: max over t >= t_s of (y - r) sign(r - y_0), as a percentage of
  |r - y_0| (0 when y never passes r);
* ``rise_time``: from the first crossing of y_0 + 10 % (r - y_0) to the first
  crossing of y_0 + 90 % (r - y_0) after it (None if y never gets there);
* ``settling_time``: from t_s to the first sample after which |y - r| <= mu for the
  rest of the run (None if it never stays there).

No step metrics (None) when y_d is never constant, or the step |r - y_0| is within
mu (nothing to rise to).
"""

from __future__ import annotations

import numpy as np

__all__ = ["step_metrics", "constant_from"]


def constant_from(yd: np.ndarray, rtol: float = 1e-12) -> int | None:
    """The first index from which ``yd`` stays at its final value, or None."""
    final = yd[-1]
    off = np.abs(yd - final) > rtol * max(1.0, abs(final))
    if not off.any():
        return 0
    last = int(np.flatnonzero(off)[-1]) + 1
    return last if last < len(yd) else None


def step_metrics(t: np.ndarray, y: np.ndarray, yd: np.ndarray, mu: float) -> dict | None:
    """``{"start", "target", "overshoot", "rise_time", "settling_time"}`` or None.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 10001)
    >>> m = step_metrics(t, 1 - np.exp(-t), np.ones_like(t), 0.01)
    >>> round(m["rise_time"], 3), round(m["settling_time"], 3), m["overshoot"]
    (2.197, 4.606, 0.0)
    """
    start = constant_from(yd)
    if start is None or 4 * (len(t) - 1 - start) < len(t) - 1:
        return None
    r, y0 = float(yd[-1]), float(y[start])
    step = r - y0
    if abs(step) <= mu:
        return None
    ts, ys = t[start:], y[start:]
    direction = np.sign(step)
    progress = (ys - y0) / step  # 0 at the start, 1 at the target
    overshoot = max(0.0, float(np.max((ys - r) * direction)) / abs(step) * 100.0)
    rise = None
    above10 = np.flatnonzero(progress >= 0.1)
    if above10.size:
        above90 = np.flatnonzero(progress[above10[0]:] >= 0.9)
        if above90.size:
            rise = float(ts[above10[0] + above90[0]] - ts[above10[0]])
    outside = np.flatnonzero(np.abs(ys - r) > mu)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] + 1 < len(ts):
        settle = float(ts[outside[-1] + 1] - ts[0])
    else:
        settle = None
    return {"start": float(ts[0]), "target": r, "overshoot": overshoot, "rise_time": rise,
            "settling_time": settle}
