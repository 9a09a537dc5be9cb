"""The sampled loop's linear part: is the held surface dynamics stable at Ts? (condition 8)

The law of Eq. 14 cancels sum_{i=1}^{n-1} c_i e^(i), f and k s with values held over
one sample, while the plant's chain integrates them continuously. Linearised along
the reference (x = y_d + xi, xi = (e, e', ..., e^(n-1))), with the switching left out
(it is bounded and only holds s in its band)::

    xi' = A xi + B u,   A = shift + e_n (df/dx),  B = b e_n,
    u_k = -F xi_k,      F = ((df_hat/dx) + [0, c_1, ..., c_{n-1}] + k c) / b_hat,

so over one sample xi_{k+1} = M xi_k, M = Phi - Gamma F (zero-order hold: Phi =
exp(A Ts), Gamma = int_0^Ts exp(A t) dt B). In the coordinates (z, s), z = (e, ...,
e^(n-2)) and s = c . xi, the switching acts on s only; with |s_k| held in its band,
z_{k+1} = M_zz z_k + (bounded), M_zz[i, j] = M[i, j] - M[i, n-1] c_{j+1}. The surface
filter of the continuous analysis (e = s / c(p)) is the limit Ts -> 0 of M_zz; the
sampled loop keeps it only while the spectral radius rho(M_zz) < 1. For n = 2 and
f = f_hat = 0, k = 0: rho = |1 - c_1 Ts + (c_1 Ts)^2 / 2|, which is 1 at c_1 Ts = 2.

The Jacobians are taken at up to 24 samples of the reference (frozen time) and the
largest radius counts. When rho >= 1 the report finds, by bisection, the sample time
T* (and, instead, the factor on the roots of c(p)) at which rho reaches 1, and
suggests half of it: for n = 2, f = 0 that is c_1 Ts = 1, where rho = 1/2.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from ..model.problem import Problem
from ..runtime.threads import one_blas_thread
from ..scenario.expressions import state_gradient, state_symbols
from .feasibility_law import compiled, on_grid

__all__ = ["SampledLoop", "sampled_loop", "held_surface_radius"]

class SampledLoop(NamedTuple):
    """The held loop's check.

    Attributes
    ----------
    radius : float
        max over the reference samples of rho(M_zz) (0 for n = 1: no surface dynamics).
    c1_sample_time : float
        c_1 Ts.
    stable : bool
        radius < 1.
    suggested_sample_time : float or None
        Half the largest stable sample time (None when stable, or when no sample time
        makes it stable).
    suggested_c : tuple of float or None
        c with the roots of c(p) scaled by half the largest stable factor, at the
        scenario's Ts.
    """

    radius: float
    c1_sample_time: float
    stable: bool
    suggested_sample_time: float | None
    suggested_c: tuple[float, ...] | None


def held_surface_radius(c: np.ndarray, jac_f: np.ndarray, jac_f_hat: np.ndarray, b: float,
                        b_hat: float, k: float, ts: float) -> float:
    """rho(M_zz) for one set of Jacobians (see the module docstring).

    Examples
    --------
    >>> z = np.zeros(2)
    >>> round(held_surface_radius(np.array([3.0, 1.0]), z, z, 1.0, 1.0, 0.0, 1.0), 6)
    2.5
    """
    n = c.shape[0]
    if n == 1:
        return 0.0
    a = np.diag(np.ones(n - 1), 1)
    a[-1, :] += jac_f
    bvec = np.zeros(n)
    bvec[-1] = b
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = a * ts, bvec * ts
    big = expm(aug)
    phi, gamma = big[:n, :n], big[:n, n]
    lower = np.concatenate([[0.0], c[:-1]])
    feedback = (jac_f_hat + lower + k * c) / b_hat
    m = phi - np.outer(gamma, feedback)
    m_zz = m[:n - 1, :n - 1] - np.outer(m[:n - 1, n - 1], c[:n - 1])
    return float(np.max(np.abs(np.linalg.eigvals(m_zz))))


def _scaled(c: np.ndarray, factor: float) -> np.ndarray:
    """c with every root of c(p) multiplied by ``factor`` (c_n = 1 kept)."""
    n = c.shape[0]
    return c * factor ** (n - 1 - np.arange(n))


def _boundary(radius_of, good: float, bad: float) -> float:
    """The x between ``good`` (radius < 1) and ``bad`` (>= 1) where the radius reaches 1
    (geometric bisection: 30 halvings of log(bad / good) leave it within 1e-8 of it,
    relatively, for any ratio below 1e4; each costs one matrix exponential per row)."""
    for _ in range(30):
        mid = math.sqrt(good * bad)
        good, bad = (mid, bad) if radius_of(mid) < 1.0 else (good, mid)
    return good


def sampled_loop(problem: Problem) -> SampledLoop:
    """The check of the held linear loop for the resolved problem.

    Its small matrix exponentials run with one OpenBLAS thread
    (:func:`smcde.runtime.threads.one_blas_thread`): with its worker thread spinning
    beside them one 4 x 4 ``expm`` took 16 ms on a busy 2-core machine.
    """
    with one_blas_thread():
        return _sampled_loop(problem)


def _sampled_loop(problem: Problem) -> SampledLoop:
    ctrl, n = problem.scenario.controller, problem.order
    c = np.asarray(ctrl.c, dtype=float)
    ts = float(problem.sample_time)
    c1_ts = float(c[0] * ts) if n > 1 else 0.0
    if n == 1:
        return SampledLoop(0.0, c1_ts, True, None, None)
    rows = np.unique(np.linspace(0, problem.t.size - 1, 24).astype(int))
    t, x = problem.t[rows], problem.yd[rows, :n]
    grads = []
    for expr in (problem.plant.f_true, problem.f_hat):
        cols = [on_grid(compiled(state_gradient(expr, s), n), x, t) for s in state_symbols(n)]
        grads.append(np.nan_to_num(np.column_stack(cols), nan=0.0, posinf=0.0, neginf=0.0))
    b, b_hat, k = float(problem.plant.b), float(problem.controller.b_hat), float(ctrl.k)

    def radius(cc: np.ndarray, step: float) -> float:
        return max(held_surface_radius(cc, jf, jh, b, b_hat, k, step)
                   for jf, jh in zip(*grads))

    rho = radius(c, ts)
    if rho < 1.0:
        return SampledLoop(rho, c1_ts, True, None, None)
    tiny = 1e-3 / float(np.max(np.abs(np.roots(c[::-1]))))
    if not tiny < ts or radius(c, tiny) >= 1.0:  # unstable however fast it is sampled
        return SampledLoop(rho, c1_ts, False, None, None)
    step = 0.5 * _boundary(lambda h: radius(c, h), tiny, ts)
    factor = 0.5 * _boundary(lambda f: radius(_scaled(c, f), ts), tiny / ts, 1.0)
    return SampledLoop(rho, c1_ts, False, step, tuple(float(v) for v in _scaled(c, factor)))
