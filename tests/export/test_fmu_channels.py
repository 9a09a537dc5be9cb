"""The FMU of a multi-input scenario (smcde.export.c_channels_fmu) against simulate, run by
FMPy: inputs x_1..x_N, outputs u_1..u_m and faults.

The arm (with its unknown payload, through both torque saturations) and three channels of
orders (2, 1, 3) with asymmetric limits (u_min_2 > 0) are exported (the arm's binary
compiled at export time, the three channels' from the FMU's sources with -Wall -Wextra
-Werror -pedantic and the FMI standard's headers) and driven sample by sample with the
runs' logged states as a master does (set x(t_k), doStep(t_k, Ts), read u): u_j after
the step from t_k is simulate's u_j at t_k, bit for bit. FMPy's simulate_fmu with the
log as its input gives the same, validate_fmu finds no problem, and bad readings give
the u and fault count of the stepping controller.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.export.fmu import write_fmu

from .fmu_helpers import CC, Instance, needs_cc
from .test_c_channels import _arm, _three

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

CASES = {"arm": _arm, "three": _three}


#: the strict build of the source-only FMU: with the FMI standard's own headers (FMPy's)
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-ffp-contract=off",
          "-shared", "-fPIC"]


def _strict_binary(fmu, folder: Path) -> None:
    """Compile the sources of a source-only FMU with :data:`STRICT` and the standard's
    fmi2Functions.h in place of smcde's, and put the binary into the FMU."""
    with zipfile.ZipFile(fmu.path) as zf:
        zf.extractall(folder)
    (folder / "sources" / "fmi2Functions.h").unlink()
    binary = f"binaries/linux64/{fmu.model_identifier}.so"
    (folder / "binaries" / "linux64").mkdir(parents=True)
    done = subprocess.run([CC, *STRICT, "-I", str(Path(fmpy.__file__).parent / "c-code"),
                           "-o", str(folder / binary), str(folder / "sources" / "smcde_fmu.c"),
                           "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(fmu.path, "a") as zf:
        zf.write(folder / binary, binary)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{name: (simulate result, FmuExport)}: the arm's binary compiled at export time, the
    three channels' by :func:`_strict_binary` (one compiler call each)."""
    root = tmp_path_factory.mktemp("fmu-channels")
    out = {}
    for name, make in CASES.items():
        run = smcde.simulate(make())
        fmu = write_fmu(run.problem, root / name, compiler=None if name == "arm" else False)
        if name != "arm" and CC is not None:
            _strict_binary(fmu, root / f"{name}-unzipped")
        out[name] = run, fmu
    return out


def _drive(inst: Instance, readings, m: int):
    u = []
    names = [f"u_{j}" for j in range(1, m + 1)]
    for x in readings:
        inst.fmu.setReal([inst.refs[n] for n in inst.inputs], [float(v) for v in x])
        inst.fmu.doStep(currentCommunicationPoint=inst.k * inst.ts,
                        communicationStepSize=inst.ts)
        inst.k += 1
        u.append(inst.fmu.getReal([inst.refs[n] for n in names]))
    return np.array(u)


@needs_cc
@pytest.mark.parametrize("name", list(CASES))
def test_the_fmu_returns_simulate_u_sample_by_sample(exported, name, tmp_path):
    run, fmu = exported[name]
    m = run.scenario.outputs
    inst = Instance(fmu.path, tmp_path)
    assert inst.inputs == [f"x_{q}" for q in range(1, run.scenario.states + 1)]
    before = [inst.get(f"u_{j}") for j in range(1, m + 1)]  # sat_j(0) before the first step
    assert before == [min(max(0.0, lo), hi) for lo, hi in zip(run.scenario.u_min,
                                                               run.scenario.u_max)]
    u = _drive(inst, run.x, m)
    np.testing.assert_array_equal(u, run.u)
    assert inst.get("faults") == 0 and inst.messages == []
    saturated = (run.v > np.array(run.scenario.u_max)) | (run.v < np.array(run.scenario.u_min))
    assert saturated.any(axis=0).all()  # every input saturates on the way
    inst.close()


@needs_cc
def test_fmpy_simulate_fmu_with_the_log_as_input_gives_u(exported):
    run, fmu = exported["three"]
    names = [f"u_{j}" for j in range(1, 4)]
    signal = np.array([(t, *x) for t, x in zip(run.t, run.x)],
                      dtype=[("time", float)] + [(n, float) for n in fmu.inputs])
    res = simulate_fmu(str(fmu.path), input=signal, stop_time=float(run.t[-1]) + fmu.sample_time,
                       output=[*names, "faults"])
    # FMPy records the outputs after each doStep: row k + 1 (at t_k + Ts) holds u_k
    assert len(res) == len(run.t) + 1 and res["u_2"][0] == 0.05
    np.testing.assert_array_equal(np.column_stack([res[n][1:] for n in names]), run.u)
    assert np.all(res["faults"] == 0)


@pytest.mark.parametrize("name", list(CASES))
def test_fmpy_validates_the_fmu(exported, name):
    _, fmu = exported[name]
    assert validate_fmu(str(fmu.path)) == []


def test_the_model_description_declares_u_1_to_u_m_and_the_state_inputs(exported):
    run, fmu = exported["three"]
    md = read_model_description(str(fmu.path))
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "output"] == \
        ["u_1", "u_2", "u_3", "faults"]
    assert fmu.inputs == ("x_1", "x_2", "x_3", "x_4", "x_5", "x_6") and fmu.parameters == ()
    names = set(zipfile.ZipFile(fmu.path).namelist())
    assert {"modelDescription.xml", "sources/smcde_fmu.c", "sources/smcde_controller.c",
            "sources/smcde_controller.h", "sources/buildDescription.xml"} <= names
    for j, (lo, hi) in enumerate(zip(run.scenario.u_min, run.scenario.u_max), start=1):
        assert (float(by[f"u_{j}"].min), float(by[f"u_{j}"].max)) == (lo, hi)
    assert by["faults"].type == "Integer"
    assert "derivative 1 of y_1" in by["x_2"].description
    assert "derivative 2 of y_3" in by["x_6"].description
    assert float(md.defaultExperiment.stepSize) == run.problem.sample_time
    assert "u_j read at t_k + Ts is smcde simulate's u_j at t_k" in md.description


@needs_cc
def test_bad_readings_give_the_stepping_controllers_u_and_faults(exported, tmp_path):
    run, fmu = exported["three"]
    inst = Instance(fmu.path, tmp_path)
    ctrl = smcde.DiscreteController(run.problem)
    readings = run.x[:120].copy()
    readings[0, 2] = np.nan  # before any good reading: y_d_2 is used
    readings[40, [0, 5]] = np.inf, 1e300
    readings[41, 3] = -np.inf
    u = _drive(inst, readings, 3)
    expected = np.array([ctrl.step(k * run.problem.sample_time, x)
                         for k, x in enumerate(readings)])
    np.testing.assert_array_equal(u, expected)
    assert inst.get("faults") == ctrl.faults == 3
    inst.close()


@needs_cc
def test_a_step_other_than_ts_and_setting_an_output_are_refused(exported, tmp_path):
    run, fmu = exported["arm"]
    inst = Instance(fmu.path, tmp_path)
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="fmi2DoStep failed with status 3"):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * inst.ts)
    assert "communicationStepSize = 0.002: expected the sample time 0.001" in inst.messages[-1]
    with pytest.raises(FMICallException, match="fmi2SetReal failed with status 3"):
        inst.fmu.setReal([inst.refs["u_1"]], [1.0])
    assert "is not an input (u_1..u_2 are outputs)" in inst.messages[-1]
    inst.close()
