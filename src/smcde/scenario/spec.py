"""Scenarios: the validated, frozen form of a scenario TOML.

A scenario is everything one closed-loop run needs: the plant of Eq. 1 with its
actuator limits, the reference y_d, the controller of Theorem 3.1 and the
sampling. :func:`smcde.load_scenario` reads a file or a built-in name, checks every key
(type, range, length against ``plant.order``), reports all problems together, and
returns a frozen :class:`Scenario` with every default filled in, so the resolved
scenario written next to a run's outputs says exactly what was run.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import tomli_w

from ..errors import Finding, ScenarioError
from ..runtime.arguments import mapping, text
from . import schema
from .channels import ChannelsScenario, channels_from_dict, many_inputs
from .codes import Compensation, Law, ReferenceSource, Switching
from .names import NamesSpec
from .rules import RULES, follows_u_max
from .serialise import scenario_dict
from .study_schema import EstimationSpec

__all__ = ["Scenario", "PlantSpec", "ReferenceSpec", "ControllerSpec", "SimulationSpec",
           "EstimationSpec", "TuneSpec", "SensorSpec", "ActuatorSpec", "MonteCarloSpec",
           "scenario_from_dict"]


@dataclass(frozen=True)
class PlantSpec:
    """``[plant]``: the plant of Eq. 1 and its actuator (Figure 1); ``b`` is a number,
    the value of ``b_expression`` when that is not ``""`` (:mod:`~smcde.scenario.input_gain`)."""

    order: int
    f: str
    b: float
    u_max: float
    u_min: float
    disturbance: str
    disturbance_bound: float | None
    x0: tuple[float, ...]
    params: dict[str, float] = field(default_factory=dict)
    b_expression: str = ""


@dataclass(frozen=True)
class ReferenceSpec:
    """``[reference]``: the desired output y_d(t) and the accuracy mu of Section 2.

    With ``source = "command"`` y_d is the output of the controller's reference filter
    (:mod:`smcde.control.reference_filter`) fed the command r(t) = ``command`` (what a
    caller sends at run time): ``filter_bandwidth`` w (rad/s), optional ``rate_limit``
    and ``accel_limit``, and the range [``command_min``, ``command_max``] of a good command
    (None: +-``simulation.state_limit``). With the default ``source = "expression"`` the
    command keys are None and ``command`` is empty.
    """

    y_d: str
    mu: float
    source: str = "expression"
    command: str = ""
    filter_bandwidth: float | None = None
    rate_limit: float | None = None
    accel_limit: float | None = None
    command_min: float | None = None
    command_max: float | None = None

    @property
    def commanded(self) -> bool:
        """Whether the reference is the filter's output of a command given at run time."""
        return ReferenceSource.of(self.source) == ReferenceSource.COMMAND


@dataclass(frozen=True)
class ControllerSpec:
    """``[controller]``: the sliding surface (Eq. 2), the law and the compensation.

    ``law`` is ``"smc"`` (Eq. 14: ``eta``, ``k``, ``switching``, ``boundary_layer``) or
    ``"super-twisting"`` (``k1``, ``k2``, ``k``, ``antiwindup_gain``);
    ``compensation`` is ``"none"``, ``"paper"`` (Eq. 11 with poles ``m``),
    ``"deadzone"`` (Eq. 11 driven past ``deadzone``), ``"chen-ge-ren"`` (an auxiliary
    state on s: ``aux_gain``, ``aux_threshold``), and for super-twisting also
    ``"back-calculation"`` and ``"clamping"`` (:mod:`smcde.control.laws`). A gain that is
    ``None`` was left out and is defaulted when the scenario is resolved.
    """

    c: tuple[float, ...]
    eta: float
    k: float
    m: tuple[float, ...]
    switching: str
    boundary_layer: float
    b_hat: float | str
    law: str = "smc"
    compensation: str = "paper"
    k1: float | None = None
    k2: float | None = None
    antiwindup_gain: float | None = None
    deadzone: float | None = None
    aux_gain: float | None = None
    aux_threshold: float | None = None
    observer: str | None = None
    observer_epsilon: float | None = None
    observer_lipschitz: float | None = None
    observer_process_noise: float | None = None
    observer_measurement_noise: float | tuple[float, ...] | None = None
    observer_disturbance_order: int | None = None
    disturbance_feedforward: bool | None = None
    params: dict[str, float] = field(default_factory=dict)
    discretization: str = "explicit"
    disturbance_estimate: str = "none"
    disturbance_estimate_gain: float = 1.0
    boundary_layer_default: bool = False

    @property
    def law_code(self) -> Law:
        """``law``'s code (what the package compares; ``law`` is the scenario's word)."""
        return Law.of(self.law)

    @property
    def compensation_code(self) -> Compensation:
        """``compensation``'s code."""
        return Compensation.of(self.compensation)

    @property
    def switching_code(self) -> Switching:
        """``switching``'s code."""
        return Switching.of(self.switching)


@dataclass(frozen=True)
class SensorSpec:
    """``[sensor]``: what the controller measures (:mod:`smcde.scenario.sensor_schema`).

    ``present`` is false when the scenario has no ``[sensor]``: every state measured
    exactly, the paper's assumption. Per-channel tuples follow ``measured``.
    """

    measured: tuple[int, ...]
    noise_std: tuple[float, ...]
    quantization: tuple[float, ...]
    bias: tuple[float, ...]
    delay: int = 0
    seed: int = 1
    stream: int = 0
    present: bool = False
    outlier_probability: float = 0.0
    outlier_std: float = 0.0

    @property
    def exact(self) -> bool:
        """No noise, quantisation, bias, delay or outliers: the true values are measured."""
        return not (any(self.noise_std) or any(self.quantization) or any(self.bias)
                    or self.delay or self.outlier_probability)


@dataclass(frozen=True)
class ActuatorSpec:
    """``[actuator]``: the actuator between u = sat(v) and the plant (absent: ideal)."""

    time_constant: float = 0.0
    rate_limit: float = float("inf")
    dead_zone: float = 0.0
    present: bool = False

    @property
    def ideal(self) -> bool:
        """No lag, no slew limit, no dead zone: u reaches the plant as computed."""
        return self.time_constant == 0 and self.rate_limit == float("inf") and \
            self.dead_zone == 0


@dataclass(frozen=True)
class SimulationSpec:
    """``[simulation]``: horizon, controller sample time, internal RK4 steps per sample.

    ``substeps`` is an integer or ``"auto"`` (chosen from the plant's stiffness when
    the scenario is resolved, :mod:`smcde.model.stiffness`).
    """

    t_final: float
    sample_time: float
    substeps: int | str
    state_limit: float
    allow_unstable_step: bool = False

    @property
    def n_samples(self) -> int:
        """Number of logged rows, t_k = k Ts for k = 0 .. t_final / Ts."""
        return int(round(self.t_final / self.sample_time)) + 1


@dataclass(frozen=True)
class TuneSpec:
    """``[tune]``: DE over controller gains, and the cost it minimises."""

    population: int
    generations: int
    F: float
    CR: float
    seed: int
    weight_ise: float
    weight_tv: float
    plants: int
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    vary: dict[str, str] = field(default_factory=dict)
    second_half: str = "no-worse"
    noise_seeds: int = 1
    noise_quantile: float | None = None
    normalise: bool = False
    ise_scale: float | None = None
    tv_scale: float | None = None


@dataclass(frozen=True)
class MonteCarloSpec:
    """``[montecarlo]``: ``derived`` maps batch keys to expressions evaluated per sample."""

    derived: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario with every default resolved.

    Build one with :func:`load_scenario` or :func:`scenario_from_dict`; change one
    with :meth:`with_values`, which validates again.
    """

    name: str
    description: str
    plant: PlantSpec
    reference: ReferenceSpec
    controller: ControllerSpec
    simulation: SimulationSpec
    estimation: EstimationSpec
    tune: TuneSpec
    sensor: SensorSpec | None = None
    actuator: ActuatorSpec = field(default_factory=ActuatorSpec)
    notes: dict[str, str] = field(default_factory=dict)
    montecarlo: MonteCarloSpec = field(default_factory=MonteCarloSpec)
    names: NamesSpec = field(default_factory=NamesSpec)
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    parsed: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as a TOML-ready mapping (``source`` left out)."""
        return scenario_dict(self)

    def to_toml(self) -> str:
        """The resolved scenario as TOML text, loadable by :func:`load_scenario`."""
        head = f"# resolved scenario {self.name!r}"
        head += f" (from {self.source})\n" if self.source else "\n"
        return head + tomli_w.dumps(self.to_dict())

    def with_values(self, values: dict[str, Any]) -> Scenario:
        """A copy with dotted keys replaced, e.g. ``{"plant.b": 20.0}``, validated again.

        The change applies to the scenario as written: derived defaults (``b_hat = b``,
        b of an expression) follow, a symmetric actuator stays symmetric when only
        ``plant.u_max`` changes (:func:`~smcde.scenario.rules.follows_u_max`, as batches
        do). Tuples and arrays are accepted where TOML has lists.
        """
        mapping("values", values, what="a mapping of dotted keys to values, e.g. "
                                       "{'plant.b': 20.0}")
        data = copy.deepcopy(self.raw) if self.raw else self.to_dict()
        if "plant.u_max" in values and "plant.u_min" not in values and \
                follows_u_max(self.plant.u_min, self.plant.u_max):
            data.get("plant", {}).pop("u_min", None)
        for dotted, value in values.items():
            if isinstance(value, (tuple, np.ndarray, np.generic)):
                value = np.asarray(value).tolist()
            elif isinstance(value, list):
                value = [v.item() if isinstance(v, np.generic) else v for v in value]
            section, _, key = dotted.partition(".")
            if not key or section not in (*schema.SECTIONS, "names", "notes"):
                raise ScenarioError(Finding(dotted, "expected a dotted key like 'plant.b'"))
            table = data.setdefault(section, {})
            *parents, leaf = key.split(".")
            for parent in parents:
                table = table.setdefault(parent, {})
                if not isinstance(table, dict):
                    raise ScenarioError(Finding(dotted, f"{parent!r} is not a table"))
            if not isinstance(table, dict):
                raise ScenarioError(Finding(dotted, f"{section!r} is not a table"))
            table[leaf] = value
        return scenario_from_dict(data, source=self.source)

    def _raw_with_controller_copy(self) -> dict[str, Any]:
        """The mapping as written, with a copy of its ``[controller]`` table to change.

        The other tables are shared, not copied: a scenario's mapping is never changed
        in place (:meth:`with_values` copies it whole before changing it).
        """
        raw = dict(self.raw) if self.raw else self.to_dict()
        table = raw.get("controller", {})
        raw["controller"] = copy.deepcopy(table) if isinstance(table, dict) else {}
        return raw

    def with_controller(self, b_hat: float, params: dict[str, float]) -> Scenario:
        """The scenario as it runs: a numeric ``controller.b_hat`` and every f-hat value.

        The expressions are not parsed again (they are unchanged); ``b_hat`` must be
        a finite nonzero number and ``params`` name parameters of ``plant.f``.
        """
        ok, expected, _ = RULES["controller.b_hat"]
        if not (np.isfinite(b_hat) and ok(np.float64(b_hat))):
            raise ScenarioError(Finding("controller.b_hat", f"= {b_hat!r} is invalid: "
                                        f"expected {expected}"))
        unknown = sorted(set(params) - set(self.plant.params))
        if unknown:
            raise ScenarioError(Finding("controller.params", f"{', '.join(unknown)}: not "
                                        "parameters of plant.f"))
        params = {k: float(params[k]) for k in sorted(params)}
        raw = self._raw_with_controller_copy()
        table = raw["controller"]
        table["b_hat"] = float(b_hat)
        if params:
            table["params"] = dict(params)
        controller = dataclasses.replace(self.controller, b_hat=float(b_hat), params=params)
        return dataclasses.replace(self, controller=controller, raw=raw)

    def with_observer(self, kind: str, gains: dict[str, float],
                      settings: dict[str, Any] | None = None) -> Scenario:
        """The scenario as it runs: ``controller.observer`` resolved and its gains written
        (a number each, or a tuple of one per measured channel; ``settings``: other
        resolved ``[controller]`` values, written as they are)."""
        raw = self._raw_with_controller_copy()
        raw["controller"]["observer"] = kind
        # a gain is one number, or (observer_measurement_noise) one per measured channel
        gains = {name: tuple(float(v) for v in value) if isinstance(value, (tuple, list))
                 else float(value) for name, value in gains.items()}
        raw["controller"].update({name: list(value) if isinstance(value, tuple) else value
                                  for name, value in gains.items()})
        settings = dict(settings or {})
        raw["controller"].update(settings)
        if "boundary_layer" in settings:
            settings["boundary_layer_default"] = False
        controller = dataclasses.replace(self.controller, observer=kind, **gains, **settings)
        return dataclasses.replace(self, controller=controller, raw=raw)

    def with_gains(self, gains: dict[str, float]) -> Scenario:
        """The scenario as it runs: the law's and compensator's gains written out.

        ``gains`` maps optional ``[controller]`` gains (k1, k2, antiwindup_gain,
        deadzone, aux_gain, aux_threshold) to their resolved values; each must pass
        its rule.
        """
        raw = self._raw_with_controller_copy()
        table = raw["controller"]
        for name, value in gains.items():
            ok, expected, _ = RULES[f"controller.{name}"]
            if not (np.isfinite(value) and ok(np.float64(value))):
                raise ScenarioError(Finding(f"controller.{name}", f"= {value!r} is invalid: "
                                            f"expected {expected}"))
            table[name] = float(value)
        controller = dataclasses.replace(self.controller,
                                         **{k: float(v) for k, v in gains.items()})
        return dataclasses.replace(self, controller=controller, raw=raw)


def scenario_from_dict(data: dict[str, Any], *, source: str = ""
                       ) -> Scenario | ChannelsScenario:
    """Validate a scenario mapping (as read from TOML) and resolve its defaults.

    A multi-input mapping (``plant.outputs`` above 1, or a matrix ``plant.b``) gives a
    :class:`~smcde.scenario.channels.ChannelsScenario` (:mod:`smcde.scenario.channels`).

    Raises
    ------
    ScenarioError
        Listing every problem found, each naming the key, the value and what was
        expected.
    """
    mapping("data", data, what="a mapping of the scenario's tables (as read from TOML)")
    text("source", source)
    if many_inputs(data):
        return channels_from_dict(data, source=source)
    problems: list[Finding] = []
    values = schema.validate(data, problems)
    if problems:
        raise ScenarioError(problems, source=source or None)
    p, r, c = values["plant"], values["reference"], values["controller"]
    e = values["estimation"]
    plant = PlantSpec(**{k: p[k] for k in schema.PLANT_KEYS}, b_expression=p["b_expression"])
    return Scenario(
        name=values["name"],
        description=values["description"],
        plant=plant,
        reference=ReferenceSpec(**r),
        controller=ControllerSpec(**c),
        simulation=SimulationSpec(**values["simulation"]),
        estimation=EstimationSpec(**e),
        tune=TuneSpec(**values["tune"]),
        sensor=SensorSpec(**values["sensor"]),
        actuator=ActuatorSpec(**values["actuator"]),
        notes=values["notes"], montecarlo=MonteCarloSpec(**values["montecarlo"]),
        names=values["names"],
        source=source,
        raw=copy.deepcopy(data),
        parsed=values["parsed"],
    )
