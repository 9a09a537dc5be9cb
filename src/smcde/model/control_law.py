"""The sliding surface (Eq. 2) and the control law of Theorem 3.1 (Eq. 14).

With the compensated error e = y - y_d - lambda_1 (Section 3.3),

    e^(i) = x_{i+1} - y_d^(i) - lambda_1^(i),   i = 0 .. n-1,
    s = sum_{i=1}^{n} c_i e^(i-1),   c_n = 1,                                (Eq. 2)

and the law v = M / b_hat with (Eq. 14, rearranged: sum c_i x_{i+1} - sum c_i y_d^(i)
- sum c_i lambda_1^(i) over i < n is sum c_i e^(i))

    M = -sum_{i=1}^{n-1} c_i e^(i) + y_d^(n) + (A^n)[0,:] lambda - f_hat(x, t)
        - eta * sw(s) - k * s.

``sw`` is ``sign`` (the paper), ``sat(s / phi)`` or ``tanh(s / phi)``; ``k`` is an
optional exponential reaching term (k = 0 is the paper's law). With
``compensation = "none"`` lambda stays 0: plain sliding-mode control with saturation.
The super-twisting law and the compensators are described in :mod:`smcde.model.laws`;
:func:`command` computes v for both laws.

:func:`control_law` is the one implementation: it is compiled (Numba) and the
closed-loop kernel calls it at every sample; :class:`Controller` evaluates it at
single samples from Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp
from numba import njit

from ..scenario.expressions import T, state_symbols
from .auxiliary import lambda1_rows
from .laws import LAW_CODES
from .problem import Problem, resolve

__all__ = ["Controller", "switching_function", "command", "control_law", "switching",
           "SWITCHING_CODES"]

#: Switching function codes of the compiled law.
SWITCHING_CODES = {"sign": 0, "sat": 1, "tanh": 2}


@njit(cache=True, error_model="numpy")
def switching(kind, s, phi):
    """sw(s): 0 sign, 1 sat(s / phi), 2 tanh(s / phi)."""
    if kind == 0:
        return 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    if kind == 1:
        q = s / phi
        return 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
    return math.tanh(s / phi)


# inlined into the closed loop (Numba IR): passing its five arrays by call at every sample
# cost 20 % of the loop (0.90 against 1.15 ms per paper-motor run, measured)
@njit(cache=True, error_model="numpy", inline="always")
def command(law, x, yd, kk, lam, c, rows, eta, k, kind, phi, b_hat, f_hat, k1, w, xi, decay):
    """e, s (Eq. 2), sigma = s - xi and v at sample ``kk``, for either law.

    ``law`` 0 is Eq. 14, v = (M_eq - eta sw(sigma) - k sigma) / b_hat; 1 is
    super-twisting, v = (M_eq - k1 |sigma|^(1/2) sign(sigma) + w - k sigma) / b_hat.
    M_eq is M of Eq. 14 without the reaching terms; ``xi`` and ``decay`` are the
    state and decay rate of the ``chen-ge-ren`` compensator (both 0 otherwise), which
    adds -decay xi to M. Row ``kk`` of ``yd`` holds y_d^(0..n) (the whole table is
    passed, not a row view: creating a view of an array shared by parallel threads
    updates its reference count atomically at every sample); ``rows`` the first rows
    of A^0..A^n; ``f_hat`` the controller's f(x, t) at this sample.
    """
    n = x.shape[0]
    s = 0.0
    e0 = 0.0
    lower = 0.0
    for i in range(n):
        lam1 = 0.0
        for j in range(n):
            lam1 += rows[i, j] * lam[j]
        ei = x[i] - yd[kk, i] - lam1
        if i == 0:
            e0 = ei
        else:
            lower += c[i - 1] * ei
        s += c[i] * ei
    lam1_n = 0.0
    for j in range(n):
        lam1_n += rows[n, j] * lam[j]
    m_eq = -lower + yd[kk, n] + lam1_n - f_hat
    sigma = s - xi
    if law == 0:
        reach = eta * switching(kind, sigma, phi)
    else:
        root = math.sqrt(abs(sigma))
        reach = k1 * (root if sigma > 0 else (-root if sigma < 0 else 0.0)) - w
    big_m = m_eq - reach - k * sigma - decay * xi
    return e0, s, sigma, big_m / b_hat


@njit(cache=True, error_model="numpy")
def control_law(x, yd, kk, lam, c, rows, eta, k, kind, phi, b_hat, f_hat):
    """e, s (Eq. 2) and v = M / b_hat (Eq. 14) at sample ``kk`` (:func:`command`, law 0)."""
    e0, s, _, v = command(0, x, yd, kk, lam, c, rows, eta, k, kind, phi, b_hat, f_hat,
                          0.0, 0.0, 0.0, 0.0)
    return e0, s, v


def switching_function(kind: str, boundary_layer: float) -> Callable[[float], float]:
    """The switching function sw(s) of the reaching law, as the compiled loop computes it.

    Parameters
    ----------
    kind : {"sign", "sat", "tanh"}
    boundary_layer : float
        phi > 0, for ``sat`` and ``tanh``.

    Examples
    --------
    >>> switching_function("sat", 0.1)(0.05)
    0.5
    """
    if kind not in SWITCHING_CODES:
        raise ValueError(f"controller.switching = {kind!r}: expected sign, sat or tanh")
    code = SWITCHING_CODES[kind]
    return lambda s: float(switching(code, float(s), float(boundary_layer)))


@dataclass(frozen=True)
class Controller:
    """The sampled controller of Theorem 3.1, for evaluating the law at single samples.

    Attributes
    ----------
    c : ndarray, shape (n,)
        Surface coefficients c_1..c_n, c_n = 1.
    eta, k : float
        Switching gain (eta >= D in Theorem 3.1) and reaching gain.
    m : ndarray, shape (n,)
        Auxiliary poles m_i > 0 (Eq. 11).
    rows : ndarray, shape (n + 1, n)
        First rows of A^i, i = 0..n (Eqs. 13-14).
    b_hat : float
        The estimate of b used in v = M / b_hat and in Eq. 11.
    f_hat : callable
        The model of f the controller uses, ``f_hat(x1, ..., xn, t)``.
    law, compensation : str
        ``controller.law`` and ``controller.compensation``.
    gains : dict of str to float
        k1, k2, antiwindup_gain, deadzone, aux_gain, aux_threshold (resolved).
    """

    c: np.ndarray
    eta: float
    k: float
    m: np.ndarray
    rows: np.ndarray
    switching: str
    boundary_layer: float
    b_hat: float
    f_hat: Callable[..., float]
    law: str = "smc"
    compensation: str = "paper"
    gains: dict = None

    @classmethod
    def from_problem(cls, problem: Problem) -> Controller:
        """The controller of a resolved problem (its b_hat and f-hat)."""
        cs = problem.scenario.controller
        return cls(
            c=np.array(cs.c, dtype=float), eta=cs.eta, k=cs.k, m=np.array(cs.m, dtype=float),
            rows=lambda1_rows(cs.m), switching=cs.switching, boundary_layer=cs.boundary_layer,
            b_hat=problem.controller.b_hat,
            f_hat=sp.lambdify((*state_symbols(problem.order), T), problem.f_hat,
                              modules="math"),
            law=cs.law, compensation=cs.compensation, gains=dict(problem.controller.gains))

    @classmethod
    def from_scenario(cls, scenario, *, b_hat: float | None = None,
                      params: dict[str, float] | None = None) -> Controller:
        """The controller of a scenario, resolved by :func:`smcde.model.problem.resolve`.

        ``b_hat`` and ``params`` are the estimates when ``controller.b_hat = "estimate"``.
        """
        if scenario.controller.b_hat != "estimate" and b_hat is not None:
            scenario = scenario.with_values({"controller.b_hat": b_hat})
            b_hat = None
        return cls.from_problem(resolve(scenario, b_hat=b_hat, params_hat=params))

    @property
    def order(self) -> int:
        """n."""
        return len(self.c)

    def control(self, t: float, x: np.ndarray, y_d: np.ndarray, lambda_: np.ndarray, *,
                w: float = 0.0, xi: float = 0.0, decay: float = 0.0
                ) -> tuple[float, float, float]:
        """The law at one sample, through the compiled law the closed loop uses.

        Parameters
        ----------
        t : float
        x : array_like, shape (n,)
        y_d : array_like, shape (n + 1,)
            y_d^(0) .. y_d^(n).
        lambda_ : array_like, shape (n,)
        w : float
            The super-twisting integral (law ``"super-twisting"``).
        xi, decay : float
            The ``chen-ge-ren`` state and the rate kappa of its term in the law.

        Returns
        -------
        e : float
            Compensated error e = y - y_d - lambda_1.
        s : float
            Sliding variable (Eq. 2).
        v : float
            Designed control v = M / b_hat (Eq. 14, or the super-twisting law).

        Examples
        --------
        >>> from smcde import load_scenario
        >>> ctrl = Controller.from_scenario(load_scenario("paper-motor"), b_hat=23.0)
        >>> e, s, v = ctrl.control(0.0, [0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0])
        >>> round(v, 6)   # (-c_1 (0 - 1) - eta sgn(s)) / b_hat with s = -1
        0.891304
        """
        x = np.asarray(x, dtype=float)
        gains = self.gains or {}
        e, s, _, v = command(LAW_CODES[self.law], x, np.asarray(y_d, dtype=float)[None, :], 0,
                             np.asarray(lambda_, dtype=float), self.c, self.rows, self.eta,
                             self.k, SWITCHING_CODES[self.switching], self.boundary_layer,
                             self.b_hat, float(self.f_hat(*x, t)), gains.get("k1", 0.0),
                             float(w), float(xi), float(decay))
        return float(e), float(s), float(v)
