"""Gain tuning by DE over the gains of ``[tune.bounds]``, on short scenarios."""

from __future__ import annotations

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.errors import ResumeError, ScenarioError
from smcde.runtime.checkpoint import Checkpoint
from smcde.studies.tune import tune

from ..conftest import short


def _tunable(t_final=1.0):
    return short("paper-motor-feasible", t_final, controller__b_hat=23.0,
                 controller__switching="sat", tune__population=10, tune__generations=8,
                 tune__bounds={"c": [2.0, 30.0], "eta": [10.0, 16.0]})


def test_tune_improves_the_cost_and_records_gains():
    result = tune(_tunable())
    assert result.fun <= result.initial_cost
    assert set(result.x) == {"c", "eta"} and result.x["c"][-1] == 1.0
    assert result.scenario.controller.eta == pytest.approx(result.x["eta"])
    assert len(result.history) == result.nit + 1 and np.all(np.diff(result.history) <= 0)
    assert result.nfev == 10 * 9


def test_tune_over_sampled_plants():
    sc = _tunable().with_values({"tune.plants": 3, "tune.vary": {"b": "uniform(20, 26)"}})
    result = tune(sc)
    assert result.nfev == 10 * 9 and np.isfinite(result.fun)


def test_tune_needs_bounds():
    with pytest.raises(ScenarioError, match="tune.bounds: no gain to tune"):
        tune(short("liu-motor", 0.5))


def test_cli_tune_end_to_end(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(_tunable().to_toml())
    out = tmp_path / "t"
    assert main(["tune", str(path), "--out", str(out)]) == 0
    assert "cost" in capsys.readouterr().out
    tuned = smcde.load_scenario(out / "tuned.toml")
    assert tuned.controller.eta != 10.5
    for name in ("tune.json", "tune_history.csv", "before_after.png"):
        assert (out / name).stat().st_size > 0


def test_tune_cost_uses_the_estimated_f_parameters():
    sc = smcde.load_scenario("liu-motor").with_values({
        "simulation.t_final": 1.0, "controller.b_hat": "estimate",
        "estimation.parameters": {"b": [10.0, 500.0], "a": [1.0, 100.0]},
        "tune.population": 6, "tune.generations": 2, "tune.bounds": {"eta": [10.0, 15.0]},
        "tune.weight_ise": 1.0, "tune.weight_tv": 1e-4})  # written weights: J unscaled
    result = tune(sc)
    r = smcde.simulate(sc)
    expected = np.sum(r.tracking_error**2) * 1e-3 + 1e-4 * np.sum(np.abs(np.diff(r.u)))
    assert result.initial_cost == pytest.approx(expected, rel=1e-9)


# -- a resumed DE state is checked (issue 13, point 3) --

def _interrupted(tmp_path):
    """A tuning run stopped after 2 generations; its partial folder."""
    def stop(done, total):
        if done == 2:
            raise KeyboardInterrupt
    sc = _tunable(0.5).with_values({"tune.bounds": {"eta": [10.0, 20.0]},
                                    "tune.population": 6, "tune.generations": 4})
    with pytest.raises(KeyboardInterrupt):
        tune(sc, checkpoint_dir=tmp_path / "p", progress=stop)
    return sc, tmp_path / "p"


def _tamper(sc, partial, change):
    """Rewrite the saved DE state through the checkpoint (identity and digest kept valid)."""
    cp = Checkpoint(partial, {"kind": "tune", "scenario": sc.to_dict()}, resume=True)
    state = cp.load("de_state")
    change(state)
    cp.save("de_state", state)


def _best(state):
    return int(np.argmin(state["energies"]))


@pytest.mark.parametrize(("change", "message"), [
    (lambda s: s["population"].__setitem__((_best(s), 0), 5.0),  # eta = 10 + 5 * 10
     r"member \d of the saved DE state has eta = 60 outside tune.bounds.eta = \[10, 20\]"),
    (lambda s: s["population"].__setitem__((0, 0), np.nan), r"member 0 .* has eta = nan outside"),
    (lambda s: s["energies"].__setitem__(_best(s), -1.0),
     r"member \d of the saved DE state has cost -1; a cost is never negative"),
    (lambda s: s["energies"].__setitem__(_best(s), s["energies"][_best(s)] / 2),
     r"the saved cost .* of the best member \(eta = .*\) is not its cost computed now"),
    (lambda s: s.__setitem__("population", s["population"][:, :0]),
     r"the DE state holds population \(6, 0\) .* expected \(NP, 1\)"),
    (lambda s: s.__setitem__("generation", np.array(538)),  # issue 20: "538 of 400"
     r"the saved DE state is at generation 538, expected a whole number from 0 to "
     r"tune.generations = 4"),
    (lambda s: s.__setitem__("generation", np.array(1.5)),
     r"the saved DE state is at generation 1.5, expected a whole"),
    (lambda s: s.__setitem__("history", s["history"][:-1]),
     r"the saved history of the best cost is not 3 non-increasing costs"),
    (lambda s: s.__setitem__("nfev", np.array(10**6)),
     r"the saved evaluation count 1000000 is not possible after 2 generations of 6 members"),
    (lambda s: s.pop("generation"), r"the saved DE state is at generation None"),
], ids=["eta-60-outside-bounds", "nan-gain", "cost-minus-1", "best-cost-halved", "wrong-shape",
        "generation-538-of-4", "generation-not-whole", "history-short", "nfev-impossible",
        "generation-missing"])
def test_a_tampered_de_state_is_refused(tmp_path, change, message):
    sc, partial = _interrupted(tmp_path)
    _tamper(sc, partial, change)
    with pytest.raises(ResumeError, match=r"cannot resume: .*de_state\.npz: " + message):
        tune(sc, checkpoint_dir=partial, resume=True)


def test_an_edited_de_state_file_is_refused(tmp_path):
    sc, partial = _interrupted(tmp_path)
    path = partial / "de_state.npz"
    with np.load(path) as data:
        state = {k: data[k] for k in data.files}
    state["energies"] = np.full_like(state["energies"], -1.0)  # digest not updated
    np.savez(path, **state)
    with pytest.raises(ResumeError, match=r"de_state\.npz: its content was changed"):
        tune(sc, checkpoint_dir=partial, resume=True)
