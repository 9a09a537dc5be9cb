"""The sampled-data closed loop: invariants, accuracy, and an independent integration."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import smcde
from smcde.engine.simulate import csv_columns, csv_rows
from smcde.errors import SimulationError

from ..conftest import short
from ..reference_controller import ReferenceController

BUILTINS = ["paper-motor", "paper-motor-feasible", "liu-motor", "third-order"]


@pytest.mark.parametrize("name", BUILTINS)
def test_applied_u_never_leaves_the_limits(name):
    r = smcde.simulate(short(name, 3.0))
    p = r.scenario.plant
    assert np.all(r.u <= p.u_max) and np.all(r.u >= p.u_min)
    np.testing.assert_array_equal(r.u, np.clip(r.v, p.u_min, p.u_max))
    np.testing.assert_array_equal(r.delta_u, r.u - r.v)


def test_logged_rows_are_the_sample_times():
    r = smcde.simulate(short("paper-motor", 1.0))
    assert r.t.shape == (1001,) and r.x.shape == (1001, 2) and r.lambda_.shape == (1001, 2)
    np.testing.assert_allclose(r.t, np.arange(1001) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(r.x[0], r.scenario.plant.x0)
    np.testing.assert_allclose(r.y_d, np.sin(r.t), atol=1e-15)
    np.testing.assert_allclose(r.reference[:, 2], -np.sin(r.t), atol=1e-15)


def test_lambda_stays_exactly_zero_when_never_saturated():
    r = smcde.simulate(short("paper-motor", 3.0, plant__u_max=100.0, plant__u_min=-100.0))
    assert np.all(r.delta_u == 0.0)
    assert np.all(r.lambda_ == 0.0)
    np.testing.assert_array_equal(r.e, r.tracking_error)


def test_without_compensation_lambda_is_zero_even_when_saturated():
    r = smcde.simulate(short("paper-motor", 3.0, controller__compensation="none"))
    assert np.any(r.delta_u != 0.0)
    assert np.all(r.lambda_ == 0.0)


def test_compensation_is_active_when_saturated():
    r = smcde.simulate(short("paper-motor", 3.0))
    assert np.max(np.abs(r.lambda_[:, 0])) > 0.01


def test_s_enters_the_boundary_layer_and_stays():
    # b_hat = b, limits never reached, sat switching, eta > D: s' = d - eta sat(s/phi)
    # drives s into |s| <= phi (D/eta * phi in fact) in finite time and keeps it there.
    phi = 0.05
    sc = short("liu-motor", 5.0, controller__switching="sat", controller__boundary_layer=phi,
               plant__u_max=50.0, plant__u_min=-50.0, controller__eta=12.0)
    r = smcde.simulate(sc)
    assert np.all(r.delta_u == 0.0)
    inside = np.abs(r.s) <= phi
    first = int(np.argmax(inside))
    assert inside[first] and r.t[first] < 2.0
    assert np.all(inside[first:])
    assert np.max(np.abs(r.s[first + 100:])) <= phi * 10.0 / 12.0 * 1.05


def test_first_order_plant_has_s_equal_e():
    data = {"plant": {"order": 1, "b": 2.0, "u_max": 3.0, "f": "-x1", "x0": [0.5],
                      "disturbance": "0.2*sin(3*t)"},
            "reference": {"y_d": "sin(t)"},
            "controller": {"eta": 0.3, "c": [1.0], "m": [4.0], "switching": "tanh",
                           "boundary_layer": 0.01},
            "simulation": {"t_final": 3.0}}
    r = smcde.simulate(smcde.scenario_from_dict(data))
    np.testing.assert_array_equal(r.s, r.e)
    assert np.max(np.abs(r.tracking_error[r.t > 2.0])) < 1e-2


@pytest.mark.parametrize("n", [3, 4], ids=lambda n: f"n={n}")
def test_higher_orders_track(n):
    c = list(np.poly(np.full(n - 1, -4.0))[::-1])
    data = {"plant": {"order": n, "b": 3.0, "u_max": 20.0, "f": "-x1 + 0.1*sin(x2)",
                      "disturbance": "0.1*sin(t)"},
            "reference": {"y_d": "0.5*sin(t)"},
            "controller": {"eta": 0.2, "k": 2.0, "c": c, "switching": "tanh",
                           "boundary_layer": 0.01},
            "simulation": {"t_final": 8.0}}
    r = smcde.simulate(smcde.scenario_from_dict(data))
    assert np.max(np.abs(r.tracking_error[r.t > 6.0])) < 1e-2


def test_nonlinear_pendulum_tracks():
    data = {"plant": {"order": 2, "b": 10.0, "u_max": 3.0, "f": "-9.81*sin(x1) - 0.2*x2",
                      "x0": [0.3, 0.0]},
            "reference": {"y_d": "0.5*sin(2*t)"},
            "controller": {"eta": 0.5, "k": 2.0, "switching": "tanh", "boundary_layer": 0.02},
            "simulation": {"t_final": 6.0}}
    r = smcde.simulate(smcde.scenario_from_dict(data))
    assert np.max(np.abs(r.tracking_error[r.t > 4.0])) < 1e-3


def _smooth(substeps: int) -> smcde.Scenario:
    # tanh switching and a state-dependent f: a smooth sample-to-sample map; u_max = 0.2
    # makes about 10 % of the samples saturate.
    return short("liu-motor", 5.0, controller__switching="tanh", plant__u_max=0.2,
                 plant__u_min=-0.2,
                 controller__boundary_layer=0.05, simulation__substeps=substeps)


def test_halving_the_internal_step_changes_the_final_error_below_1e_9():
    base, finer = smcde.simulate(_smooth(1)), smcde.simulate(_smooth(2))
    assert np.any(base.delta_u != 0.0)  # the run does saturate
    assert abs(base.tracking_error[-1] - finer.tracking_error[-1]) < 1e-9
    np.testing.assert_allclose(base.x, finer.x, rtol=0, atol=1e-9)


def test_agrees_with_an_independent_solve_ivp_integration():
    """Same ZOH law, but plant and auxiliary system integrated together by DOP853."""
    sc = short("third-order", 3.0)
    r = smcde.simulate(sc)
    ctrl = ReferenceController(r.problem)  # the law written in the tests, not smcde's
    n, ts = 3, sc.simulation.sample_time
    m, b, b_hat = np.array(sc.controller.m), sc.plant.b, sc.controller.b_hat
    lo, hi = sc.plant.u_min, sc.plant.u_max
    z = np.concatenate([sc.plant.x0, np.zeros(n)])
    xs = [z[:n].copy()]
    for k in range(len(r.t) - 1):
        t0 = k * ts
        yd = [np.sin(t0 + i * np.pi / 2) for i in range(n + 1)]
        ctrl.lam = z[n:].copy()  # lambda from the joint integration below
        v = ctrl.step(k, z[:n], yd)["v"]
        u = min(max(v, lo), hi)

        def rhs(t, w, u=u, du=u - v):
            x, lam = w[:n], w[n:]
            xn = -2 * x[2] - x[1] + 0.5 * np.sin(x[0]) + b * u + 0.5 * np.sin(2 * t)
            lam_dot = -m * lam
            lam_dot[:-1] += lam[1:]
            lam_dot[-1] += b_hat * du
            return np.concatenate([x[1:], [xn], lam_dot])

        z = solve_ivp(rhs, (t0, t0 + ts), z, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        xs.append(z[:n].copy())
    np.testing.assert_allclose(np.array(xs), r.x, rtol=0, atol=1e-8)


def test_wrong_sign_b_hat_diverges_with_a_clear_message():
    sc = short("paper-motor-feasible", 20.0, controller__b_hat=-23.0,
               simulation__state_limit=100.0)
    with pytest.raises(SimulationError, match=r"diverged at t = .*opposite sign of plant.b"):
        smcde.simulate(sc)


@pytest.mark.parametrize(("values", "cause"), [
    ({"controller__b_hat": 5e-324}, r"controller.b_hat = 4.94e-324 is so small that "
                                    r"1/b_hat = inf"),
    ({"controller__c": [1e308, 1.0]}, r"controller.c = \[1e\+308, 1\] times signals"),
    ({"controller__m": [1e308, 1e308]}, r"controller.m = \[1e\+308, 1e\+308\]: max \|m_i\|\^n"),
    ({"plant__x0": [1e300, 0.0]}, r"plant.x0 = \[1e\+300, 0\] starts beyond "
                                  r"simulation.state_limit = 1e\+06$"),
], ids=["tiny-b_hat", "huge-c", "huge-m", "huge-x0"])
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # m^n, resolving
def test_the_divergence_message_names_the_value_that_overflowed(values, cause):
    # before: each was blamed on f(x, t) (here -25 x2, finite everywhere) or on the gains
    with pytest.raises(SimulationError, match=r"diverged at t = .*Likely cause: " + cause) \
            as caught:
        smcde.simulate(short("liu-motor", 0.2, **values))
    assert "f(x, t)" not in str(caught.value)


def test_an_undefined_f_is_still_named():
    # x1 falls below 2 within a few samples: log of a negative number
    sc = short("liu-motor", 0.5, plant__f="-25*x2 + log(x1 - 2)", plant__x0=[2.01, -5.0],
               simulation__substeps=1)
    with pytest.raises(SimulationError, match=r"non-finite\. Likely cause: f\(x, t\) became "
                                              r"undefined"):
        smcde.simulate(sc)


def test_to_csv_writes_the_promised_columns(tmp_path):
    r = smcde.simulate(short("third-order", 0.5))
    path = tmp_path / "trajectory.csv"
    r.to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    assert header == csv_columns(3) == [
        "t", "x_1", "x_2", "x_3", "y", "y_d", "tracking_error", "e", "s", "v", "u",
        "delta_u", "lambda_1", "lambda_2", "lambda_3"]
    # every double written so that reading it back gives the same bits (issue 19 point 6)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table.view(np.uint64), r.table().view(np.uint64))
    rows = [[float(v) for v in line.split(",")] for line in path.read_text().splitlines()[1:]]
    np.testing.assert_array_equal(np.array(rows).view(np.uint64), r.table().view(np.uint64))
    assert not list(tmp_path.glob(".*tmp"))


def _bits(values):
    """The bit patterns of doubles, every NaN as one pattern (its payload is not data)."""
    a = np.array(values, dtype=float)
    return np.where(np.isnan(a), np.uint64(0x7FF8000000000000), a.view(np.uint64))


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True,
                                        allow_subnormal=True, width=64),
                              min_size=3, max_size=3), min_size=1, max_size=20))
def test_property_csv_rows_read_back_bit_for_bit(rows):
    """Any double, written by trajectory.csv's formatter, reads back as the same bits:
    with Python's float() and with NumPy's loadtxt (signed zeros, subnormals, inf)."""
    import io

    text = csv_rows(np.array(rows, dtype=float))
    back = [[float(v) for v in line.split(",")] for line in text.splitlines()]
    np.testing.assert_array_equal(_bits(back), _bits(rows))
    loaded = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    np.testing.assert_array_equal(_bits(loaded), _bits(rows))


def test_result_arrays_are_read_only():
    r = smcde.simulate(short("paper-motor", 0.1))
    with pytest.raises(ValueError):
        r.u[0] = 1.0


@settings(max_examples=25, deadline=None)
@given(b=st.floats(2.0, 40.0), u_max=st.floats(0.05, 2.0), low=st.floats(0.1, 3.0),
       eta=st.floats(0.0, 15.0), b_hat_ratio=st.floats(0.5, 2.0),
       switching=st.sampled_from(["sign", "sat", "tanh"]),
       law=st.sampled_from(["smc", "super-twisting"]))
def test_property_u_is_v_saturated_within_asymmetric_limits(b, u_max, low, eta, b_hat_ratio,
                                                            switching, law):
    u_min = -low * u_max
    sc = short("paper-motor", 0.3, plant__b=b, plant__u_max=u_max, plant__u_min=u_min,
               controller__eta=eta, controller__b_hat=b * b_hat_ratio,
               controller__switching=switching, controller__law=law)
    r = smcde.simulate(sc)
    assert np.all(np.isfinite(r.v))
    assert np.all((u_min <= r.u) & (r.u <= u_max))
    np.testing.assert_array_equal(r.u, np.minimum(np.maximum(r.v, u_min), u_max))
    np.testing.assert_array_equal(r.delta_u, r.u - r.v)
    outside = np.mean((r.v > u_max) | (r.v < u_min))
    assert smcde.compute_metrics(r).saturated_fraction == pytest.approx(outside, abs=1e-15)


@settings(max_examples=20, deadline=None)
@given(b=st.floats(2.0, 40.0), eta=st.floats(0.0, 12.0), m=st.floats(0.5, 20.0))
def test_property_lambda_zero_when_never_saturated(b, eta, m):
    sc = short("paper-motor", 0.3, plant__b=b, plant__u_max=1e3, plant__u_min=-1e3,
               controller__eta=eta, controller__b_hat=b, controller__m=[m, m])
    r = smcde.simulate(sc)
    assert np.all(r.lambda_ == 0.0)


def test_same_scenario_gives_bit_identical_runs():
    a, b = smcde.simulate(short("paper-motor", 1.0)), smcde.simulate(short("paper-motor", 1.0))
    np.testing.assert_array_equal(a.table(), b.table())


def test_trajectory_csv_is_written_in_slices_with_the_same_text(tmp_path, monkeypatch):
    import io

    from smcde.engine import simulate as module

    r = smcde.simulate(short("third-order", 1.5, controller__law="super-twisting"))
    monkeypatch.setattr(module, "CSV_ROWS", 333)
    r.to_csv(tmp_path / "sliced.csv")
    buffer = io.StringIO()
    for row in r.table():
        buffer.write(",".join(repr(float(v)) for v in row) + "\n")
    header, body = (tmp_path / "sliced.csv").read_text().split("\n", 1)
    assert header.split(",") == module.csv_columns(3, extra=("w",))
    assert body == buffer.getvalue()
