"""One sample's update of the compensation states (lambda, xi, w), compiled.

The rules of :mod:`smcde.model.laws`, in one compiled function that the stepping
controller (:class:`smcde.export.stepping.DiscreteController`) calls after each
sample, and the closed-loop kernel inlines (one implementation; a replay of a logged
run reproduces every state, tested).
"""

from __future__ import annotations

from numba import njit

__all__ = ["advance", "saturate"]


@njit(cache=True, error_model="numpy")
def saturate(v, u_min, u_max):
    """u = sat(v)."""
    return u_max if v > u_max else (u_min if v < u_min else v)


# inlined into the closed loop (Numba IR), like the control law: no call at every sample
@njit(cache=True, error_model="numpy", inline="always")
def advance(law, comp, lam, lam_new, phi_m, gamma, b_hat, du, dead, ts, kappa, xi_min, sigma,
            xi, w, gain2, k_aw, v, u_min, u_max):
    """lambda <- Phi lambda + Gamma drive (Eq. 11, in place), and the new xi and w.

    ``drive`` is b_hat delta_u, or its part beyond the dead zone (compensation code 2);
    xi is the ``chen-ge-ren`` state (code 3), w the super-twisting integral (law 1,
    clamped for code 5). Returns (xi, w).
    """
    n = lam.shape[0]
    drive = b_hat * du
    if comp == 2:  # deadzone: only the deficit beyond the threshold drives Eq. 11
        excess = abs(du) - dead
        drive = b_hat * (excess if du > 0 else -excess) if excess > 0 else 0.0
    for r in range(n):
        total = 0.0
        for j in range(n):
            total += phi_m[r, j] * lam[j]
        lam_new[r] = total + gamma[r] * drive
    for r in range(n):
        lam[r] = lam_new[r]
    if comp == 3:  # chen-ge-ren, semi-implicit: the decay terms at the new xi
        dv = b_hat * du
        rho = (abs(sigma * dv) + 0.5 * dv * dv) / (xi * xi) if abs(xi) >= xi_min else 0.0
        xi = (xi + ts * dv) / (1.0 + ts * (kappa + rho))
    if law == 1:
        step = -ts * gain2 * (1.0 if sigma > 0 else (-1.0 if sigma < 0 else 0.0))
        if comp == 5 and ((v > u_max and b_hat * step > 0) or
                          (v < u_min and b_hat * step < 0)):
            step = 0.0  # clamping: do not integrate further into the limit
        w += step + ts * k_aw * b_hat * du
    return xi, w
