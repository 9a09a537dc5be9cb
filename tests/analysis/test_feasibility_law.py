"""The report's predicted demand is the controller's own: every v the analysis computes
along its predicted states equals the compiled controller sample at those states, and
the reference controller of tests/reference_controller.py to rounding."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.analysis import feasibility_law
from smcde.control import arithmetic
from smcde.control.controller import controller_sample, scratch_size, state_size
from smcde.model.controller_inputs import controller_config, nominal_row

from ..reference_controller import ReferenceController


def _spy(monkeypatch):
    calls = []

    def recorded(config, row, t, yd, x, w, xi, reaching):
        out = arithmetic.law_along(config, row, t, yd, x, w, xi, reaching)
        calls.append((t.copy(), yd.copy(), x.copy(), w.copy(), xi.copy(), reaching, out[2]))
        return out
    monkeypatch.setattr(feasibility_law, "law_along", recorded)  # law_at's call
    return calls


@pytest.mark.parametrize("values", [
    {},
    {"controller.switching": "tanh", "controller.boundary_layer": 0.05},
    {"controller.law": "super-twisting"},
], ids=["sign", "tanh", "super-twisting"])
def test_every_predicted_v_is_the_controller_sample_at_the_predicted_state(monkeypatch, values):
    scenario = smcde.load_scenario("liu-motor").with_values(
        {"simulation.t_final": 2.0, **values})
    problem = smcde.resolve(scenario)
    calls = _spy(monkeypatch)
    report = smcde.feasibility(problem)
    assert calls, "the report computed v without the controller's arithmetic"
    # v_eq (reaching terms off) is the centre of Eq. 14's band; super-twisting has none
    expected = {True} if values.get("controller.law") else {True, False}
    assert {reaching for *_, reaching, _ in calls} == expected
    config, row, n = controller_config(problem), nominal_row(problem), problem.order
    ref, stack = ReferenceController(problem), np.empty(config.code.shape[0] + 1)
    checked = 0
    for t, yd, x, w, xi, reaching, v in calls:
        for i in range(0, t.size, max(t.size // 25, 1)):
            w_i = w[i] if reaching else 0.0
            z = np.zeros(state_size(n))
            z[n], z[n + 1] = w_i, xi[i]
            gains = row._replace(eta=row.eta if reaching else 0.0,
                                 k1=row.k1 if reaching else 0.0)
            got = controller_sample(config, gains, t[i], yd, i, x[i].copy(), z, np.empty(n),
                                    np.empty(scratch_size(n, n)), stack)
            assert got[2] == v[i]
            ref.lam, ref.w, ref.xi = np.zeros(n), w_i, xi[i]  # z is advanced
            ref.eta, ref.gains["k1"] = gains.eta, gains.k1
            assert v[i] == pytest.approx(_reference_v(ref, t[i], x[i], yd[i]),
                                         rel=1e-12, abs=1e-12)
            checked += 1
    assert checked > 50
    assert np.isfinite(report.peak_transient_control)


def _reference_v(ref, t, x, yd_row):
    """v of the reference controller at time t (its step takes a sample index k and
    evaluates f_hat at k Ts: one step of length t)."""
    ts = ref.ts
    ref.ts = t
    try:
        return ref.step(1, x, yd_row=yd_row)["v"]
    finally:
        ref.ts = ts
