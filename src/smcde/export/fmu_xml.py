"""``modelDescription.xml`` and ``buildDescription.xml`` of the controller's FMU.

The variables: the output ``u`` (value reference 0), the measured channels as real
inputs (``x_1..x_n`` without an observer, ``meas_1..meas_m`` with one), the tunable
gains as parameters (:data:`smcde.export.fmu_c.TUNABLES`) and the output ``faults``
(the samples with a fault so far, as ``{p}_faults`` counts them). With
``reference.source = "command"`` the inputs ``command_1..`` follow the measured channels:
the command r at t_k, which the controller's reference filter turns into y_d^(0..n). The
value references are :func:`smcde.export.fmu_wrapper.value_references`.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from ..model.problem import Problem
from ..scenario.codes import Observer
from .fmu_c import Tunable
from .fmu_wrapper import WRAPPER_NAME, value_references

__all__ = ["FmuInterface", "interface", "model_description", "build_description",
           "description_document", "TIMING"]

#: the output-timing convention, in the model's description (README's FMU section and the
#: wrapper's comment say the same)
TIMING = ("fmi2DoStep from t_k = startTime + k Ts over Ts runs the controller sample k on "
          "the inputs set before the step (the measurement at t_k); after the step u holds "
          "u_k, the input the plant holds over [t_k, t_k + Ts): u read at t_k + Ts is "
          "smcde simulate's u at t_k. Step the controller before the plant. Before the "
          "first step u = 0.")


@dataclass(frozen=True)
class FmuInterface:
    """The FMU's variables.

    Attributes
    ----------
    inputs : tuple of (str, str)
        Each real input's name and description, in the order the step reads them.
    tunables : tuple of Tunable
        The tunable parameters, in value-reference order.
    refs : dict
        name -> value reference (the inputs under their own names).
    """

    inputs: tuple[tuple[str, str], ...]
    tunables: tuple[Tunable, ...]
    refs: dict[str, int]


def interface(problem: Problem, tunables: tuple[Tunable, ...]) -> FmuInterface:
    """The inputs, parameters and value references of the problem's FMU."""
    measured = problem.scenario.sensor.measured
    if problem.observer.code == Observer.NONE:
        inputs = tuple((f"x_{i}", f"x_{i} at t_k" + (" (x_1 = y)" if i == 1 else
                        f" (derivative {i - 1} of y)")) for i in range(1, problem.order + 1))
    else:
        inputs = tuple((f"meas_{j}", f"the measurement of x_{i} at t_k")
                       for j, i in enumerate(measured, start=1))
    if problem.reference.commanded:
        ref = problem.scenario.reference
        inputs += (("command_1", "the command r at t_k (reference.source = \"command\"): "
                    f"the reference filter (every pole at -{ref.filter_bandwidth!r} rad/s) "
                    "makes y_d^(0..n) of it; NaN, inf or a value outside the command range "
                    "is a fault (the last good command held)"),)
    refs = value_references(len(inputs), tunables)
    named = {name: refs[f"in_{j}"] for j, (name, _) in enumerate(inputs, start=1)}
    refs = {k: v for k, v in refs.items() if not k.startswith("in_")} | named
    return FmuInterface(inputs, tunables, refs)


def _variable(name: str, ref: int, causality: str, variability: str, description: str,
              element: str, initial: str | None = None) -> str:
    init = f' initial="{initial}"' if initial else ""
    return (f'    <ScalarVariable name={quoteattr(name)} valueReference="{ref}" '
            f'causality="{causality}" variability="{variability}"{init}\n'
            f'      description={quoteattr(description)}>\n'
            f'      {element}\n    </ScalarVariable>')


def model_description(problem: Problem, iface: FmuInterface, *, guid: str,
                      model_identifier: str, version: str) -> str:
    """The text of ``modelDescription.xml`` (FMI 2.0, Co-Simulation)."""
    sc, cs = problem.scenario, problem.scenario.controller
    plant = problem.plant
    described = (f"smcde's sampled sliding-mode controller of scenario {sc.name!r} (law = "
                 f"{cs.law}, compensation = {cs.compensation}, switching = {cs.switching}, "
                 f"observer = {problem.observer.kind}). " + TIMING)
    variables = [_variable("u", 0, "output", "discrete",
                           f"the control u_k, within [u_min, u_max] = [{plant.u_min!r}, "
                           f"{plant.u_max!r}]", f'<Real start="{0.0!r}" min='
                           f'"{plant.u_min!r}" max="{plant.u_max!r}"/>', "exact")]
    for name, text in iface.inputs:
        variables.append(_variable(name, iface.refs[name], "input", "continuous", text,
                                   '<Real start="0.0"/>'))
    for t in iface.tunables:
        variables.append(_variable(t.name, iface.refs[t.name], "parameter", "tunable",
                                   f"controller.{t.name}: {t.expected}",
                                   f'<Real start="{t.value!r}"/>', "exact"))
    variables.append(_variable("faults", iface.refs["faults"], "output", "discrete",
                               "samples with a fault so far (a reading NaN, inf or beyond "
                               "simulation.state_limit, a bad command, or a non-finite "
                               "result)",
                               '<Integer start="0"/>', "exact"))
    outputs = f'      <Unknown index="1" dependencies=""/>\n' \
              f'      <Unknown index="{len(variables)}" dependencies=""/>'
    return description_document(sc, guid=guid, described=described, version=version,
                                model_identifier=model_identifier,
                                sample_time=problem.sample_time,
                                errors="errors: a bad call or parameter value",
                                variables=variables, outputs=outputs)


def build_description(model_identifier: str) -> str:
    """``sources/buildDescription.xml``: the one file to compile, with <math.h>'s -lm."""
    return f"""\
<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{model_identifier}">
    <SourceFileSet language="C99">
      <SourceFile name="{WRAPPER_NAME}"/>
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def description_document(sc, *, guid: str, described: str, version: str,
                         model_identifier: str, sample_time: float, errors: str,
                         variables: list[str], outputs: str) -> str:
    """``modelDescription.xml`` around its variables and output indices (FMI 2.0,
    Co-Simulation): the same document for the single- and the multi-input FMU;
    ``errors`` describes the log category of errors."""
    body = "\n".join(variables)
    return f"""\
<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName={quoteattr(sc.name)}
  guid="{guid}"
  description={quoteattr(described)}
  generationTool={quoteattr("smcde " + version)}
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="{model_identifier}"
    canHandleVariableCommunicationStepSize="false"
    canInterpolateInputs="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="{WRAPPER_NAME}"/>
    </SourceFiles>
  </CoSimulation>
  <LogCategories>
    <Category name="logStatusError" description="{errors}"/>
    <Category name="logAll" description="other messages"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="{float(sc.simulation.t_final)!r}" \
stepSize="{sample_time!r}"/>
  <ModelVariables>
{body}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outputs}
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""
