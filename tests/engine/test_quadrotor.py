"""benchmarks/mimo/quadrotor.toml: the attitude plant against a rigid body written here
(rotation matrix and Euler's equations, integrated by SciPy's DOP853), the loop against
the implementation of tests/engine/test_channels_kernel.py, and the numbers quoted in
docs/many-inputs.md."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import smcde
from smcde.engine.channels_simulate import channels_metrics

from .test_channels_kernel import _check_against_oracle, _samples

QUADROTOR = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "quadrotor.toml"
#: Luukkonen (2011), Modelling and control of quadcopter, Table 1: kg m^2
INERTIA = np.array([4.856e-3, 4.856e-3, 8.801e-3])


def _rotation(eta):
    """R = Rz(psi) Ry(theta) Rx(phi): body to world (ZYX Euler angles)."""
    phi, theta, psi = eta
    cx, sx, cy, sy, cz, sz = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _angles(rot):
    """The ZYX Euler angles of R (|theta| < pi / 2)."""
    return np.array([np.arctan2(rot[2, 1], rot[2, 2]), -np.arcsin(rot[2, 0]),
                     np.arctan2(rot[1, 0], rot[0, 0])])


def _rates_matrix(eta):
    """E(eta), omega = E eta' (body rates from the Euler-angle rates)."""
    phi, theta, _ = eta
    return np.array([[1, 0, -np.sin(theta)],
                     [0, np.cos(phi), np.sin(phi) * np.cos(theta)],
                     [0, -np.sin(phi), np.cos(phi) * np.cos(theta)]])


def _body(omega, tau):
    """Euler's equations: omega' = I^-1 (tau - omega x I omega)."""
    return (tau - np.cross(omega, INERTIA * omega)) / INERTIA


def _euler_acceleration(x, tau):
    """eta'' from omega' = E eta'' + E' eta', E' eta' by a central difference of E along
    eta' (no hand-derived E')."""
    eta, rate = x[0::2], x[1::2]
    eps = 1e-6
    e_dot = (_rates_matrix(eta + eps * rate) - _rates_matrix(eta - eps * rate)) / (2 * eps)
    omega = _rates_matrix(eta) @ rate
    return np.linalg.solve(_rates_matrix(eta), _body(omega, tau) - e_dot @ rate)


def _f(x, t):
    return _euler_acceleration(x, np.zeros(3))


def _b(x):
    base = _f(x, 0.0)
    return np.column_stack([_euler_acceleration(x, np.eye(3)[j]) - base for j in range(3)])


def _rigid_body_hold(x, tau, ts):
    """x(t + Ts) with tau held: R' = R [omega]x and Euler's equations, DOP853."""
    eta, rate = x[0::2], x[1::2]
    omega = _rates_matrix(eta) @ rate

    def rhs(_t, y):
        rot, w = y[:9].reshape(3, 3), y[9:]
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([(rot @ skew).ravel(), _body(w, tau)])

    y = solve_ivp(rhs, (0.0, ts), np.concatenate([_rotation(eta).ravel(), omega]),
                  method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    eta_next = _angles(y[:9].reshape(3, 3))
    rate_next = np.linalg.solve(_rates_matrix(eta_next), y[9:])
    out = np.empty(6)
    out[0::2], out[1::2] = eta_next, rate_next
    return out


def _short(t_final: float = 1.0):
    data = tomllib.loads(QUADROTOR.read_text())
    data["simulation"]["t_final"] = t_final
    return smcde.scenario_from_dict(data)


def test_the_attitude_plant_is_the_rigid_body():
    result = smcde.simulate(_short())
    ts = result.problem.sample_time
    for k in _samples(result):
        if k + 1 == len(result.t):
            continue
        np.testing.assert_allclose(result.x[k + 1], _rigid_body_hold(result.x[k], result.u[k],
                                                                     ts), rtol=0, atol=1e-9)


def test_the_attitude_loop_against_an_implementation_written_here():
    result = smcde.simulate(_short())
    sc = result.scenario
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated.any(axis=0).all()  # every torque saturates
    _check_against_oracle(
        result, f=_f, b=_b, f_hat=_f, b_hat=_b, d=lambda t: np.zeros(3),
        y_d=[lambda t: [0.4 * np.sin(2 * t), 0.8 * np.cos(2 * t), -1.6 * np.sin(2 * t)],
             lambda t: [0.4 * np.cos(1.5 * t), -0.6 * np.sin(1.5 * t),
                        -0.9 * np.cos(1.5 * t)],
             lambda t: [0.8 * np.sin(t) + 0.3, 0.8 * np.cos(t), -0.8 * np.sin(t)]],
        samples=_samples(result))


def test_the_quadrotor_numbers_of_the_docs_page():
    """docs/many-inputs.md quotes these numbers of benchmarks/mimo/quadrotor.toml (10 s)."""
    result = smcde.simulate(smcde.load_scenario(QUADROTOR))
    sc = result.scenario
    channels = channels_metrics(result).channels
    saturated = (result.v > np.array(sc.u_max)) | (result.v < np.array(sc.u_min))
    assert saturated[0].all()  # every torque saturates at the start
    last = [result.t[np.flatnonzero(saturated[:, j])[-1]] for j in range(3)]
    assert [f"{t:.3f}" for t in last] == ["0.073", "0.033", "0.555"]
    assert [f"{c.max_abs_tracking_error_second_half:.2g}" for c in channels] == \
        ["4.2e-06", "2e-06", "2.9e-06"]
    assert [round(c.time_to_accuracy, 3) for c in channels] == [0.959, 0.788, 1.489]
    assert np.all(np.abs(result.u) <= np.array(sc.u_max))
