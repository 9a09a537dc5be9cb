"""The compensation system of Eq. 11 and the coefficients of Eqs. 13-14.

lambda_i' = -m_i lambda_i + lambda_{i+1} (i < n),
lambda_n' = -m_n lambda_n + b_hat * delta_u,   delta_u = u - v.

The paper writes b in the last row; b is unknown to the controller, so the
implementation drives the auxiliary system with the estimate b_hat. With
lambda' = A lambda + e_n b_hat delta_u, the derivatives of lambda_1 the control
law needs are lambda_1^(i) = (A^i)[0, :] lambda for i < n, and
lambda_1^(n) = (A^n)[0, :] lambda + b_hat delta_u. The nested sums of Eqs. 13-14
are these first rows: (A^n)[0, k-1] = (-1)^(n+1-k) h_{n+1-k}(m_1, ..., m_k), with
h_r the complete homogeneous symmetric polynomial of degree r.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

__all__ = [
    "auxiliary_matrix",
    "complete_homogeneous",
    "lambda1_rows",
    "zoh_discretization",
    "discretize",
]


def auxiliary_matrix(m: ArrayLike) -> NDArray[np.float64]:
    """The matrix A of Section 3.3: -m on the diagonal, ones above it.

    Examples
    --------
    >>> auxiliary_matrix([5.0, 3.0])
    array([[-5.,  1.],
           [ 0., -3.]])
    """
    m = np.asarray(m, dtype=float)
    return np.diag(-m) + np.diag(np.ones(len(m) - 1), 1)


def complete_homogeneous(r: int, values: ArrayLike) -> float:
    """h_r(values): the sum of all monomials of degree r in the values (Eq. 13).

    Computed by the recursion h_r(m_1..m_k) = h_r(m_1..m_{k-1}) + m_k h_{r-1}(m_1..m_k),
    which is the nested sum over i_1 + ... + i_k = r of prod m_j^(i_j).

    Examples
    --------
    >>> complete_homogeneous(2, [1.0, 2.0])   # 1 + 1*2 + 4
    7.0
    """
    h = np.zeros(r + 1)
    h[0] = 1.0
    for mk in np.asarray(values, dtype=float):
        for degree in range(1, r + 1):
            h[degree] += mk * h[degree - 1]
    return float(h[r])


def lambda1_rows(m: ArrayLike) -> NDArray[np.float64]:
    """First rows of A^i for i = 0 .. n, from the coefficients of Eqs. 13-14.

    Parameters
    ----------
    m : array_like, shape (n,) or (B, n)
        Auxiliary poles; a leading batch axis gives one table per row.

    Returns
    -------
    ndarray, shape (n + 1, n) or (B, n + 1, n)
        Row i gives lambda_1^(i) = row_i . lambda (plus b_hat delta_u when i = n).
        Row n holds the coefficients (-1)^(n+1-k) h_{n+1-k}(m_1..m_k), k = 1..n.

    References
    ----------
    Eqs. 13 and 14.

    Examples
    --------
    >>> lambda1_rows([5.0, 5.0])
    array([[  1.,   0.],
           [ -5.,   1.],
           [ 25., -10.]])
    """
    m = np.asarray(m, dtype=float)
    stack = np.atleast_2d(m)
    count, n = stack.shape
    rows = np.zeros((count, n + 1, n))
    for k in range(1, n + 1):
        # h[:, r] = h_r(m_1..m_k) for every row, by the recursion of complete_homogeneous
        h = np.zeros((count, n + 1))
        h[:, 0] = 1.0
        for j in range(k):
            for degree in range(1, n + 1):
                h[:, degree] += stack[:, j] * h[:, degree - 1]
        for i in range(k - 1, n + 1):
            r = i + 1 - k
            rows[:, i, k - 1] = (-1) ** r * h[:, r]
    return rows[0] if m.ndim == 1 else rows


def zoh_discretization(m: ArrayLike, sample_time: float) -> tuple[NDArray, NDArray]:
    """Exact zero-order-hold step of Eq. 11 over one sample.

    lambda(t_k + Ts) = Phi lambda(t_k) + Gamma * (b_hat delta_u_k), exactly, since
    the auxiliary system is linear and its input is held over the sample.

    Parameters
    ----------
    m : array_like, shape (n,) or (B, n)
    sample_time : float

    Returns
    -------
    Phi : ndarray, shape (n, n) or (B, n, n)
    Gamma : ndarray, shape (n,) or (B, n)
    """
    m = np.asarray(m, dtype=float)
    stack = np.atleast_2d(m)
    count, n = stack.shape
    aug = np.zeros((count, n + 1, n + 1))
    aug[:, np.arange(n), np.arange(n)] = -stack * sample_time
    aug[:, np.arange(n - 1), np.arange(1, n)] = sample_time
    aug[:, n - 1, n] = sample_time
    big = np.stack([expm(a) for a in aug])
    phi, gamma = np.ascontiguousarray(big[:, :n, :n]), np.ascontiguousarray(big[:, :n, n])
    return (phi[0], gamma[0]) if m.ndim == 1 else (phi, gamma)


def discretize(m: ArrayLike, sample_time: float, *, active: bool = True
               ) -> tuple[NDArray, NDArray, NDArray]:
    """rows, Phi and Gamma for every row of m (B, n), computed once per distinct m.

    ``active = False`` (no compensation) zeroes Gamma, so lambda stays 0.
    """
    m = np.atleast_2d(np.asarray(m, dtype=float))
    unique, inverse = np.unique(m, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    rows = lambda1_rows(unique)
    phi, gamma = zoh_discretization(unique, sample_time)
    if not active:
        gamma = np.zeros_like(gamma)
    return (np.ascontiguousarray(rows[inverse]), np.ascontiguousarray(phi[inverse]),
            np.ascontiguousarray(gamma[inverse]))
