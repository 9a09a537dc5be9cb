"""The auxiliary system of Eq. 11 and the coefficients of Eqs. 13-14."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smcde.control.auxiliary import (
    auxiliary_matrix,
    complete_homogeneous,
    lambda1_rows,
    zoh_discretization,
)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6], ids=lambda n: f"n={n}")
def test_h_coefficients_are_the_first_row_of_a_power_n(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        m = rng.uniform(0.1, 10.0, size=n)
        a = auxiliary_matrix(m)
        rows = lambda1_rows(m)
        for i in range(n + 1):
            np.testing.assert_allclose(rows[i], np.linalg.matrix_power(a, i)[0],
                                       rtol=1e-12, atol=1e-12)


def test_nested_sum_of_eq_13_by_brute_force():
    # sum over i_1 + i_2 + i_3 = 3 of m1^i1 m2^i2 m3^i3, enumerated directly.
    m = [2.0, 3.0, 5.0]
    brute = sum(m[0] ** i * m[1] ** j * m[2] ** (3 - i - j)
                for i in range(4) for j in range(4 - i))
    assert complete_homogeneous(3, m) == pytest.approx(brute, rel=1e-15)
    assert complete_homogeneous(2, [1.0, 2.0]) == 7.0  # 1 + 2 + 4
    assert complete_homogeneous(0, [4.0]) == 1.0


def test_zoh_step_matches_an_independent_integration():
    m, ts, drive = np.array([5.0, 3.0, 2.0]), 0.01, 0.7
    phi, gamma = zoh_discretization(m, ts)
    lam0 = np.array([0.3, -0.2, 0.1])
    a = auxiliary_matrix(m)
    b = np.zeros(3)
    b[-1] = drive
    sol = solve_ivp(lambda t, z: a @ z + b, (0, ts), lam0, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(phi @ lam0 + gamma * drive, sol.y[:, -1], rtol=1e-10,
                               atol=1e-14)


def test_auxiliary_matrix_is_hurwitz_for_positive_m():
    eig = np.linalg.eigvals(auxiliary_matrix([1.0, 2.0, 0.5]))
    assert np.all(eig.real < 0)
