"""The actuator of ``[actuator]`` in the compiled loop: what the plant gets from u.

Between the controller's u = sat(v) and the plant sits an actuator with a state a
(a(0) = 0), stepped on the RK4 grid h = Ts / S: over RK4 step j the plant gets
dz(a_j), held; then

    a_(j+1) = a_j + clip(alpha (u - a_j), -r h, r h),   alpha = 1 - exp(-h / tau)

(alpha = 1 without a lag: a follows u at once, up to the slew bound r), and the dead
zone dz(a) = 0 for |a| <= delta, a - delta sign(a) beyond (continuous at delta). The
lag is its exact zero-order-hold step; holding a over the RK4 step is first-order
accurate in h, so more ``simulation.substeps`` model a fast actuator better. The
controller does not know the actuator: its saturation deficit delta_u = u - v, which
drives the compensators, is that of its own command. Without ``[actuator]`` (or with
an ideal one) the plant gets u itself, bit for bit (``Shared.actuator``'s flag; a run-time
branch, so an actuator compiles no other loop).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["actuator_constants", "applied", "actuate"]


def actuator_constants(time_constant: float, rate_limit: float, dead_zone: float,
                       step: float) -> tuple[float, float, float, bool]:
    """(alpha, r h, delta, active) of an actuator for the RK4 step h; ``active`` false for
    an ideal one (then the plant gets u itself)."""
    if time_constant == 0 and math.isinf(rate_limit) and dead_zone == 0:
        return (1.0, math.inf, 0.0, False)
    alpha = 1.0 - math.exp(-step / time_constant) if time_constant > 0 else 1.0
    return (alpha, rate_limit * step, dead_zone, True)


@njit(cache=True, inline="always")
def applied(actuator, a, u):
    """The input the plant gets over an RK4 step: dz(a), or u itself (ideal)."""
    if not actuator[3]:
        return u
    delta = actuator[2]
    if a > delta:
        return a - delta
    if a < -delta:
        return a + delta
    return 0.0


@njit(cache=True, inline="always")
def actuate(actuator, a, u):
    """a after one RK4 step toward u: the lag's step, then the slew bound."""
    change = actuator[0] * (u - a)
    bound = actuator[1]
    if change > bound:
        change = bound
    elif change < -bound:
        change = -bound
    return a + change
