"""Condition 5 after a saturated transient (issue 30, point 1).

The predicted time to accuracy comes from comparison transients with lambda = 0; once
the input saturates y - y_d carries lambda_1, whose recovery time the report does not
bound, so it must neither state a time nor say FEASIBLE.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import smcde


def _double_integrator(x0: float, u_max: float, t_final: float = 1.36, k: float = 20.0):
    # f = 0, b_hat = b, no disturbance, the sign law, the paper compensator
    return smcde.scenario_from_dict({
        "plant": {"order": 2, "f": "0", "b": 1.0, "u_max": u_max, "u_min": -u_max,
                  "disturbance": "0", "x0": [x0, 0.0]},
        "reference": {"y_d": "0", "mu": 0.005},
        "controller": {"eta": 0.5, "k": k, "switching": "sign", "compensation": "paper"},
        "simulation": {"t_final": t_final}})


def _second_half_error(result) -> float:
    half = result.t >= result.t[-1] / 2
    return float(np.max(np.abs(result.tracking_error[half])))


def test_saturated_transient_states_no_time_and_is_not_feasible():
    # Was FEASIBLE with "|e| <= mu predicted from t = 0.595 s <= t_final / 2 = 0.68 s".
    # v(0) = -(c_1 e' ... + eta + k s(0)) = -(0.5 + 20 x 10) = -200.5 against u_max = 2.
    sc = _double_integrator(x0=1.0, u_max=2.0)
    rep = smcde.feasibility(sc)
    assert rep.transient_saturates and rep.transient_saturation_time == 0.0
    assert rep.peak_transient_control == pytest.approx(200.5, rel=1e-9)
    assert rep.saturation_recovery_guaranteed  # it recovers, in a time not bounded
    assert rep.predicted_time_to_accuracy is None and not rep.reaching_fits
    assert rep.classification == "NOT GUARANTEED" and not rep.feasible
    assert rep.verdict.startswith("NOT GUARANTEED: ") and "1 sufficient condition" in rep.verdict
    assert "|e| <= mu predicted from" not in rep.verdict
    assert ("|s| reaches 0.025 within 0.265 s, but v saturates from t = 0 s and y - y_d then "
            "recovers in a time not bounded here: |e| <= mu by t_final / 2 = 0.68 s is not "
            "predicted (limits of +-200.5 avoid it, a smaller |s(0)| = 10 lowers v, a longer "
            "t_final may do, unchecked).") in rep.verdict
    # the run shows why: the error is still far above mu over the second half
    assert _second_half_error(smcde.simulate(sc)) > 10 * 0.005


def test_unsaturated_transient_stays_feasible_with_its_time():
    # x0 = 0.01: s(0) = 0.1, v(0) = -(0.5 + 20 x 0.1) = -2.5 ... with u_max = 5 inside
    sc = _double_integrator(x0=0.01, u_max=5.0)
    rep = smcde.feasibility(sc)
    assert not rep.transient_saturates, rep.verdict
    assert rep.classification == "FEASIBLE", rep.verdict
    tta = rep.predicted_time_to_accuracy
    assert tta is not None and 0 < tta <= 1.36 / 2 and rep.reaching_fits
    assert f"|e| <= mu predicted from t = {tta:.3g} s <= t_final / 2 = 0.68 s" in rep.verdict
    r = smcde.simulate(sc)
    assert _second_half_error(r) <= 0.005
    # the stated time holds to a few samples: the comparison transient is continuous and
    # the law is held (measured 0.102 s against 0.0979 s)
    late = np.flatnonzero(np.abs(r.tracking_error) > 0.005)
    assert 0.9 * tta <= r.t[late[-1] + 1] <= 1.05 * tta


def _audit_module():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "feasibility_audit.py"
    spec = importlib.util.spec_from_file_location("feasibility_audit", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_small_seeded_audit_has_no_feasible_that_misses_mu():
    # on the verdict that stated a time after a saturated transient, three FEASIBLE
    # verdicts of this sample miss mu (all in the saturating set)
    result = _audit_module().audit(count=6, seed=7, saturating=4)
    counts = result["counts"]
    assert sum(c["FEASIBLE"] for c in counts.values()) > 0  # the check has something to see
    assert sum(c["total"] for c in counts.values()) >= 6 + 4 * 3
    assert result["misses"] == [], [(w, i, row) for w, i, _, row in result["misses"]]
