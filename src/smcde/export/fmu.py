"""The controller of a scenario as an FMI 2.0 Co-Simulation FMU.

:func:`write_fmu` writes ``<name>.fmu``: ``modelDescription.xml``
(:mod:`smcde.export.fmu_xml`), ``sources/`` (the C of ``smcde export c``, its tunable
gains read from the instance, the FMI wrapper :mod:`smcde.export.fmu_wrapper`, the
FMI 2.0 declarations :mod:`smcde.export.fmi2_header` and ``buildDescription.xml``) and,
when a C compiler is on PATH, ``binaries/<platform>/<model identifier>.so`` compiled
at export time. Driven by a simulation's logged measurements it returns that
simulation's u sample by sample (tests/export/test_fmu.py, with FMPy).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import ArgumentError, OutputError
from ..estimation.pipeline import resolve
from ..files import atomic_write_with, output_set
from ..model.channels import ChannelsProblem, resolve_channels
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO_OR_PROBLEM, instance
from ..runtime.arguments import path as path_argument
from ..scenario.channels import ChannelsScenario
from ..scenario.spec import Scenario
from .c_channels_fmu import channels_fmu_files
from .c_code import HEADER_NAME, SOURCE_NAME, _version, c_source
from .fmi2_header import FMI2_HEADER, FMI2_HEADER_NAME
from .fmu_c import tunable_source
from .fmu_wrapper import WRAPPER_NAME, wrapper_source
from .fmu_xml import FmuInterface, build_description, interface, model_description

__all__ = ["write_fmu", "FmuExport", "fmu_files", "COMPILE_FLAGS", "fmu_platform"]

#: flags of the binary compiled at export time: C11 for _Thread_local, no contraction of
#: a*b + c (the bit-exact agreement with smcde), only the fmi2 functions exported
COMPILE_FLAGS = ("-std=c11", "-O2", "-shared", "-fPIC", "-fvisibility=hidden",
                 "-ffp-contract=off")
_COMPILERS = ("gcc", "cc", "clang")
_PREFIX = "smcde"


@dataclass(frozen=True)
class FmuExport:
    """What :func:`write_fmu` wrote.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    model_identifier : str
        The FMU's model identifier (the binary's name).
    binary : str or None
        The binary's path inside the FMU, None for a source-only FMU.
    compiler : str or None
        The compiler that built it (None: none on PATH, or ``compiler=False``).
    inputs : tuple of str
        The real inputs, in the order the step reads them.
    parameters : tuple of str
        The tunable parameters.
    sample_time : float
        The default communication step, Ts.
    """

    path: Path
    model_identifier: str
    binary: str | None
    compiler: str | None
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    sample_time: float


def fmu_platform() -> tuple[str, str] | None:
    """FMI 2.0's platform folder and binary suffix of this machine (None: not supported)."""
    bits = struct.calcsize("P") * 8
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    return None


def _identifier(name: str) -> str:
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return ident if re.match(r"[A-Za-z_]", ident) else f"m_{ident}"


def _file_name(name: str) -> str:
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")[:80]
    return (safe or "unnamed") + ".fmu"


def fmu_files(problem: Problem) -> tuple[dict[str, str], FmuInterface, str]:
    """The FMU's text files (path in the archive -> text), its interface and identifier
    (a ``ChannelsProblem``: the multi-input FMU, :mod:`smcde.export.c_channels_fmu`)."""
    header, source = c_source(problem, prefix=_PREFIX)
    if isinstance(problem, ChannelsProblem):
        ident = _identifier(problem.scenario.name)
        files, iface = channels_fmu_files(problem, header, source, header_name=HEADER_NAME,
                                          source_name=SOURCE_NAME, model_identifier=ident,
                                          version=_version(), prefix=_PREFIX)
        return files, iface, ident
    source, tunables = tunable_source(problem, source, _PREFIX)
    iface = interface(problem, tunables)
    ident = _identifier(problem.scenario.name)
    digest = hashlib.sha256("\0".join(
        [header, source, repr(tunables), repr(iface.inputs), ident]).encode()).digest()
    guid = "{" + str(uuid.UUID(bytes=digest[:16], version=4)) + "}"
    wrapper = wrapper_source(name=problem.scenario.name, guid=guid, m=len(iface.inputs),
                             tunables=tunables, source_name=SOURCE_NAME,
                             fmi_header=FMI2_HEADER_NAME, p=_PREFIX,
                             u_start=repr(min(max(0.0, problem.plant.u_min),
                                              problem.plant.u_max)),
                             commands=1 if problem.reference.commanded else 0)
    files = {"modelDescription.xml": model_description(problem, iface, guid=guid,
                                                       model_identifier=ident,
                                                       version=_version()),
             f"sources/{WRAPPER_NAME}": wrapper, f"sources/{SOURCE_NAME}": source,
             f"sources/{HEADER_NAME}": header, f"sources/{FMI2_HEADER_NAME}": FMI2_HEADER,
             "sources/buildDescription.xml": build_description(ident)}
    return files, iface, ident


def _compile(compiler: str, files: dict[str, str], suffix: str) -> bytes:
    with tempfile.TemporaryDirectory(prefix="smcde-fmu-") as tmp:
        for name, text in files.items():
            if name.startswith("sources/"):
                Path(tmp, name[len("sources/"):]).write_text(text)
        out = Path(tmp, "model" + suffix)
        command = [compiler, *COMPILE_FLAGS, "-o", str(out), str(Path(tmp, WRAPPER_NAME)),
                   "-lm"]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode:
            first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
            raise OutputError(f"{compiler} could not compile the FMU's {WRAPPER_NAME} "
                              f"(exit {done.returncode}): {first}")
        return out.read_bytes()


def _find_compiler(compiler: str | bool | None) -> str | None:
    if compiler is False:
        return None
    if isinstance(compiler, str):
        found = shutil.which(compiler)
        if found is None:
            raise OutputError(f"compiler = {compiler!r}: not found on PATH; expected the "
                              "name or path of a C compiler such as 'gcc'")
        return found
    return next((shutil.which(c) for c in _COMPILERS if shutil.which(c)), None)


def write_fmu(problem: Problem | Scenario | ChannelsProblem | ChannelsScenario,
              out_dir: str | os.PathLike, *,
              compiler: str | bool | None = None) -> FmuExport:
    """Write ``<scenario name>.fmu``, an FMI 2.0 Co-Simulation FMU of the controller.

    Parameters
    ----------
    problem : Problem or Scenario
        A scenario is resolved first (:func:`smcde.resolve`: b_hat estimated when it
        says "estimate"). A multi-input scenario or its ``ChannelsProblem`` gets the
        multi-input FMU (inputs x_1..x_N, outputs u_1..u_m, no tunable parameters:
        :mod:`smcde.export.c_channels_fmu`).
    out_dir : path
        The folder; the file is written atomically (:func:`smcde.files.output_set`).
    compiler : str, False or None
        The C compiler of the binary: None, the first of gcc, cc, clang on PATH (none:
        a source-only FMU); a name or path; False, no binary.

    Returns
    -------
    FmuExport

    Raises
    ------
    OutputError
        The named compiler is not on PATH, or the compiler failed (its first line).
    ScenarioError
        f-hat or y_d cannot be generated as C (as for :func:`smcde.export_c`).

    Examples
    --------
    >>> import smcde, tempfile
    >>> fmu = write_fmu(smcde.load_scenario("liu-motor"), tempfile.mkdtemp(), compiler=False)
    >>> fmu.path.name, fmu.inputs, fmu.binary
    ('liu-motor.fmu', ('x_1', 'x_2'), None)
    """
    if not isinstance(problem, (ChannelsScenario, ChannelsProblem)):
        instance("problem", problem, Problem, Scenario, what=SCENARIO_OR_PROBLEM)
    out_dir = path_argument("out_dir", out_dir)
    instance("compiler", compiler, str, bool, what="a compiler name, False or None", none=True)
    if compiler is True:
        raise ArgumentError("compiler", compiler, "a compiler name, False or None")
    if isinstance(problem, ChannelsScenario):  # outputs u_1..u_m
        problem = resolve_channels(problem)
    problem = resolve(problem) if isinstance(problem, Scenario) else problem
    files, iface, ident = fmu_files(problem)
    found = _find_compiler(compiler)
    platform = fmu_platform()
    binary = None
    if found is not None and platform is not None:
        binary = f"binaries/{platform[0]}/{ident}{platform[1]}"
        blobs = {binary: _compile(found, files, platform[1])}
    else:
        blobs = {}
        found = None

    def write(tmp: str) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, data in [*files.items(), *blobs.items()]:
                info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)

    with output_set(out_dir, record=False) as out:  # no bookkeeping beside the .fmu
        path = atomic_write_with(Path(out) / _file_name(problem.scenario.name), write)
    return FmuExport(path, ident, binary, found, tuple(n for n, _ in iface.inputs),
                     tuple(t.name for t in iface.tunables), problem.sample_time)
