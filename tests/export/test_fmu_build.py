"""The FMU's sources, its source-only form, its guards and `smcde export fmu`.

The sources compile with -Werror in C99 and C11 and against the FMI standard's own
headers (those FMPy ships), so smcde's fmi2Functions.h declares the standard's
interface; a source-only FMU built by FMPy's own build (CMake) runs and gives
simulate's u; a communication step other than Ts or a skipped sample is refused.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import smcde
from smcde.cli import main
from smcde.errors import OutputError
from smcde.export.fmu import write_fmu

from ..conftest import short
from .fmu_helpers import CC, Instance, needs_cc

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

SCENARIO = short("liu-motor", 0.3, plant__u_max=0.08)
STRICT = ["-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-shared", "-fPIC"]


@pytest.fixture(scope="module")
def source_only(tmp_path_factory):
    run = smcde.simulate(SCENARIO)
    return run, write_fmu(run.problem, tmp_path_factory.mktemp("src"), compiler=False)


def _unzip(path, folder):
    with zipfile.ZipFile(path) as zf:
        zf.extractall(folder)
    return Path(folder)


def test_a_source_only_fmu_has_no_binary_and_validates(source_only):
    _, fmu = source_only
    assert fmu.binary is None and fmu.compiler is None
    names = zipfile.ZipFile(fmu.path).namelist()
    assert not any(n.startswith("binaries/") for n in names)
    assert validate_fmu(str(fmu.path)) == []


@needs_cc
@pytest.mark.parametrize("std", ["c99", "c11"])
@pytest.mark.parametrize("headers", ["smcde", "fmi-standard"])
def test_the_sources_compile_strictly_with_either_headers(source_only, tmp_path, std,
                                                          headers):
    _, fmu = source_only
    folder = _unzip(fmu.path, tmp_path) / "sources"
    include = []
    if headers == "fmi-standard":  # the standard's fmi2Functions.h, fmi2FunctionTypes.h, ...
        (folder / "fmi2Functions.h").unlink()
        include = ["-I", str(Path(fmpy.__file__).parent / "c-code")]
    done = subprocess.run([CC, f"-std={std}", *STRICT, *include, "-o", str(tmp_path / "m.so"),
                           str(folder / "smcde_fmu.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@needs_cc
def test_fmpy_builds_the_source_only_fmu_and_it_gives_u(source_only, tmp_path):
    from fmpy.build import build_platform_binary

    run, fmu = source_only
    folder = _unzip(fmu.path, tmp_path / "fmu")
    (tmp_path / "build").mkdir()
    build_platform_binary(folder, build_dir=tmp_path / "build")
    binary = folder / "binaries" / "linux64" / f"{fmu.model_identifier}.so"
    if not binary.is_file():
        pytest.skip("FMPy's build made no linux64 binary on this platform")
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for path in folder.rglob("*"):
            if path.is_file():
                zf.write(path, path.relative_to(folder).as_posix())
    inst = Instance(rebuilt, tmp_path / "x")
    # FMPy's CMake flags are not the export's (-ffp-contract=off): the C replay's tolerance
    np.testing.assert_allclose(inst.drive(run.x), run.u, rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(run.u)))
    inst.close()


@needs_cc
def test_a_step_other_than_ts_or_a_skipped_sample_is_refused(tmp_path):
    from fmpy.fmi1 import FMICallException

    fmu = write_fmu(smcde.resolve(SCENARIO), tmp_path)
    inst = Instance(fmu.path, tmp_path / "x")
    ts = inst.ts
    with pytest.raises(FMICallException, match="fmi2DoStep failed with status 3"):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * ts)
    assert inst.messages[-1] == (f"communicationStepSize = {2 * ts:.17g}: expected the sample "
                                 f"time {ts:.17g} s (one controller sample per step)")
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=ts, communicationStepSize=ts)
    assert inst.messages[-1].startswith(f"currentCommunicationPoint = {ts:.17g}: expected t_k "
                                        "= start + k Ts = 0 (k = 0 samples taken)")
    assert inst.get("u") == 0.0 and inst.get("faults") == 0  # nothing ran
    inst.close()


def test_a_compiler_not_on_path_is_named(tmp_path):
    with pytest.raises(OutputError, match="compiler = 'no-such-cc': not found on PATH"):
        write_fmu(smcde.resolve(SCENARIO), tmp_path, compiler="no-such-cc")
    assert not any(tmp_path.glob("*.fmu"))


@needs_cc
def test_the_command_writes_the_fmu_and_says_what_it_holds(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", "fmu", "liu-motor", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    fmu = out / "liu-motor.fmu"
    assert fmu.is_file() and validate_fmu(str(fmu)) == []
    assert "inputs: x_1, x_2; output: u, faults; tunable parameters: b_hat, k, eta; " \
           "default step 0.001 s" in text
    assert "binary binaries/linux64/liu_motor.so compiled with " in text
    assert ("timing: doStep from t_k over Ts = 0.001 s reads the inputs set before it; u "
            "after the step is u_k, held by the plant over [t_k, t_k + 0.001 s) (simulate's "
            "u at t_k)") in text
    assert f"wrote {fmu}" in text


def test_the_command_without_binary_or_compiler_says_so(tmp_path, capsys, monkeypatch):
    assert main(["export", "fmu", "liu-motor", "--out", str(tmp_path / "a"),
                 "--no-binary"]) == 0
    assert "sources only (--no-binary)" in capsys.readouterr().out
    monkeypatch.setattr("smcde.export.fmu.shutil.which", lambda name: None)
    assert main(["export", "fmu", "liu-motor", "--out", str(tmp_path / "b")]) == 0
    text = capsys.readouterr().out
    assert "no C compiler (gcc, cc or clang) on PATH: a source-only FMU" in text
    names = zipfile.ZipFile(tmp_path / "b" / "liu-motor.fmu").namelist()
    assert not any(n.startswith("binaries/") for n in names)
