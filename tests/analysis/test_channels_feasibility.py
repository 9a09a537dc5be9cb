"""The multi-input feasibility report (analysis/channels_feasibility.py) against
computations written here: the arm's torques from its equations of motion, the
single-input report of each channel of a decoupled plant, the coupling term from the
mass matrices, a B_hat singular in the tube, and simulations of the verdicts."""

from __future__ import annotations

import json
import math
import re
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcde
from smcde.analysis.channels_feasibility import (
    box_sup,
    channels_feasibility_report,
    inverse_rcond,
)
from smcde.analysis.channels_feasibility_text import channels_condition_rows
from smcde.cli import main
from smcde.model.channels import resolve_channels
from smcde.scenario.channels import channels_from_dict

ARM = Path(__file__).resolve().parents[2] / "benchmarks" / "mimo" / "arm.toml"
#: the arm's published parameters (benchmarks/mimo/arm.toml, written again here)
LINKS = dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=0.083, I2=0.083, g=9.81)
ON_REFERENCE = [0.0, 0.5, 0.5, 0.0]  # q1 = 0.5 sin t, q2 = 0.5 cos t and their rates at 0


def _arm(**values):
    return smcde.load_scenario(ARM).with_values({"simulation.t_final": 4.0, **values})


@lru_cache(maxsize=1)
def _on_reference():
    """The arm started on its reference, over 4 s, and its report (shared by the tests)."""
    scenario = _arm(**{"plant.x0": ON_REFERENCE})
    return scenario, smcde.feasibility(scenario)


def _mass(q2, p):
    """M(q) of the planar two-link arm (Spong, Robot Modeling and Control, Sec. 7.3)."""
    m11 = (p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2
           + 2 * p["l1"] * p["lc2"] * np.cos(q2)) + p["I1"] + p["I2"])
    m12 = p["m2"] * (p["lc2"] ** 2 + p["l1"] * p["lc2"] * np.cos(q2)) + p["I2"]
    m22 = p["m2"] * p["lc2"] ** 2 + p["I2"] + 0 * q2
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def _torque(t, p):
    """tau = M(q) q'' + C(q, q') q' + g(q) along q_d = (0.5 sin t, 0.5 cos t)."""
    q1, q2 = 0.5 * np.sin(t), 0.5 * np.cos(t)
    d1, d2 = 0.5 * np.cos(t), -0.5 * np.sin(t)
    a = np.stack([-0.5 * np.sin(t), -0.5 * np.cos(t)], -1)
    h = p["m2"] * p["l1"] * p["lc2"] * np.sin(q2)
    coriolis = np.stack([-h * (2 * d1 * d2 + d2 ** 2), h * d1 ** 2], -1)
    gravity = np.stack([(p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g"] * np.cos(q1)
                        + p["m2"] * p["lc2"] * p["g"] * np.cos(q1 + q2),
                        p["m2"] * p["lc2"] * p["g"] * np.cos(q1 + q2)], -1)
    return np.einsum("kij,kj->ki", _mass(q2, p), a) + coriolis + gravity


def test_arm_reference_demand_is_the_torque_the_reference_needs():
    # the payload: the plant's link 2 of 1.3 kg, the controller's model 1 kg
    rep = smcde.feasibility(_arm(**{"plant.params.m2": 1.3, "controller.params.m2": 1.0}))
    model, true = LINKS, {**LINKS, "m2": 1.3}
    np.testing.assert_allclose(rep.reference_demand, _torque(rep.t, model), rtol=1e-10,
                               atol=1e-10)
    np.testing.assert_allclose(rep.required_u, _torque(rep.t, true), rtol=1e-10, atol=1e-10)
    need = _torque(rep.t, true)
    for j, row in enumerate(rep.inputs):
        assert row.required_u_min == pytest.approx(need[:, j].min(), rel=1e-10)
        assert row.required_u_max == pytest.approx(need[:, j].max(), rel=1e-10)
        assert row.required_margin == pytest.approx(
            min(row.u_max - need[:, j].max(), need[:, j].min() - row.u_min), rel=1e-10)
        assert row.required_exceeds_limit_fraction == 0.0
    # the controller's first sample: v(0), s(0) as the stepping controller computes them
    ctrl = smcde.DiscreteController(_arm(**{"plant.params.m2": 1.3,
                                            "controller.params.m2": 1.0}))
    ctrl.step(0.0, [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose([u.initial_control for u in rep.inputs], ctrl.state.v,
                               rtol=1e-12)
    np.testing.assert_allclose([c.initial_sliding_variable for c in rep.channels],
                               ctrl.state.s, rtol=1e-12)
    assert rep.transient_saturates and rep.classification == "NOT GUARANTEED"


def test_exact_model_gives_no_coupling():
    # B_hat = B, the same expressions: (B - B_hat) u and E = B B_hat^-1 - I are 0
    rep = channels_feasibility_report(resolve_channels(_arm()))
    assert np.max(rep.coupling_matrix) == 0.0
    for c in rep.channels:
        assert c.coupling_term == 0.0 and c.coupling_reference == 0.0
        assert c.coupling_row_sum == 0.0
        assert c.f_mismatch == 0.0 and c.uncertainty_bound == 0.0


def test_coupling_term_against_the_mass_matrices():
    rep = smcde.feasibility(_arm(**{"plant.params.m2": 1.3, "controller.params.m2": 1.0,
                                    "plant.x0": ON_REFERENCE,
                                    "controller.eta": [40.0, 80.0]}))
    true, model = {**LINKS, "m2": 1.3}, LINKS
    q2 = 0.5 * np.cos(rep.t)
    b, b_hat = np.linalg.inv(_mass(q2, true)), np.linalg.inv(_mass(q2, model))
    u_max = np.array([25.0, 10.0])
    direct = (np.abs(b - b_hat) @ u_max).max(axis=0)  # symmetric limits: sum |.| u_max_j
    np.testing.assert_allclose([c.coupling_reference for c in rep.channels], direct,
                               rtol=1e-10)
    assert rep.tube_converged
    radius = max(c.transient_tube_radius[0] for c in rep.channels)
    # over the tube: at least the reference's values, at most the largest over the range
    # of q2 the tube's box covers (M depends on q2 only)
    wide = np.linspace(-0.5 - radius, 0.5 + radius, 4001)
    bw, bhw = np.linalg.inv(_mass(wide, true)), np.linalg.inv(_mass(wide, model))
    upper = (np.abs(bw - bhw) @ u_max).max(axis=0)
    e_wide = np.abs(bw @ np.linalg.inv(bhw) - np.eye(2)).max(axis=0)
    e_ref = np.abs(b @ np.linalg.inv(b_hat) - np.eye(2)).max(axis=0)
    for i, c in enumerate(rep.channels):
        assert direct[i] * (1 - 1e-3) <= c.coupling_term <= upper[i] * (1 + 1e-9)
        assert c.uncertainty_bound == pytest.approx(
            c.disturbance_bound + max(c.f_mismatch, c.f_mismatch_transient)
            + max(c.coupling_reference, c.coupling_term), rel=1e-8)  # sups of the last round
        assert c.eta_covers_uncertainty == (c.eta >= c.uncertainty_bound)
    got = np.array(rep.coupling_matrix)
    assert np.all(got >= e_ref * (1 - 1e-3)) and np.all(got <= e_wide * (1 + 1e-9))
    assert "sup|((B - B_hat) u)_2|" in rep.verdict


#: channels that do not couple, each as one writes it alone (states x1..xn of its own):
#: order, f, b, b_hat, d, x0, y_d, mu, c, m, eta
CHANNELS = {
    "a": (2, "-a*x2", 2.0, 1.8, "0.3*sin(2*t)", [0.1, 0.0], "0.5*sin(t)", 0.01,
          [10.0, 1.0], [5.0, 5.0], 2.5),
    "b": (2, "-0.5*sin(x1)", 1.5, 1.5, "0", [-0.05, 0.2], "0.3*cos(t)", 0.02,
          [10.0, 1.0], [5.0, 5.0], 1.0),
    "c": (1, "-0.5*a*x1", 1.5, 1.2, "0.1*cos(t)", [0.1], "0.3*cos(t)", 0.02,
          [1.0], [5.0], 2.0),
    "d": (3, "-0.2*x3 + 0.1*a*x2", 1.0, 1.1, "0", [0.0, 0.2, 0.0], "0.2*sin(t)", 0.02,
          [25.0, 10.0, 1.0], [5.0, 5.0, 5.0], 1.5),
}


def _decoupled(names=("a", "b"), **controller):
    """The channels ``names`` side by side: B and B_hat diagonal, f_i of channel i's own
    states (renamed to their place in x)."""
    rows = [CHANNELS[n] for n in names]
    m, at, f = len(rows), 0, []
    for row in rows:
        f.append(re.sub(r"x(\d+)", lambda g, at=at: f"x{at + int(g.group(1))}", row[1]))
        at += row[0]

    def diagonal(k):
        return [[str(row[k]) if i == j else "0" for j in range(m)] for i, row in enumerate(rows)]

    return {
        "plant": {"outputs": m, "order": [r[0] for r in rows], "f": f, "b": diagonal(2),
                  "u_max": [4.0] * m, "u_min": [-3.0] * m, "disturbance": [r[4] for r in rows],
                  "x0": [v for r in rows for v in r[5]], "params": {"a": 1.0}},
        "reference": {"y_d": [r[6] for r in rows], "mu": [r[7] for r in rows]},
        "controller": {"c": [r[8] for r in rows], "m": [r[9] for r in rows],
                       "eta": [r[10] for r in rows], "k": [1.0] * m, "switching": "sat",
                       "boundary_layer": [0.05] * m, "b_hat": diagonal(3),
                       "params": {"a": 0.8}, **controller},
        "simulation": {"t_final": 4.0, "sample_time": 0.001, "substeps": 1}}


def _single(data: dict, i: int, names=("a", "b")) -> smcde.Scenario:
    """Channel i of the decoupled plant, written as a single-input scenario."""
    row, c = CHANNELS[names[i]], data["controller"]
    return smcde.scenario_from_dict({
        "plant": {"order": row[0], "f": row[1], "b": row[2], "u_max": 4.0, "u_min": -3.0,
                  "disturbance": row[4], "x0": row[5], "params": {"a": 1.0}},
        "reference": {"y_d": row[6], "mu": row[7]},
        "controller": {"c": c["c"][i], "m": row[9], "eta": row[10], "k": 1.0,
                       "switching": "sat", "boundary_layer": 0.05, "b_hat": row[3],
                       "params": {"a": 0.8}},
        "simulation": data["simulation"]})


@pytest.mark.parametrize("names", [("a", "b"), ("a", "c", "d")], ids=["n=(2,2)", "n=(2,1,3)"])
def test_decoupled_channels_are_the_single_input_reports(names):
    data = _decoupled(names)
    rep = smcde.feasibility(channels_from_dict(data))
    singles = [smcde.feasibility(_single(data, i, names)) for i in range(len(names))]
    assert rep.tube_converged
    for c, u, one in zip(rep.channels, rep.inputs, singles):
        assert c.f_mismatch == pytest.approx(one.f_mismatch, rel=1e-12)
        assert c.f_mismatch_transient == pytest.approx(one.f_mismatch_transient, rel=1e-9)
        assert max(c.coupling_reference, c.coupling_term) == pytest.approx(
            one.b_mismatch_term, rel=1e-12)
        assert c.uncertainty_bound == pytest.approx(one.uncertainty_bound, rel=1e-9)
        assert c.disturbance_bound == pytest.approx(one.disturbance_bound, rel=1e-12)
        if one.f_mismatch_transient > 0:  # (an exact f_hat: the single-input report skips
            np.testing.assert_allclose(c.transient_tube_radius,   # the tube, radius 0)
                                       one.transient_tube_radius, rtol=1e-9)
        assert c.quasi_sliding_band == pytest.approx(one.quasi_sliding_band, rel=1e-9)
        assert c.band_error_bound == pytest.approx(one.band_error_bound, rel=1e-9)
        assert c.reaching_time == pytest.approx(one.reaching_time, rel=1e-9)
        assert c.initial_sliding_variable == pytest.approx(one.initial_sliding_variable,
                                                           rel=1e-12)
        assert u.initial_control == pytest.approx(one.initial_control, rel=1e-12)
        assert u.required_u_min == pytest.approx(one.required_u_min, rel=1e-12)
        assert u.required_u_max == pytest.approx(one.required_u_max, rel=1e-12)
        assert u.manifold_control_min == pytest.approx(one.manifold_control_min, rel=1e-9)
        assert u.manifold_control_max == pytest.approx(one.manifold_control_max, rel=1e-9)
        assert u.switching_fits == one.switching_fits
        assert c.eta_covers_uncertainty == one.eta_covers_uncertainty
        assert c.sample_time_fits == one.sample_time_fits
        # the transient grid is shared by the channels (the longer one's): the time to
        # accuracy agrees within a step of the single-input grid
        assert c.predicted_time_to_accuracy == pytest.approx(one.predicted_time_to_accuracy,
                                                             abs=0.01)
    assert rep.sampled_loop_radius == pytest.approx(
        max(one.sampled_loop_radius for one in singles), rel=1e-9)
    words = {one.classification for one in singles}   # the worst of the channels'
    assert rep.classification == next(w for w in ("INFEASIBLE", "NOT GUARANTEED", "FEASIBLE")
                                      if w in words)


def _singular_in_the_tube():
    """B_hat = [[1, 1], [1, g(x2)]], g = 2 (B_hat = B) for x2 <= 1.9 and 1 (singular) from
    x2 = 2: the reference (|y_d1'| <= 0.3) and the run stay where it is regular, the tube
    of the transient from e_1(0) = 0.6 (|e_1'| up to c_1 |e_1(0)| + |s_1(0)| = 4.5 in it)
    reaches past x2 = 2."""
    return channels_from_dict({
        "plant": {"outputs": 2, "order": [2, 1], "b": [["1", "1"], ["1", "2"]],
                  "u_max": [50.0, 50.0], "x0": [0.6, 0.0, 0.0]},
        "reference": {"y_d": ["0.3*sin(t)", "0"], "mu": [0.05, 0.05]},
        "controller": {"c": [[4.0, 1.0], [1.0]], "m": [[5.0, 5.0], [5.0]],
                       "eta": [0.5, 0.5], "k": [1.0, 1.0],
                       "b_hat": [["1", "1"], ["1", "2 - min(max(10*(x2 - 1.9), 0), 1)"]]},
        "simulation": {"t_final": 4.0}})


def test_b_hat_singular_in_the_tube_is_not_guaranteed():
    sc = _singular_in_the_tube()
    rep = smcde.feasibility(sc)
    assert rep.rcond_reference > 0.1   # regular on the reference
    assert rep.rcond_tube == 0.0 and not rep.b_hat_invertible
    assert rep.classification == "NOT GUARANTEED"
    assert "B_hat(x) is singular or ill-conditioned in the sampled tube: rcond_1 = 0" in \
        rep.verdict
    result = smcde.simulate(sc)   # the run itself stays where B_hat is regular
    assert np.max(result.x[:, 1]) < 1.9


def test_feasible_verdict_tracks_and_infeasible_saturates():
    feasible, rep = _on_reference()
    assert rep.classification == "FEASIBLE"
    run = smcde.simulate(feasible)
    error = np.abs(run.y - run.y_d)
    for i, c in enumerate(rep.channels):
        assert c.predicted_time_to_accuracy == 0.0
        assert error[:, i].max() <= c.mu
    assert np.all(np.abs(run.u) < np.array([25.0, 10.0]))   # never saturated
    short = _arm(**{"plant.u_max": [15.0, 10.0]})   # gravity alone needs 15.6 at joint 1
    rep = smcde.feasibility(short)
    assert rep.classification == "INFEASIBLE"
    assert rep.inputs[0].required_exceeds_limit_fraction == 1.0
    assert rep.inputs[0].required_margin == pytest.approx(15.0 - rep.inputs[0].required_u_max)
    run = smcde.simulate(short)
    saturated = np.mean(np.abs(run.u[:, 0]) >= 15.0)
    assert saturated > 0.9
    assert np.abs(run.y - run.y_d)[len(run.t) // 2:, 0].max() > rep.channels[0].mu


def test_rcond_against_numpy():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(50, 3, 3))
    a[0] = [[1, 2, 3], [2, 4, 6], [0, 0, 1]]   # singular
    a[1, 0, 0] = np.nan                        # undefined
    inverse, rcond = inverse_rcond(a)
    assert rcond[0] == 0.0 and np.all(np.isnan(inverse[0]))
    assert np.isnan(rcond[1])
    np.testing.assert_allclose(rcond[2:], [1.0 / np.linalg.cond(m, 1) for m in a[2:]],
                               rtol=1e-10)
    np.testing.assert_allclose(inverse[2:], np.linalg.inv(a[2:]), rtol=1e-10, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(row=st.lists(st.floats(-10, 10), min_size=1, max_size=4),
       data=st.data())
def test_box_sup_is_the_largest_corner(row, data):
    m = len(row)
    lo = np.array(data.draw(st.lists(st.floats(-5, 0.5), min_size=m, max_size=m)))
    width = np.array(data.draw(st.lists(st.floats(0, 5), min_size=m, max_size=m)))
    hi = lo + width
    corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(m, -1).T
    expected = np.abs(corners @ np.array(row)).max()
    assert box_sup(np.array(row), lo, hi) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_command_prints_the_table_and_exits_by_verdict(tmp_path, capsys):
    shipped = tmp_path / "arm.toml"
    shipped.write_text(_arm().to_toml())
    assert main(["feasibility", str(shipped)]) == 3
    out = capsys.readouterr().out
    assert "eta_2 covers d, mismatch and coupling" in out
    assert re.search(r"the transient stays inside the limits +NO", out)
    assert "NOT GUARANTEED" in out and "--details" in out
    scenario, rep = _on_reference()
    path = tmp_path / "on-reference.toml"
    path.write_text(scenario.to_toml())
    assert main(["feasibility", str(path), "--details"]) == 0
    out = capsys.readouterr().out
    assert f"channel_2.uncertainty_bound {rep.channels[1].uncertainty_bound:g}" in \
        " ".join(out.split())
    assert out.rstrip().endswith(rep.verdict.split(". ")[-1].rstrip())
    json.dumps(rep.to_dict())   # every field JSON-ready


def test_report_is_frozen_and_refuses_estimation():
    _, rep = _on_reference()
    with pytest.raises(AttributeError):
        rep.classification = "FEASIBLE"   # type: ignore[misc]
    with pytest.raises(TypeError, match="EstimationResult"):
        smcde.feasibility(_arm(), estimation=object())
    with pytest.raises(TypeError, match="resolved multi-input problem"):
        channels_feasibility_report(_arm())
    assert not math.isnan(rep.sampled_loop_radius)


def test_the_numbers_of_the_page_are_the_reports():
    page = " ".join((ARM.parents[2] / "docs" / "many-inputs.md").read_text().split())
    section = page[page.index("### On the arm"):page.index("## Not built yet")]
    numbers = [float(v) for v in re.findall(r"-?\d+\.\d+", section)]
    # the payload at 10 s: the controller's model is the shipped arm's, so v_ref and v(0)
    # are the shipped arm's as well
    rep = smcde.feasibility(smcde.load_scenario(ARM).with_values(
        {"plant.params.m2": 1.3, "controller.params.m2": 1.0}))
    u1, u2 = rep.inputs
    c1, c2 = rep.channels
    stated = [u1.reference_demand_min, u1.reference_demand_max, u2.reference_demand_min,
              u2.reference_demand_max, u1.reference_demand_margin, u2.reference_demand_margin,
              u1.initial_control, u2.initial_control,
              u1.required_u_min, u1.required_u_max, u2.required_u_min, u2.required_u_max,
              c1.coupling_row_sum, c2.coupling_row_sum, c1.coupling_reference,
              c2.coupling_reference, c1.uncertainty_bound, c2.uncertainty_bound]
    found = [v for v in numbers if v not in (0.5, 0.64, 0.01, 1.3)]  # the scenario's values
    assert len(found) == len(stated), found
    for text, value in zip(found, stated):
        digits = len(str(text).replace("-", "").replace(".", "").lstrip("0"))
        assert float(f"{value:.{digits}g}") == text, (text, value)
    assert not rep.tube_converged and rep.classification == "NOT GUARANTEED"
    assert u1.u_max == 25.0 and u2.u_max == 10.0


def test_held_loop_unstable_at_ts_as_the_single_input_check():
    # channel 1 with c_1 Ts = 3: the held loop is unstable (single-input: radius about
    # |1 - 3 + 9 / 2| = 2.5 for f = 0), the other channel is stable at every Ts
    data = _decoupled(c=[[3000.0, 1.0], [10.0, 1.0]])
    rep = smcde.feasibility(channels_from_dict(data))
    one = smcde.feasibility(_single(data, 0))
    assert not rep.sampled_loop_stable and rep.classification == "NOT GUARANTEED"
    assert rep.sampled_loop_radius == pytest.approx(one.sampled_loop_radius, rel=1e-9)
    assert rep.suggested_sample_time == pytest.approx(one.suggested_sample_time, rel=1e-6)
    assert f"use sample_time <= {rep.suggested_sample_time:.3g} s" in rep.verdict


def test_f_undefined_on_the_reference_is_not_guaranteed():
    # f_1 = 0.001 log|x1| is -inf at y_d1(0) = sin(0) = 0 only (and small elsewhere)
    sc = channels_from_dict({
        "plant": {"outputs": 2, "order": [1, 1], "f": ["0.001*log(abs(x1))", "0"],
                  "b": [["1", "0.2"], ["0", "1"]], "u_max": [5.0, 5.0], "x0": [0.0, 0.0]},
        "reference": {"y_d": ["sin(t)", "0"], "mu": [0.05, 0.05]},
        "controller": {"eta": [0.5, 0.5]}, "simulation": {"t_final": 2.0}})
    rep = smcde.feasibility(sc)
    assert rep.undefined_fraction == pytest.approx(1 / len(rep.t))
    assert rep.classification == "NOT GUARANTEED"
    assert rep.headline.startswith("NOT GUARANTEED: exact tracking fits the limits where it "
                                   "is defined")
    assert "on the reference at 1 samples (first at t = 0 s)" in rep.verdict


def test_a_tube_search_stopped_past_eta_reads_as_a_lower_bound_and_prints_no_nan():
    # the payload with the shipped eta = 2: Delta passes eta in the first round, so the
    # tube is not grown further, the bands are not computed and Delta is a lower bound
    sc = _arm(**{"plant.params.m2": 1.3, "controller.params.m2": 1.0,
                 "simulation.t_final": 2.0})
    rep = smcde.feasibility(sc)
    assert not rep.tube_converged
    rows = channels_condition_rows(rep, resolve_channels(sc))
    text = "\n".join(numbers for _, _, numbers in rows)
    assert "nan" not in text.lower()
    for c in rep.channels:
        i = c.channel
        assert (f"D + |f - f_hat| + |((B - B_hat) u)_{i}| >= {c.uncertainty_bound:.4g} "
                "(= ") in text
        assert c.uncertainty_bound > c.eta
    assert text.count("not computed (no fixed point on Delta)") == 2
