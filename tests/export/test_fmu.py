"""The FMU of `smcde export fmu` against simulate, run by FMPy.

Each variant is simulated, exported (binary compiled at export time) and driven by
the run's logged readings (the states, or the measurements with a sensor), one
doStep per sample as a master does; the FMU's u after the step from t_k is the
simulation's u at t_k, bit for bit, as for the C replay (tests/export/test_c_code.py).
FMPy's own simulate_fmu with the log as its input signal gives the same, and FMPy's
validate_fmu finds no problem.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

import smcde
from smcde.export.fmu import write_fmu

from ..conftest import short
from .fmu_helpers import Instance, needs_cc

fmpy = pytest.importorskip("fmpy")
from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

#: (id, scenario): laws, compensations, switching functions, observers and sensors
VARIANTS = {
    "liu-paper-sign": short("liu-motor", 0.5, plant__u_max=0.08),
    "paper-st-clamping": short("paper-motor-feasible", 0.5, controller__law="super-twisting",
                               controller__compensation="clamping"),
    "paper-st-backcalc": short("paper-motor-feasible", 0.5, controller__law="super-twisting",
                               controller__compensation="back-calculation"),
    "third-cgr-tanh": short("third-order", 0.5, controller__compensation="chen-ge-ren",
                            controller__switching="tanh"),
    "feasible-deadzone-sat": short("paper-motor-feasible", 0.5,
                                   controller__compensation="deadzone",
                                   controller__switching="sat"),
    "liu-none": short("liu-motor", 0.5, plant__u_max=0.08, controller__compensation="none"),
    "liu-fd-noise": short("liu-motor", 0.5, plant__u_max=0.08, sensor__measured="y",
                          sensor__noise_std=1e-3, controller__observer="finite-difference"),
    "liu-levant": short("liu-motor", 0.5, sensor__measured="y", sensor__noise_std=1e-4,
                        controller__observer="levant"),
    "third-hg-quant": short("third-order", 0.5, sensor__measured="y",
                            sensor__quantization=1e-4, controller__observer="high-gain"),
    "liu-ekf-delay": short("liu-motor", 0.5, plant__u_max=0.08, sensor__measured="y",
                           sensor__noise_std=5e-3, sensor__delay=2,
                           controller__observer="extended-kalman"),
    # controller.discretization = "implicit" (docs/implicit-law.md)
    "liu-implicit-sign": short("liu-motor", 0.5, plant__u_max=0.08,
                               controller__discretization="implicit"),
    "paper-st-implicit-clamping": short("paper-motor", 0.5, controller__law="super-twisting",
                                        controller__compensation="clamping",
                                        controller__discretization="implicit"),
    "liu-levant-implicit": short("liu-motor", 0.5, sensor__measured="y",
                                 sensor__noise_std=1e-4, controller__observer="levant",
                                 controller__discretization="implicit"),
    # with the one-sample disturbance estimate (its states after the observer's)
    "paper-implicit-estimate": short("paper-motor", 0.5, controller__discretization="implicit",
                                     controller__disturbance_estimate="one-sample"),
    "liu-levant-implicit-estimate": short("liu-motor", 0.5, sensor__measured="y",
                                          sensor__noise_std=1e-4, controller__observer="levant",
                                          controller__discretization="implicit",
                                          controller__disturbance_estimate="one-sample",
                                          controller__disturbance_estimate_gain=0.5),
}


def _readings(run):
    return run.measurement if run.problem.observer.kind != "none" else run.x


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{id: (simulate result, FmuExport)}."""
    root = tmp_path_factory.mktemp("fmu")
    out = {}
    for name, sc in VARIANTS.items():
        run = smcde.simulate(sc)
        out[name] = run, write_fmu(run.problem, root / name)
    return out


@needs_cc
@pytest.mark.parametrize("name", list(VARIANTS))
def test_the_fmu_returns_simulate_u_sample_by_sample(exported, name, tmp_path):
    run, fmu = exported[name]
    inst = Instance(fmu.path, tmp_path)
    assert inst.get("u") == 0.0  # before the first step
    u = inst.drive(_readings(run))
    # the sign switching of Eq. 14 flips on a last-ulp difference of s only at s = 0
    np.testing.assert_array_equal(u, run.u)
    assert inst.get("faults") == 0 and inst.messages == []
    inst.close()


def test_the_variants_cover_what_they_say(exported):
    kinds = {run.problem.observer.kind for run, _ in exported.values()}
    assert kinds == {"none", "finite-difference", "levant", "high-gain", "extended-kalman"}
    saturated = [n for n, (run, _) in exported.items() if np.any(run.delta_u != 0)]
    assert len(saturated) >= 5, saturated  # the compensations have something to do
    comps = {run.problem.scenario.controller.compensation for run, _ in exported.values()}
    assert comps >= {"paper", "clamping", "back-calculation", "chen-ge-ren", "deadzone", "none"}


@needs_cc
@pytest.mark.parametrize("name", ["liu-paper-sign", "liu-ekf-delay", "paper-st-clamping",
                                  "paper-st-implicit-clamping"])
def test_fmpy_simulate_fmu_with_the_log_as_input_gives_u(exported, name):
    run, fmu = exported[name]
    readings = _readings(run)
    signal = np.array([(t, *r) for t, r in zip(run.t, readings)],
                      dtype=[("time", float)] + [(n, float) for n in fmu.inputs])
    res = simulate_fmu(str(fmu.path), input=signal, stop_time=float(run.t[-1]) + fmu.sample_time,
                       output=["u", "faults"])
    # FMPy records u after each doStep: row k + 1 (at t_k + Ts) holds u_k
    assert res["time"][0] == 0.0 and res["u"][0] == 0.0 and len(res) == len(run.u) + 1
    np.testing.assert_array_equal(res["u"][1:], run.u)
    assert np.all(res["faults"] == 0)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_fmpy_validates_the_fmu(exported, name):
    _, fmu = exported[name]
    assert validate_fmu(str(fmu.path)) == []


def test_model_description_declares_inputs_output_parameters_and_step(exported):
    from fmpy import read_model_description

    run, fmu = exported["third-hg-quant"]
    md = read_model_description(str(fmu.path))
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["meas_1"]
    assert by["u"].causality == "output" and by["u"].type == "Real"
    assert float(by["u"].min) == run.problem.plant.u_min
    assert by["faults"].causality == "output" and by["faults"].type == "Integer"
    assert float(md.defaultExperiment.stepSize) == run.problem.sample_time
    tunable = {v.name: float(v.start) for v in md.modelVariables if v.variability == "tunable"}
    assert tunable == {"b_hat": run.problem.controller.b_hat,
                       "k": float(run.problem.scenario.controller.k),
                       "eta": float(run.problem.scenario.controller.eta),
                       "boundary_layer": float(run.problem.scenario.controller.boundary_layer)}
    cgr, cgr_fmu = exported["third-cgr-tanh"]
    cgr_md = read_model_description(str(cgr_fmu.path))
    assert {v.name: float(v.start) for v in cgr_md.modelVariables if v.name.startswith("aux")
            } == {k: cgr.problem.controller.gains[k] for k in ("aux_gain", "aux_threshold")}
    assert "u read at t_k + Ts is smcde simulate's u at t_k" in md.description
    _, full = exported["paper-st-clamping"]
    assert full.inputs == ("x_1", "x_2")
    assert set(full.parameters) == {"b_hat", "k", "k1", "k2", "antiwindup_gain"}
    names = set(zipfile.ZipFile(fmu.path).namelist())
    assert {"modelDescription.xml", "sources/smcde_fmu.c", "sources/smcde_controller.c",
            "sources/smcde_controller.h", "sources/fmi2Functions.h",
            "sources/buildDescription.xml"} <= names


@needs_cc
def test_a_parameter_set_before_the_run_is_the_scenario_with_it(tmp_path):
    """b_hat and eta set through the FMU == a scenario exported with those values."""
    base = VARIANTS["liu-paper-sign"]
    changed = base.with_values({"controller.b_hat": 0.9 * float(base.plant.b),
                                "controller.eta": 0.2})
    run = smcde.simulate(changed)
    fmu = write_fmu(smcde.resolve(base), tmp_path / "base")
    inst = Instance(fmu.path, tmp_path / "x", start={"b_hat": changed.controller.b_hat,
                                                     "eta": 0.2})
    assert inst.get("b_hat") == changed.controller.b_hat
    np.testing.assert_array_equal(inst.drive(run.x), run.u)
    assert not np.array_equal(smcde.simulate(base).u, run.u)  # the change shows in u
    inst.close()


@needs_cc
def test_two_instances_stepped_in_turn_keep_their_own_parameters(tmp_path):
    base = VARIANTS["paper-st-clamping"]
    other = base.with_values({"controller.b_hat": 1.1 * float(base.plant.b)})
    runs = [smcde.simulate(base), smcde.simulate(other)]
    fmu = write_fmu(runs[0].problem, tmp_path)
    first = Instance(fmu.path, tmp_path / "a")
    second = Instance(fmu.path, tmp_path / "b", start={"b_hat": other.controller.b_hat})
    u = np.array([[inst.step(run.x[k]) for inst, run in zip((first, second), runs)]
                  for k in range(len(runs[0].t))])
    np.testing.assert_array_equal(u[:, 0], runs[0].u)
    np.testing.assert_array_equal(u[:, 1], runs[1].u)
    assert not np.array_equal(runs[0].u, runs[1].u)
    first.close()
    second.close()


@needs_cc
def test_a_parameter_changed_between_steps_takes_effect_at_the_next_sample(tmp_path):
    """Tuning k at sample j: samples before j are the old scenario's, the sample j is
    the stepping controller's with the new k started from the old one's states."""
    sc = VARIANTS["liu-paper-sign"]
    run = smcde.simulate(sc)
    j = 200
    fmu = write_fmu(run.problem, tmp_path)
    inst = Instance(fmu.path, tmp_path / "x")
    before = inst.drive(run.x[:j])
    inst.set("k", 3.0 * float(sc.controller.k) + 1.0)
    after = inst.step(run.x[j])
    np.testing.assert_array_equal(before, run.u[:j])
    # at sample j only the term k * sigma changed: v = (m_eq - reach - k sigma) / b_hat
    old_v, s_j = run.v[j], run.s[j]
    b_hat = run.problem.controller.b_hat
    new_v = old_v - (3.0 * float(sc.controller.k) + 1.0 - float(sc.controller.k)) * s_j / b_hat
    lo, hi = run.problem.plant.u_min, run.problem.plant.u_max
    np.testing.assert_allclose(after, min(max(new_v, lo), hi), rtol=1e-12, atol=1e-15)
    inst.close()


@needs_cc
@pytest.mark.parametrize("name,value,expected", [
    ("b_hat", 0.0, "a finite nonzero number"), ("eta", -1.0, "a number >= 0"),
    ("k", math.nan, "a number >= 0")])
def test_a_bad_parameter_is_refused_with_its_name_and_rule(exported, tmp_path, name, value,
                                                           expected):
    from fmpy.fmi1 import FMICallException

    run, fmu = exported["liu-paper-sign"]
    inst = Instance(fmu.path, tmp_path)
    old = inst.get(name)
    with pytest.raises(FMICallException, match="fmi2SetReal failed with status 3"):
        inst.set(name, value)
    assert inst.messages == [f"{name} = {value:.17g}: expected {expected}"]
    assert inst.get(name) == old  # unchanged
    np.testing.assert_array_equal(inst.drive(run.x[:20]), run.u[:20])
    inst.close()


@needs_cc
def test_faults_count_bad_readings_as_the_stepping_controller_does(exported, tmp_path):
    run, fmu = exported["liu-fd-noise"]
    readings = _readings(run).copy()
    readings[[50, 51, 300], 0] = [math.nan, math.inf, 2e6]  # 2e6 > state_limit = 1e6
    inst = Instance(fmu.path, tmp_path)
    u = inst.drive(readings)
    ctrl = smcde.DiscreteController(run.problem)
    expected = np.array([ctrl.step(k * ctrl.sample_time, r) for k, r in enumerate(readings)])
    np.testing.assert_array_equal(u, expected)
    assert inst.get("faults") == ctrl.faults == 3
    np.testing.assert_array_equal(u[:50], run.u[:50])
    inst.close()


@needs_cc
def test_k1_set_in_the_implicit_super_twisting_fmu_is_the_scenario_with_it(tmp_path):
    """The implicit solve uses g k1: a k1 set through the FMU enters it at run time."""
    base = VARIANTS["paper-st-implicit-clamping"]
    k1 = 0.7 * smcde.resolve(base).controller.gains["k1"]
    changed = base.with_values({"controller.k1": k1})
    run = smcde.simulate(changed)
    fmu = write_fmu(smcde.resolve(base), tmp_path / "base")
    inst = Instance(fmu.path, tmp_path / "x", start={"k1": k1})
    np.testing.assert_array_equal(inst.drive(run.x), run.u)
    assert not np.array_equal(smcde.simulate(base).u, run.u)
    inst.close()
