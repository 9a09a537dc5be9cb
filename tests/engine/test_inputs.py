"""The kernel's inputs: shared once per problem, nominal values, batch columns."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.control.auxiliary import lambda1_rows, zoh_discretization
from smcde.control.controller import ControllerRow
from smcde.engine.inputs import loop_inputs, shared_inputs, variant_inputs
from smcde.engine.kernel import Variants
from smcde.engine.variants import VARIABLE_KEYS
from smcde.model.controller_inputs import nominal_row, nominal_values, row_of
from smcde.scenario.codes import Compensation, Law, Switching


def _scenario(**controller) -> smcde.Scenario:
    return smcde.scenario_from_dict({
        "plant": {"order": 3, "f": "-a*x3 - c0*x2 + 0.5*sin(x1)", "b": 5.0, "u_max": 2.0,
                  "u_min": -1.5, "disturbance": "0.5*sin(2*t)", "x0": [0.2, -0.1, 0.05],
                  "params": {"a": 2.0, "c0": 1.0}},
        "reference": {"y_d": "sin(t)", "mu": 0.02},
        "controller": {"c": [25.0, 10.0, 1.0], "eta": 0.6, "k": 2.0, "m": [3.0, 4.0, 6.0],
                       "switching": "tanh", "boundary_layer": 0.03, "b_hat": 4.5,
                       "params": {"a": 1.8}, **controller},
        "simulation": {"t_final": 0.2, "sample_time": 0.002, "substeps": 2,
                       "state_limit": 1e4}})


@pytest.fixture(scope="module")
def problem():
    return smcde.resolve(_scenario())


def test_shared_inputs_are_computed_once_per_problem(problem):
    assert shared_inputs(problem) is shared_inputs(problem)
    assert loop_inputs(problem)[0] is shared_inputs(problem)
    assert loop_inputs(problem)[1] is loop_inputs(problem)[1]
    other = smcde.resolve(_scenario())  # an equal scenario, another problem
    assert shared_inputs(other) is not shared_inputs(problem)


def test_shared_inputs_hold_the_problem_values(problem):
    sh = shared_inputs(problem)
    np.testing.assert_array_equal(sh.yd, problem.yd)
    np.testing.assert_array_equal(sh.d_fine, problem.d_fine)
    assert (sh.ts, sh.substeps, sh.limit, sh.mu) == (0.002, 2, 1e4, 0.02)
    assert (sh.switching, sh.law, sh.comp) == (Switching.TANH, Law.SMC, Compensation.PAPER)
    assert sh.code.ndim == 2 and sh.code.shape[1] == 2 and sh.consts.dtype == np.float64


def test_loop_inputs_hold_the_nominal_values(problem):
    _, va = loop_inputs(problem)
    assert all(len(a) == 1 for a in va)
    one = {name: a[0] for name, a in zip(Variants._fields, va)}
    assert (one["b"], one["b_hat"], one["u_min"], one["u_max"]) == (5.0, 4.5, -1.5, 2.0)
    assert (one["eta"], one["k"], one["phi_bl"], one["d_scale"]) == (0.6, 2.0, 0.03, 1.0)
    np.testing.assert_array_equal(one["x0"], [0.2, -0.1, 0.05])
    np.testing.assert_array_equal(one["c"], [25.0, 10.0, 1.0])
    np.testing.assert_array_equal(one["rows"], lambda1_rows([3.0, 4.0, 6.0]))
    phi, gamma = zoh_discretization([3.0, 4.0, 6.0], 0.002)
    np.testing.assert_array_equal(one["phi_m"], phi)
    np.testing.assert_array_equal(one["gamma"], gamma)
    # parameter vectors in the sorted order of plant.parameters: (a, c0)
    assert problem.plant.parameters == ("a", "c0")
    np.testing.assert_array_equal(one["p_true"], [2.0, 1.0])
    np.testing.assert_array_equal(one["p_hat"], [1.8, 1.0])  # c0 defaults to the true value


def test_the_nominal_controller_row_is_the_batch_of_one(problem):
    """model.controller_inputs.nominal_row (feasibility's v(0)) and the kernel's row 0."""
    one, row = row_of(loop_inputs(problem)[1], 0), nominal_row(problem)
    for name in ControllerRow._fields:
        np.testing.assert_array_equal(getattr(row, name), getattr(one, name), err_msg=name)
        assert np.asarray(getattr(row, name)).dtype == np.float64


def test_nominal_values_cover_every_batch_key(problem):
    from smcde.engine.variants import batch_keys

    assert set(nominal_values(problem)) == set(batch_keys(problem))
    assert set(VARIABLE_KEYS) < set(batch_keys(problem))  # and the parameters of f


#: batch key -> the fields of Variants it sets, and a value for 2 rows.
COLUMNS = {
    "plant.b": (("b",), np.array([3.0, 7.0])),
    "controller.b_hat": (("b_hat",), np.array([4.0, 6.0])),
    "plant.u_max": (("u_max",), np.array([1.0, 3.0])),
    "plant.u_min": (("u_min",), np.array([-1.0, -3.0])),
    "controller.eta": (("eta",), np.array([0.1, 0.9])),
    "controller.k": (("k",), np.array([0.0, 5.0])),
    "controller.c": (("c", "pred_p", "pred_g"), np.array([[16.0, 8.0, 1.0], [9.0, 6.0, 1.0]])),
    "controller.m": (("rows", "phi_m", "gamma"), np.array([[1.0, 2.0, 3.0], [5.0, 5.0, 5.0]])),
    "controller.boundary_layer": (("phi_bl",), np.array([0.01, 0.1])),
    "plant.disturbance_scale": (("d_scale",), np.array([0.0, -2.0])),
    "plant.x0": (("x0",), np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])),
    "controller.k1": (("k1",), np.array([1.0, 4.0])),
    "controller.k2": (("k2",), np.array([2.0, 11.0])),
    "controller.antiwindup_gain": (("k_aw",), np.array([0.0, 100.0])),
    "controller.deadzone": (("deadzone",), np.array([0.0, 0.2])),
    "controller.aux_gain": (("aux_gain",), np.array([1.0, 7.0])),
    "controller.aux_threshold": (("aux_threshold",), np.array([1e-3, 0.1])),
    "controller.observer_epsilon": (("obs_gain",), np.array([0.01, 0.05])),
    "controller.observer_lipschitz": (("obs_lipschitz",), np.array([10.0, 300.0])),
    "controller.observer_process_noise": (("obs_q",), np.array([1.0, 50.0])),
    "controller.observer_measurement_noise": (("obs_r", "obs_p0"), np.array([1e-3, 0.2])),
    # every state is measured here (no [sensor]): rows of m = 3 channels
    "sensor.noise_std": (("noise_std",), np.array([[0.0, 1e-3, 2e-3], [0.1, 0.0, 0.0]])),
    "sensor.quantization": (("quantization",), np.array([[1e-3] * 3, [0.0] * 3])),
    "sensor.bias": (("bias",), np.array([[0.5, -0.5, 0.0], [0.0, 0.0, 1.0]])),
}


def _observer_field(key: str, values: np.ndarray, ts: float) -> np.ndarray:
    """The ControllerRow field an observer gain sets, from the rules written out here."""
    if key.endswith("epsilon"):  # K of the high-gain observer: eig((I - K e1') Ad) = p
        out = []
        for eps in values:
            ad = np.array([[1.0, ts, ts ** 2 / 2], [0.0, 1.0, ts], [0.0, 0.0, 1.0]])
            p = np.exp(-ts / eps)
            obs = np.array([np.linalg.matrix_power(ad, i + 1)[0] for i in range(3)])
            phi = np.linalg.matrix_power(ad - p * np.eye(3), 3)
            out.append(phi @ np.linalg.solve(obs, [0.0, 0.0, 1.0]))
        return np.array(out)
    if key.endswith("lipschitz"):
        return values
    if key.endswith("process_noise"):
        return (values * ts) ** 2
    return np.repeat(values[:, None] ** 2, 3, axis=1)  # R on every channel


def test_every_batch_key_has_a_case():
    assert set(COLUMNS) == set(VARIABLE_KEYS)


@pytest.mark.parametrize("key", list(COLUMNS), ids=list(COLUMNS))
def test_a_column_overrides_only_its_key(problem, key):
    fields, values = COLUMNS[key]
    _, nominal = loop_inputs(problem)
    va = variant_inputs(problem, {key: values}, 2)
    for name, got, base in zip(Variants._fields, va, nominal):
        dtype = np.uint64 if name == "noise_key" else np.float64  # a counter, not a value
        assert got.shape[0] == 2 and got.flags.c_contiguous and got.dtype == dtype
        if name in fields or name == "noise_key":  # each variant its own noise stream
            continue
        np.testing.assert_array_equal(got, np.repeat(base, 2, axis=0), err_msg=name)
    if key.startswith("controller.observer_"):
        np.testing.assert_allclose(getattr(va, fields[0]),
                                   _observer_field(key, values, problem.sample_time),
                                   rtol=1e-9)
        if key.endswith("measurement_noise"):  # a measured state starts as uncertain
            np.testing.assert_array_equal(va.obs_p0[:, :3], va.obs_r)
    elif key == "controller.m":
        np.testing.assert_array_equal(va.rows, lambda1_rows(values))
        phi, gamma = zoh_discretization(values, problem.sample_time)
        np.testing.assert_array_equal(va.phi_m, phi)
        np.testing.assert_array_equal(va.gamma, gamma)
    else:
        np.testing.assert_array_equal(getattr(va, fields[0]), values)


def test_a_scalar_column_broadcasts_to_every_row(problem):
    va = variant_inputs(problem, {"plant.b": np.float64(9.0)}, 3)
    np.testing.assert_array_equal(va.b, [9.0, 9.0, 9.0])
    np.testing.assert_array_equal(va.x0, np.tile([0.2, -0.1, 0.05], (3, 1)))


@pytest.mark.parametrize("compensation", ["none", "chen-ge-ren"])
def test_without_the_lambda_chain_gamma_is_zero(compensation):
    on = loop_inputs(smcde.resolve(_scenario()))[1]
    off = loop_inputs(smcde.resolve(_scenario(compensation=compensation)))[1]
    assert np.all(on.gamma != 0.0)
    np.testing.assert_array_equal(off.gamma, np.zeros((1, 3)))
    np.testing.assert_array_equal(off.phi_m, on.phi_m)  # lambda stays 0 from lambda(0) = 0
    np.testing.assert_array_equal(off.rows, on.rows)
