"""The compiled observers (smcde.control.observers) against independent references.

tests/reference_observers.py implements each observer in plain NumPy from its update
rules; here both are fed the same measurements and inputs, first open loop on known
signals, then the measurements and commands a closed-loop run logged.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcde
from smcde.control.observers.registry import observe, work_size
from smcde.model.controller_inputs import controller_config, nominal_row

from ...reference_observers import reference_observer


def _scenario(n, measured, observer, **controller):
    c = {1: [1.0], 2: [6.0, 1.0], 3: [12.0, 7.0, 1.0]}[n]
    f = {1: "-0.5*x1", 2: "-4*x1 - 0.3*x2 + 0.2*sin(x1)", 3: "-x1 - 2*x2 - 1.5*x3"}[n]
    return smcde.scenario_from_dict({
        "plant": {"order": n, "f": f, "b": 2.0, "u_max": 5.0, "disturbance": "0.3*sin(3*t)"},
        "reference": {"y_d": "sin(t)"},
        "controller": {"c": c, "eta": 0.5, "observer": observer, **controller},
        "sensor": {"measured": measured, "noise_std": 0.002, "seed": 4},
        "simulation": {"t_final": 1.0, "sample_time": 0.002, "substeps": 2}})


def _problem(n, measured, observer, **controller):
    return smcde.resolve(_scenario(n, measured, observer, **controller))


def _reference(n, measured, observer, **controller):
    """The reference observer, its settings derived from the scenario as written by the
    documented rules (tests/reference_observers.py), not from smcde's resolved rows."""
    return reference_observer(_scenario(n, measured, observer, **controller))


def _compiled(problem, measurements, u):
    """The compiled observer alone: x_hat per sample of the given measurements."""
    cfg, g = controller_config(problem), nominal_row(problem)
    n, m = problem.order, measurements.shape[1]
    base = n + 2
    z = np.zeros(base + 2 + (n + 2) + (n + 2) ** 2 + n * m)
    xhat, work = np.empty(n), np.empty(work_size(n, m))
    stack = np.empty(max(cfg.code.shape[0], cfg.jac_code.shape[0]) + 1)
    out = np.empty((len(measurements), n))
    for k, meas in enumerate(measurements):
        z[base] = u[k - 1] if k else 0.0
        observe(cfg, g, k * problem.sample_time, np.ascontiguousarray(meas), z, base, xhat,
                work, stack)
        out[k] = xhat
    return out


CASES = [(kind, n, measured) for kind in ("finite-difference", "levant", "high-gain",
                                          "extended-kalman", "extended-kalman-r1")
         for n, measured in ((1, "y"), (2, "y"), (3, "y"), (3, [1, 3]))
         if not (kind == "high-gain" and measured == [1, 3])]


def _kind(kind):
    """(observer, its settings): ``extended-kalman-r1`` is the filter of disturbance
    order 1, ``extended-kalman`` the default order 2."""
    if kind == "extended-kalman-r1":
        return "extended-kalman", {"observer_disturbance_order": 1}
    return kind, {}


@pytest.mark.parametrize(("kind", "n", "measured"), CASES,
                         ids=[f"{k}-n{n}-{m if isinstance(m, str) else 'y-and-x3'}"
                              for k, n, m in CASES])
def test_open_loop_on_a_known_signal_follows_the_update_rules(kind, n, measured):
    kind, settings = _kind(kind)
    problem = _problem(n, measured, kind, **settings)
    assert problem.observer.kind == kind
    assert problem.observer.disturbance_order == settings.get("observer_disturbance_order", 2)
    t = np.arange(400) * problem.sample_time
    rng = np.random.default_rng(3)
    states = np.column_stack([np.sin(2 * t + i * math.pi / 2) * 2 ** i for i in range(n)])
    idx = [i - 1 for i in problem.scenario.sensor.measured]
    measurements = states[:, idx] + 1e-3 * rng.normal(size=(len(t), len(idx)))
    u = 0.5 * np.sin(5 * t)
    ref = _reference(n, measured, kind, **settings)
    expected = np.array([ref.step(k, measurements[k], u[k - 1] if k else 0.0)
                         for k in range(len(t))])
    got = _compiled(problem, measurements, u)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kind", ["finite-difference", "levant", "high-gain",
                                  "extended-kalman", "extended-kalman-r1"])
def test_in_the_loop_the_estimates_follow_the_update_rules(kind):
    """The run's logged measurements and commands through the reference observer give
    the x_hat the run logged (the controller's arithmetic is checked elsewhere)."""
    kind, settings = _kind(kind)
    problem = _problem(2, "y", kind, **settings)
    r = smcde.simulate(problem)
    assert r.measurement.shape == (len(r.t), 1) and r.x_hat.shape == r.x.shape
    ref = _reference(2, "y", kind, **settings)
    expected = np.array([ref.step(k, r.measurement[k], r.u[k - 1] if k else 0.0)
                         for k in range(len(r.t))])
    np.testing.assert_allclose(r.x_hat, expected, rtol=1e-9, atol=1e-9)
    # the law ran on the estimate, and the estimate is close to the state
    assert np.max(np.abs(r.x_hat[len(r.t) // 2:, 0] - r.x[len(r.t) // 2:, 0])) < 0.02


def test_auto_chooses_by_the_documented_rule():
    exact = smcde.resolve(smcde.load_scenario("liu-motor").with_values(
        {"sensor.measured": "state"}))
    assert (exact.observer.kind, exact.observer.source) == ("none", "auto: every state "
                                                             "measured exactly")
    noisy = smcde.resolve(smcde.load_scenario("liu-motor").with_values(
        {"sensor.measured": "state", "sensor.noise_std": 1e-3}))
    assert noisy.observer.kind == "extended-kalman" and noisy.observer.source.startswith("auto")
    assert noisy.scenario.controller.observer == "extended-kalman"  # written as it ran
    given = smcde.resolve(smcde.load_scenario("liu-motor").with_values(
        {"sensor.measured": "y", "controller.observer": "levant"}))
    assert (given.observer.kind, given.observer.source) == ("levant", "controller.observer")
