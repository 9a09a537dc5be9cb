"""Condition 2 over the tube the transient can reach (smcde.analysis.feasibility_tube).

Issue 19 point 1 (a): |f - f_hat| measured on the reference only called loops FEASIBLE
that diverge once the reaching path runs off the reference. Each case here is checked
against a simulation of the same scenario.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcde
from smcde.analysis.feasibility_bounds import surface_filter
from smcde.analysis.feasibility_tube import tube_mismatch, tube_offsets, tube_radius
from smcde.errors import SimulationError


def _run(sc):
    """(metrics or None when the run diverged, the divergence message)."""
    try:
        return smcde.compute_metrics(smcde.simulate(sc)), ""
    except SimulationError as err:
        return None, str(err)


def _diverged_at(message: str) -> float:
    return float(re.search(r"diverged at t = ([0-9.]+) s", message).group(1))


def _square(x0):
    # f = x1^2, the controller's f_hat = 0.7 x1^2: on y_d = sin t, |f - f_hat| <= 0.3
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "a*x1**2", "params": {"a": 1.0}, "b": 1.0,
                  "u_max": 20.0, "x0": x0},
        "reference": {"y_d": "sin(t)"},
        "controller": {"eta": 1.0, "c": [1.0, 1.0], "params": {"a": 0.7}},
        "simulation": {"t_final": 30.0}})


WRONG_SIGN = {  # f = +3 x2, f_hat = -3 x2, y_d = 0: f - f_hat = 6 x2 is 0 on the reference
    "plant": {"order": 2, "f": "a*x2", "params": {"a": 3.0}, "b": 1.0, "u_max": 5.0,
              "x0": [0.0, 3.0]},
    "reference": {"y_d": "0"}, "controller": {"eta": 1.0, "params": {"a": -3.0}},
    "simulation": {"t_final": 20.0}}


def test_square_mismatch_off_the_reference_is_not_feasible_and_the_run_diverges():
    sc = _square([3.0, 0.0])
    rep = smcde.feasibility(sc)
    assert rep.f_mismatch == pytest.approx(0.3, rel=1e-6)  # on the reference (analytic)
    # e(0) = 3 puts x1 at 3 and beyond: 0.3 x1^2 >= 2.7 > eta = 1, no consistent tube
    assert not rep.transient_tube_bounded and not rep.eta_covers_uncertainty
    assert rep.classification == "NOT GUARANTEED", rep.verdict
    assert "does not bound a tube" in rep.verdict
    metrics, message = _run(sc)
    assert metrics is None and "diverged" in message
    assert 2.7 < _diverged_at(message) < 3.1  # the README quotes 2.9 s


def test_wrong_sign_f_hat_is_not_feasible_and_the_run_diverges():
    sc = smcde.scenario_from_dict(WRONG_SIGN)
    rep = smcde.feasibility(sc)
    assert rep.f_mismatch == 0.0  # y_d = 0: the old check saw no mismatch at all
    assert rep.mismatch_depends_on_state and not rep.feasible, rep.verdict
    assert not rep.eta_covers_uncertainty
    metrics, message = _run(sc)
    assert metrics is None and "diverged" in message
    # the state limit is 1e6 mu = 1e4 (y_d = 0: mu is the scale); docs/feasibility.md
    # quotes 3.0 s
    assert 2.8 < _diverged_at(message) < 3.2


def test_a_small_initial_error_stays_feasible_and_tracks():
    # x(0) = y_d(0): the tube is the reaching band, |x1| <= 1 + a little, 0.3 x1^2 < eta
    sc = _square([0.0, 1.0])
    rep = smcde.feasibility(sc)
    assert rep.transient_tube_bounded and rep.f_mismatch_transient > rep.f_mismatch
    assert rep.uncertainty_bound == pytest.approx(rep.f_mismatch_transient)
    assert rep.classification == "FEASIBLE", rep.verdict
    metrics, _ = _run(sc)
    assert metrics is not None and metrics.max_abs_tracking_error_second_half <= metrics.mu
    # the tube holds the run: |x1 - y_d| never leaves its radius
    r = smcde.simulate(sc)
    assert np.max(np.abs(r.tracking_error)) <= rep.transient_tube_radius[0] * (1 + 1e-6)


def test_builtin_models_are_exact_so_the_tube_adds_nothing():
    for name in ("liu-motor", "third-order"):
        rep = smcde.feasibility(smcde.load_scenario(name))
        assert rep.f_mismatch_transient == 0.0 and rep.transient_tube_bounded


@pytest.mark.parametrize("c", [[10.0, 1.0], [25.0, 10.0, 1.0], [6.0, 11.0, 6.0, 1.0]],
                         ids=["n2", "n3", "n4"])
def test_tube_radius_bounds_the_filter_for_any_s_inside_the_envelope(c):
    # Independent check: e = s / c(p) integrated by solve_ivp for s(t) = S(t) times a
    # random sign pattern; every derivative must stay inside r_j(t).
    n = len(c)
    filt = surface_filter(c)
    grid = np.linspace(0.0, 4.0, 4001)
    envelope = 1.0 + np.exp(-grid)  # |s| <= 2 decaying to 1
    e0 = np.linspace(0.5, -0.5, n)
    radius = tube_radius(filt, envelope, float(grid[1]), e0)
    rng = np.random.default_rng(3)
    for _ in range(3):
        switches = np.sort(rng.uniform(0, 4, 12))
        signs = rng.choice([-1.0, 1.0], 13)

        def s_of(t, signs=signs, switches=switches):
            return signs[np.searchsorted(switches, t)] * (1.0 + np.exp(-t))

        def rhs(t, z, s_of=s_of):
            top = s_of(t) - np.dot(c[:-1], z)  # e^(n-1) = s - sum c_i e^(i-1)
            return np.append(z[1:], top)

        sol = solve_ivp(rhs, (0, 4), e0[: n - 1], t_eval=grid, rtol=1e-9, atol=1e-11,
                        max_step=0.01)
        z = sol.y.T
        top = np.array([s_of(t) for t in grid]) - z @ np.asarray(c[:-1])
        derivs = np.column_stack([z, top])
        assert np.all(np.abs(derivs) <= radius * (1 + 1e-3) + 1e-6)


def test_offsets_cover_centre_faces_and_corners():
    off = tube_offsets(2)
    assert off.shape == (1 + 4 + 4, 2) and np.all(np.abs(off) <= 1)
    assert {tuple(row) for row in off} >= {(1.0, 1.0), (-1.0, -1.0), (0.0, 0.0)}
    assert tube_offsets(8).shape == (1 + 16 + 64, 8)
    assert math.isclose(float(np.abs(tube_offsets(8)).max()), 1.0)


def test_a_mismatch_that_overflows_in_the_tube_is_unbounded_without_a_warning():
    # f = -exp(x1) and f_hat = -2 exp(x1) both overflow to -inf at x1 = 1000: their
    # difference is inf - inf, which NumPy warned about ("invalid value in subtract");
    # the mismatch there is not bounded, and that is the answer, with no warning.
    import warnings

    centre, radius = np.zeros((3, 2)), np.full((3, 2), 1000.0)
    offsets = np.array([[0.0, 0.0], [1.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert tube_mismatch(lambda x1, x2, t: -np.exp(x1), lambda x1, x2, t: -2 * np.exp(x1),
                             np.arange(3.0), centre, radius, offsets) == math.inf
        assert tube_mismatch(lambda x1, x2, t: x1, lambda x1, x2, t: 2 * x1, np.arange(3.0),
                             centre, radius, offsets) == pytest.approx(1000.0)
