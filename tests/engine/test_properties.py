"""Property-based tests of the invariants (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import smcde
from smcde.control.auxiliary import auxiliary_matrix, lambda1_rows

from ..conftest import short


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.05, 20.0), min_size=1, max_size=6))
def test_auxiliary_coefficients_are_rows_of_a_powers(m):
    a = auxiliary_matrix(m)
    rows = lambda1_rows(m)
    for i in range(len(m) + 1):
        expected = np.linalg.matrix_power(a, i)[0]
        np.testing.assert_allclose(rows[i], expected, rtol=1e-10,
                                   atol=1e-12 * max(1.0, np.abs(expected).max()))


@settings(max_examples=15, deadline=None)
@given(eta_margin=st.floats(0.5, 5.0), phi=st.floats(0.02, 0.2), scale=st.floats(0.0, 1.0))
def test_s_enters_and_stays_in_the_boundary_layer(eta_margin, phi, scale):
    # b_hat = b, wide limits, sat switching, eta > D: |s| <= phi from some time on.
    # Outside the layer |s|' <= -(eta - D), so it is reached by |s(0)| / margin = 4 / margin.
    d_bound = 10.0 * scale
    horizon = round(2.0 + 1.2 * 4.0 / eta_margin, 1)
    sc = short("liu-motor", horizon, controller__switching="sat", controller__boundary_layer=phi,
               plant__u_max=100.0, plant__u_min=-100.0, controller__eta=d_bound + eta_margin,
               plant__disturbance=f"{d_bound}*sin(t)", plant__disturbance_bound=d_bound)
    r = smcde.simulate(sc)
    assert np.all(r.delta_u == 0.0)
    inside = np.abs(r.s) <= phi
    assert inside.any()
    first = int(np.argmax(inside))
    assert np.all(inside[first:])
