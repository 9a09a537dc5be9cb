"""Scenarios with many inputs: a square plant of m outputs and m saturating inputs.

A scenario is multi-input when ``plant.outputs`` is above 1 or ``plant.b`` is a list of
lists (the matrix form, ``b = [["23"]]`` for m = 1; ``plant.outputs`` is then required); the
single-input form (``plant.outputs`` absent or 1 with a scalar ``b``) is read by
:mod:`smcde.scenario.schema` as before. The plant (docs/many-inputs.md):

    y_i^(n_i) = f_i(x, t) + sum_j b_ij(x, params) u_j + d_i(t),
    u_j = sat_j(v_j) on [u_min_j, u_max_j],

with the states ordered channel by channel, x_1..x_N (N = sum n_i: y_1, y_1', ..,
y_1^(n_1 - 1), y_2, ..). Every per-channel key takes a list of m values: ``plant.order``,
``plant.f``, ``plant.disturbance``, ``plant.u_max``, ``plant.u_min``, ``reference.y_d``,
``reference.mu``, ``controller.eta``, ``controller.k``, ``controller.boundary_layer``;
``controller.c`` and ``controller.m`` a list of n_i numbers per channel; ``plant.b`` and
``controller.b_hat`` are m x m lists of expressions of the states and
``[plant.params]`` (``b_hat`` defaults to ``plant.b`` at ``[controller.params]``);
``[plant.definitions]`` names sub-expressions (written in order, each may use the
states, the parameters and the definitions above it) usable in f and b.

``[estimation]`` takes the single-input keys (:mod:`smcde.scenario.study_schema`); its
``parameters`` are names of ``[plant.params]`` (b is a matrix here: the entries to estimate
are written as named parameters). ``[names]`` is read by
:mod:`smcde.scenario.channels_names` (the single-input keys, a list per channel),
``[tune]`` by :mod:`smcde.scenario.channels_tune` (the gains per channel). What is not
built for m > 1 is refused here, naming the key: ``[sensor]``, ``[actuator]``,
``[montecarlo]``, the implicit discretisation, ``b_hat = "estimate"`` and
``plant.disturbance_bound``. The laws and compensations are the single-input ones
(:data:`COMPENSATIONS`); their gains ``controller.k1``, ``k2``, ``antiwindup_gain``,
``aux_gain``, ``aux_threshold`` take one value per channel and ``deadzone`` one per input;
k1, k2, the back-calculation gain and the dead zone are required when used
(docs/many-inputs.md, "Super-twisting and the other compensations per channel").
:func:`refuse_many_inputs` is what the entry points that take single-input scenarios only
call.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp
import tomli_w

from ..errors import ExpressionError, Finding, ScenarioError
from .channels_names import ChannelsNamesSpec, channels_names_section
from .channels_tune import ChannelsTuneSpec, channels_tune_section
from .checker import Checker, show
from .codes import GAIN_KEYS, Compensation, Law, Switching, allowed_compensations
from .expressions import CONSTANTS, FUNCTIONS, derivatives, parse_expression
from .rules import RULES, default_c, limits_problem, suggest, suggest_then, surface_problem
from .schema import _controller_params
from .schema import _simulation as single_simulation
from .study_schema import ESTIMATION_KEYS, EstimationSpec, estimation_section
from .value_checks import default_state_limit, reference_findings, reference_scales

__all__ = ["ChannelsScenario", "ChannelsSimulation", "many_inputs", "channels_from_dict",
           "refuse_many_inputs", "BUILT_FOR_MANY_INPUTS", "MAX_OUTPUTS", "CHANNEL_SECTIONS"]

#: Most channels of a scenario (the controller solves an m x m system every sample).
MAX_OUTPUTS = 12
#: Tables a multi-input scenario may have (the others are not built for m > 1).
CHANNEL_SECTIONS = ("plant", "reference", "controller", "simulation", "estimation")
_TOP = ("name", "description", "notes", "tune", "names", *CHANNEL_SECTIONS)
_NOT_BUILT = ("sensor", "actuator", "montecarlo")
_PLANT = ("outputs", "order", "f", "b", "u_max", "u_min", "disturbance", "x0", "params",
          "definitions")
_REFERENCE = ("y_d", "mu")
_CONTROLLER = ("c", "eta", "k", "m", "switching", "boundary_layer", "b_hat", "law",
               "compensation", "params", "discretization", *GAIN_KEYS)
_SIMULATION = ("t_final", "sample_time", "substeps", "state_limit", "allow_unstable_step")
_KEYS = {"plant": _PLANT, "reference": _REFERENCE, "controller": _CONTROLLER,
         "simulation": _SIMULATION, "estimation": ESTIMATION_KEYS}
#: total plant order accepted (the states x_1..x_N)
MAX_STATES = 24
#: the laws built per channel
LAWS = (Law.SMC.key, Law.SUPER_TWISTING.key)
#: the compensations built per channel, by law (those of the single-input law)
COMPENSATIONS = {law.key: allowed_compensations(law) for law in Law}


@dataclass(frozen=True)
class ChannelsSimulation:
    """``[simulation]`` of a multi-input scenario (the keys and rules of the single-input
    ``[simulation]``, :mod:`smcde.scenario.schema`)."""

    t_final: float
    sample_time: float
    substeps: int | str
    state_limit: float | None
    allow_unstable_step: bool = False

    @property
    def n_samples(self) -> int:
        """Number of logged rows, t_k = k Ts for k = 0 .. t_final / Ts."""
        return int(round(self.t_final / self.sample_time)) + 1


@dataclass(frozen=True)
class ChannelsScenario:
    """A validated multi-input scenario (see the module docstring).

    Tuples of m entries are per channel (output i, input i); ``b`` and ``b_hat`` are
    m x m tuples of expression texts (``b_hat`` the controller's, already defaulted to
    ``b``); ``c`` and ``m`` hold n_i numbers per channel. ``parsed`` holds the SymPy
    expressions over ``t``, the states x1..xN and the parameter symbols, with the
    definitions substituted: ``f``, ``disturbance``, ``b``, ``b_hat`` and
    ``derivatives`` (per channel, y_d_i^(0..n_i)); ``f_defined``, ``b_defined``,
    ``b_hat_defined`` the same over the definitions' names, and ``definitions`` the
    (name, expression) pairs in order, each over the names above it (what the compiled
    programs run: every definition once per evaluation).

    Examples
    --------
    >>> sc = channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0.2"], ["0", "1"]],
    ...               "u_max": [1.0, 1.0]},
    ...     "reference": {"y_d": ["sin(t)", "0"]}, "controller": {"eta": [0.5, 0.5]}})
    >>> sc.outputs, sc.states, sc.b_hat[0]
    (2, 2, ('1', '0.2'))
    """

    name: str
    description: str
    outputs: int
    order: tuple[int, ...]
    f: tuple[str, ...]
    b: tuple[tuple[str, ...], ...]
    u_max: tuple[float, ...]
    u_min: tuple[float, ...]
    disturbance: tuple[str, ...]
    x0: tuple[float, ...]
    y_d: tuple[str, ...]
    mu: tuple[float, ...]
    c: tuple[tuple[float, ...], ...]
    m: tuple[tuple[float, ...], ...]
    eta: tuple[float, ...]
    k: tuple[float, ...]
    boundary_layer: tuple[float, ...]
    b_hat: tuple[tuple[str, ...], ...]
    switching: str
    compensation: str
    simulation: ChannelsSimulation
    estimation: EstimationSpec | None = None
    params: dict[str, float] = field(default_factory=dict)
    controller_params: dict[str, float] = field(default_factory=dict)
    definitions: dict[str, str] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)
    law: str = Law.SMC.key
    k1: tuple[float, ...] = ()
    k2: tuple[float, ...] = ()
    antiwindup_gain: tuple[float, ...] = ()
    deadzone: tuple[float, ...] = ()
    aux_gain: tuple[float, ...] = ()
    aux_threshold: tuple[float, ...] = ()
    tune: ChannelsTuneSpec = field(default_factory=ChannelsTuneSpec)
    names: ChannelsNamesSpec = field(default_factory=ChannelsNamesSpec)
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    parsed: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def states(self) -> int:
        """N = sum n_i, the plant's states x_1..x_N."""
        return sum(self.order)

    @property
    def offsets(self) -> tuple[int, ...]:
        """0-based index of y_i (the first state of channel i) in x."""
        out, at = [], 0
        for n in self.order:
            out.append(at)
            at += n
        return tuple(out)

    @property
    def switching_code(self) -> Switching:
        """``switching``'s code."""
        return Switching.of(self.switching)

    @property
    def compensation_code(self) -> Compensation:
        """``compensation``'s code."""
        return Compensation.of(self.compensation)

    @property
    def law_code(self) -> Law:
        """``law``'s code."""
        return Law.of(self.law)

    def with_values(self, values: dict[str, Any]) -> ChannelsScenario:
        """A copy with dotted keys replaced, e.g. ``{"plant.u_max": [20.0, 8.0]}`` or
        ``{"plant.params.m2": 1.3}``, validated again (tuples and arrays are accepted
        where TOML has lists).

        Examples
        --------
        >>> sc = channels_from_dict({
        ...     "plant": {"outputs": 2, "order": [1, 1], "b": [["1", "0"], ["0", "1"]],
        ...               "u_max": [1.0, 1.0]},
        ...     "reference": {"y_d": ["0", "0"]}, "controller": {"eta": [0.5, 0.5]}})
        >>> sc.with_values({"plant.u_max": (2.0, 3.0)}).u_min
        (-2.0, -3.0)
        """
        if not isinstance(values, dict):
            raise ScenarioError(Finding("values", f"= {show(values)} is invalid: expected a "
                                        "mapping of dotted keys to values"))
        data = copy.deepcopy(self.raw)
        for dotted, value in values.items():
            section, _, key = dotted.partition(".") if isinstance(dotted, str) else ("", "", "")
            if not key or section not in (*CHANNEL_SECTIONS, "notes", "tune"):
                raise ScenarioError(Finding(str(dotted), "expected a dotted key like "
                                            "'plant.u_max'"))
            table = data.setdefault(section, {})
            *parents, leaf = key.split(".")
            for parent in parents:
                table = table.setdefault(parent, {})
                if not isinstance(table, dict):
                    raise ScenarioError(Finding(dotted, f"{parent!r} is not a table"))
            table[leaf] = np.asarray(value).tolist() if isinstance(
                value, (tuple, np.ndarray, np.generic)) else copy.deepcopy(value)
        return channels_from_dict(data, source=self.source)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as written (a multi-input scenario resolves no value: b_hat, the
        gains and the f-hat parameters are those of the file)."""
        return copy.deepcopy(self.raw)

    def to_toml(self) -> str:
        """The scenario as TOML text, loadable by :func:`smcde.load_scenario`."""
        head = f"# scenario {self.name!r} ({self.outputs} inputs)"
        head += f" (from {self.source})\n" if self.source else "\n"
        return head + tomli_w.dumps(self.to_dict())


def many_inputs(data: Any) -> bool:
    """Whether a raw scenario mapping is in the multi-input form (module docstring)."""
    plant = data.get("plant") if isinstance(data, dict) else None
    if not isinstance(plant, dict):
        return False
    if "outputs" not in plant:  # a matrix b without outputs: told to write it
        return isinstance(plant.get("b"), list)
    return plant["outputs"] != 1 or isinstance(plant.get("b"), list)


#: The Python functions built for multi-input scenarios (named by :func:`refuse_many_inputs`;
#: the commands are listed in :mod:`smcde.cli.main`).
BUILT_FOR_MANY_INPUTS = (
    "smcde.simulate", "smcde.simulate_batch", "smcde.montecarlo", "smcde.tune",
    "smcde.compare_compensation", "smcde.estimate", "smcde.feasibility",
    "smcde.DiscreteController", "smcde.export_c", "smcde.write_fmu", "smcde.to_control")


def refuse_many_inputs(value: Any, what: str) -> None:
    """Raise a one-line :class:`ScenarioError` when ``value`` is a multi-input scenario
    (or its resolved problem): ``what`` (e.g. ``"smcde.compare_optimizers"``) takes
    single-input scenarios only."""
    scenario = getattr(value, "scenario", value)
    if isinstance(scenario, ChannelsScenario):
        raise ScenarioError(Finding("plant.outputs", (
            f"= {scenario.outputs}: {what} does not take multi-input scenarios yet (built "
            f"for m > 1: {', '.join(BUILT_FOR_MANY_INPUTS)} and their commands; see "
            "docs/many-inputs.md)")))


def channels_from_dict(data: dict[str, Any], *, source: str = "") -> ChannelsScenario:
    """Validate a multi-input scenario mapping (as read from TOML).

    Raises
    ------
    ScenarioError
        Listing every problem found, each naming the key, the value and what was expected.
    """
    problems: list[Finding] = []
    values = _validate(data, problems)
    if problems:
        raise ScenarioError(problems, source=source or None)
    return ChannelsScenario(**values, source=source, raw=copy.deepcopy(data))


def _validate(data: dict[str, Any], problems: list[Finding]) -> dict[str, Any]:
    chk = Checker(problems)
    for key in data:
        if key in _NOT_BUILT:
            problems.append(Finding(key, f"[{key}] is not built for multi-input scenarios yet "
                                    "(plant.outputs > 1 or a matrix plant.b); see "
                                    "docs/many-inputs.md"))
        elif key not in _TOP:
            problems.append(Finding(key, "unknown top-level key" + suggest(key, _TOP)))
    raw = {}
    for name in CHANNEL_SECTIONS:
        table = data.get(name, {})
        if not isinstance(table, dict):
            problems.append(Finding(name, f"= {show(table)} is invalid: expected a table "
                                    f"[{name}]"))
            table = {}
        for key in table:
            if key not in _KEYS[name]:
                hint = " (not built for many inputs yet)" if key == "disturbance_bound" or \
                    key.startswith("observer") else ""
                problems.append(Finding(f"{name}.{key}", "unknown key" + hint + suggest_then(
                    key, _KEYS[name], f"known keys: {', '.join(_KEYS[name])}")))
        raw[name] = table
    plant, ref, ctl = raw["plant"], raw["reference"], raw["controller"]
    for dotted in ("plant.order", "plant.b", "plant.u_max", "reference.y_d", "controller.eta"):
        section, key = dotted.split(".")
        if key not in raw[section]:
            problems.append(Finding(dotted, "is required (one value per channel)"))
    if "outputs" not in plant:
        problems.append(Finding("plant.outputs", "is required with a matrix plant.b (the "
                                "multi-input form): m, the number of outputs and inputs"))
        m = None
    else:
        m = chk.integer("plant.outputs", plant["outputs"], 1, MAX_OUTPUTS)
    out: dict[str, Any] = {"name": _text(chk, "name", data.get("name", "unnamed")),
                           "description": _text(chk, "description", data.get("description", "")),
                           "notes": _notes(chk, data.get("notes", {}))}
    if m is None:
        return out
    out["outputs"] = m
    order = _orders(chk, plant.get("order"), m)
    out["order"] = order
    out["f"] = _texts(chk, "plant.f", plant.get("f", ["0"] * m), m)
    out["disturbance"] = _texts(chk, "plant.disturbance", plant.get("disturbance", ["0"] * m), m)
    out["y_d"] = _texts(chk, "reference.y_d", ref.get("y_d"), m) if "y_d" in ref else None
    out["u_max"] = _numbers(chk, "plant.u_max", plant.get("u_max"), m, "plant.u_max") \
        if "u_max" in plant else None
    out["u_min"] = _limits(chk, plant, out["u_max"], m)
    out["mu"] = _numbers(chk, "reference.mu", ref.get("mu", [0.01] * m), m, None,
                         lambda v: v > 0, "a positive number")
    out["eta"] = _numbers(chk, "controller.eta", ctl.get("eta"), m, "controller.eta") \
        if "eta" in ctl else None
    out["k"] = _numbers(chk, "controller.k", ctl.get("k", [0.0] * m), m, "controller.k")
    out["boundary_layer"] = _numbers(chk, "controller.boundary_layer",
                                     ctl.get("boundary_layer", [0.05] * m), m,
                                     "controller.boundary_layer")
    out["switching"] = _choice(chk, "controller.switching", ctl.get("switching", "sign"),
                               Switching.keys())
    law = out["law"] = _choice(chk, "controller.law", ctl.get("law", Law.SMC.key), LAWS)
    twisting = law == Law.SUPER_TWISTING.key
    allowed = COMPENSATIONS[Law.SUPER_TWISTING.key if twisting else Law.SMC.key]
    comp = out["compensation"] = _choice(
        chk, "controller.compensation", ctl.get(
            "compensation", Compensation.CLAMPING.key if twisting else Compensation.PAPER.key),
        allowed, f' (for law = "{law}")' if law else "")
    out.update(_law_gains(chk, ctl, m, law, comp))
    if ctl.get("discretization", "explicit") != "explicit":
        chk.bad("controller.discretization", ctl["discretization"], '"explicit" (the '
                "implicit law is not built for many inputs yet)")
    out["simulation"] = _simulation(chk, raw["simulation"])
    if "tune" in data:
        out["tune"] = channels_tune_section(chk, data["tune"], order)
        bounds = out["tune"].bounds if out["tune"] is not None else {}
        unused = [g for g in ("eta", "boundary_layer") if g in bounds]
        if law == Law.SUPER_TWISTING.key and unused:  # a tuned gain the law never reads
            chk.bad(f"tune.bounds.{unused[0]}", data["tune"]["bounds"][unused[0]],
                    'bounds of gains the law uses (super-twisting reads k and c of the '
                    f'tunable gains, not {" or ".join(unused)})')
    if "names" in data:
        out["names"] = channels_names_section(chk, data["names"], order, m)
    params = _params(chk, plant.get("params", {}))
    out["params"] = params
    out["controller_params"] = _controller_params(chk, ctl.get("params", {}), params)
    out["estimation"] = _estimation(chk, raw["estimation"], params)
    if order is None:
        return out
    out["c"] = _surfaces(chk, ctl.get("c"), order) if "c" in ctl else \
        tuple(default_c(n) for n in order)
    out["m"] = _poles(chk, ctl.get("m"), order) if "m" in ctl else \
        tuple(tuple(5.0 for _ in range(n)) for n in order)
    if out.get("compensation") == Compensation.CHEN_GE_REN.key:  # the single-input defaults
        if "aux_gain" not in ctl and out["m"] is not None:
            out["aux_gain"] = tuple(float(poles[0]) for poles in out["m"])
        if "aux_threshold" not in ctl and out["c"] is not None and out["mu"] is not None:
            out["aux_threshold"] = tuple(float(c[0]) * mu for c, mu in zip(out["c"], out["mu"]))
    states = sum(order)
    if states > MAX_STATES:
        chk.bad("plant.order", plant["order"], f"orders summing to at most {MAX_STATES} "
                f"states (sum = {states})")
        return out
    out["x0"] = chk.vector("plant.x0", plant["x0"], states, message=(
        f"a list of {states} finite numbers (x_1..x_N, channel by channel: sum of "
        f"plant.order = {states})")) if "x0" in plant else tuple(0.0 for _ in range(states))
    definitions = _definitions(chk, plant.get("definitions", {}), params, states)
    out["definitions"] = {name: text for name, (text, _, _) in definitions.items()}
    parsed: dict[str, Any] = {}
    out["b"] = _matrix_texts(chk, "plant.b", plant.get("b"), m)
    given = "b_hat" in ctl
    if ctl.get("b_hat") == "estimate":  # one line, not the matrix rule below
        chk.bad("controller.b_hat", "estimate", f"a {m} x {m} list of lists of expressions "
                "(b_hat = \"estimate\" is not built for many inputs: estimate with "
                "smcde.estimate, then smcde.estimation.channels.with_estimates gives the "
                "controller the estimates)")
        given = False
    out["b_hat"] = _matrix_texts(chk, "controller.b_hat", ctl["b_hat"], m) if given \
        else out["b"]
    substitute = {sp.Symbol(name, real=True): expr for name, (_, expr, _) in
                  definitions.items()}
    names = (*params, *definitions)
    # each expression twice: over the definitions' names (the programs that run: every
    # definition computed once per evaluation) and with them substituted (the analysis)
    parsed["definitions"] = tuple((name, raw) for name, (_, _, raw) in definitions.items())
    f = _parse_all(chk, "plant.f", out["f"], states, names, True)
    parsed["f_defined"], parsed["f"] = f, _substituted(f, substitute)
    parsed["disturbance"] = _parse_all(chk, "plant.disturbance", out["disturbance"], states,
                                       tuple(params), False)
    if out["b"] is not None:
        b = _parse_matrix(chk, "plant.b", out["b"], states, names, substitute)
        parsed["b_defined"], parsed["b"] = b, _substituted(b, substitute)
    if out["b_hat"] is not None:
        b_hat = parsed.get("b_defined") if not given else \
            _parse_matrix(chk, "controller.b_hat", out["b_hat"], states, names, substitute)
        parsed["b_hat_defined"], parsed["b_hat"] = b_hat, _substituted(b_hat, substitute)
    if out["y_d"] is not None:
        derived = []
        for i, (text, n) in enumerate(zip(out["y_d"], order)):
            key = f"reference.y_d[{i}]"
            try:
                expr = parse_expression(text, key=key, order=0, allow_state=False).expr
                derived.append(derivatives(expr, n, key=key, text=text))
            except ExpressionError as exc:
                problems.extend(exc.problems)
        parsed["derivatives"] = tuple(derived)
        if len(derived) == m:
            out["simulation"] = _state_limit(problems, out["simulation"], tuple(derived),
                                             order, out["mu"])
    out["parsed"] = parsed
    return out


def _estimation(chk: Checker, raw: dict[str, Any], params: dict[str, float]
                ) -> EstimationSpec | None:
    """``[estimation]`` with the single-input rules; its ``parameters`` must be names of
    ``[plant.params]`` (b is the matrix of ``plant.b``: its entries are estimated as named
    parameters)."""
    bounds = raw.get("parameters")
    if isinstance(bounds, dict):
        for name in [k for k in bounds if k not in params]:
            known = ", ".join(params) or "none declared"
            hint = (" (plant.b is a matrix for many inputs: write the entries to estimate as "
                    "parameters, e.g. b = [[\"g1\", \"0\"], [\"0\", \"g2\"]], and give their "
                    "bounds)") if name == "b" else suggest(str(name), tuple(params))
            chk.problems.append(Finding(f"estimation.parameters.{name}", (
                f"is not a parameter of [plant.params] (estimable: {known}){hint}")))
        raw = {**raw, "parameters": {k: v for k, v in bounds.items() if k in params}}
    count = len(chk.problems)
    values = estimation_section(chk, raw, params, {})
    return None if len(chk.problems) > count else EstimationSpec(**values)


def _text(chk: Checker, key: str, value: Any) -> str:
    if not isinstance(value, str):
        chk.bad(key, value, "a string")
        return ""
    return value


def _notes(chk: Checker, raw: Any) -> dict[str, str]:
    if not isinstance(raw, dict) or not all(isinstance(v, str) for v in raw.values()):
        chk.bad("notes", raw, 'a table of "section.key" = "reason" strings')
        return {}
    return dict(raw)


def _law_gains(chk: Checker, ctl: dict[str, Any], m: int, law: str | None,
               comp: str | None) -> dict[str, tuple[float, ...]]:
    """The gains of the law and compensation, one per channel (``k1``, ``k2``,
    ``antiwindup_gain``, ``deadzone`` per input, ``aux_gain``, ``aux_threshold``); the
    keys the law and compensation do not use are kept out of the values (as the
    single-input scenario ignores them). ``aux_gain`` and ``aux_threshold`` default per
    channel to m_i1 and c_i1 mu_i (filled by :func:`_validate` once c, m and mu are read);
    k1, k2, the back-calculation gain and the dead zone have no default for m > 1: their
    single-input defaults divide by |b_hat| or use max |d'|, and B_hat(x) has no single
    value per channel (docs/many-inputs.md, "Where the extension is a choice")."""
    out: dict[str, tuple[float, ...]] = {}
    if law is None or comp is None:
        return out
    needed = []  # (name, why it is needed)
    if law == Law.SUPER_TWISTING.key:
        needed += [("k1", "super-twisting"), ("k2", "super-twisting")]
        if comp == Compensation.BACK_CALCULATION.key:
            needed.append(("antiwindup_gain", 'compensation = "back-calculation"'))
    if comp == Compensation.DEADZONE.key:
        needed.append(("deadzone", 'compensation = "deadzone" (the dead zone of input j, '
                       "in its units)"))
    for name, why in needed:
        if name not in ctl:
            chk.problems.append(Finding(f"controller.{name}", (
                f"is required for {why} with many inputs: a list of {m} numbers, one per "
                "channel (no default for m > 1: docs/many-inputs.md)")))
            continue
        values = _numbers(chk, f"controller.{name}", ctl[name], m, f"controller.{name}")
        if values is not None and name == "antiwindup_gain" and min(values) <= 0:
            chk.bad("controller.antiwindup_gain", list(values), 'positive numbers for '
                    'compensation = "back-calculation"')
        elif values is not None:
            out[name] = values
    if law == Law.SUPER_TWISTING.key and comp != Compensation.BACK_CALCULATION.key:
        out["antiwindup_gain"] = tuple(0.0 for _ in range(m))
    if comp == Compensation.CHEN_GE_REN.key:
        for name in ("aux_gain", "aux_threshold"):
            if name in ctl:
                values = _numbers(chk, f"controller.{name}", ctl[name], m, f"controller.{name}")
                if values is not None:
                    out[name] = values
    return out


def _choice(chk: Checker, key: str, value: Any, choices: tuple[str, ...], why: str = ""
            ) -> str | None:
    if value in choices:
        return value
    chk.bad(key, value, " | ".join(f'"{c}"' for c in choices) + why)
    return None


def _per_channel(chk: Checker, key: str, value: Any, m: int, what: str) -> list | None:
    """``value`` if it is a list of m entries, else None (problem recorded)."""
    if not isinstance(value, list) or len(value) != m:
        count = (f"{len(value)} value" + ("" if len(value) == 1 else "s")) \
            if isinstance(value, list) else "not a list"
        chk.bad(key, value, f"a list of {m} {what}, one per channel (plant.outputs = {m}; "
                f"got {count})")
        return None
    return value


def _orders(chk: Checker, value: Any, m: int) -> tuple[int, ...] | None:
    items = _per_channel(chk, "plant.order", value, m, "integers from 1 to 12")
    if items is None:
        return None
    if not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 12 for n in items):
        chk.bad("plant.order", value, f"a list of {m} integers from 1 to 12 (n_i, the relative "
                "degree of output i)")
        return None
    return tuple(items)


def _texts(chk: Checker, key: str, value: Any, m: int) -> tuple[str, ...] | None:
    items = _per_channel(chk, key, value, m, "expressions (strings)")
    if items is None:
        return None
    if not all(isinstance(v, (str, int, float)) and not isinstance(v, bool) for v in items):
        chk.bad(key, value, f"a list of {m} expressions (strings or numbers)")
        return None
    return tuple(v if isinstance(v, str) else repr(float(v)) for v in items)


def _numbers(chk: Checker, key: str, value: Any, m: int, rule: str | None,
             ok=lambda v: True, expected: str = "a finite number") -> tuple[float, ...] | None:
    """m numbers, each checked by the rule of ``rule`` (:data:`~smcde.scenario.rules.RULES`)
    or by ``ok``; an entry that fails is named by its index."""
    if rule is not None:
        test, expected, _ = RULES[rule]
        ok = lambda v: bool(test(np.float64(v)))  # noqa: E731
    items = _per_channel(chk, key, value, m, f"numbers (each {expected})")
    if items is None:
        return None
    values = []
    for i, v in enumerate(items):
        number = chk.number(f"{key}[{i}]", v, ok, expected)
        if number is None:
            return None
        values.append(number)
    return tuple(values)


def _limits(chk: Checker, plant: dict[str, Any], u_max: tuple[float, ...] | None, m: int
            ) -> tuple[float, ...] | None:
    if "u_min" in plant:
        u_min = _numbers(chk, "plant.u_min", plant["u_min"], m, "plant.u_min")
    elif u_max is not None:
        if any(v <= 0 for v in u_max):
            chk.bad("plant.u_max", list(u_max), "positive numbers without plant.u_min (the "
                    "actuators are then symmetric, [-u_max_j, u_max_j]); give plant.u_min")
            return None
        return tuple(-v for v in u_max)
    else:
        return None
    if u_min is not None and u_max is not None:
        for j, (lo, hi) in enumerate(zip(u_min, u_max)):
            wrong = limits_problem(lo, hi)
            if wrong:
                chk.problems.append(Finding(f"plant.u_min[{j}]", wrong[len("plant.u_min "):]))
    return u_min


def _surfaces(chk: Checker, value: Any, order: tuple[int, ...]) -> tuple | None:
    items = _per_channel(chk, "controller.c", value, len(order), "lists (c_1..c_{n_i} of "
                         "channel i)")
    if items is None:
        return None
    out = []
    for i, (row, n) in enumerate(zip(items, order)):
        key = f"controller.c[{i}]"
        c = chk.vector(key, row, n, lambda v: v > 0, "positive numbers", message=(
            f"a list of {n} positive numbers (c_1..c_n of channel {i + 1}, plant.order[{i}] "
            f"= {n})"))
        if c is None:
            return None
        wrong = surface_problem(c)
        if wrong:
            chk.problems.append(Finding(key, wrong))
            return None
        out.append(c)
    return tuple(out)


def _poles(chk: Checker, value: Any, order: tuple[int, ...]) -> tuple | None:
    items = _per_channel(chk, "controller.m", value, len(order), "lists (m_1..m_{n_i} of "
                         "channel i)")
    if items is None:
        return None
    out = []
    for i, (row, n) in enumerate(zip(items, order)):
        poles = chk.vector(f"controller.m[{i}]", row, n, lambda v: v > 0, "positive numbers",
                           message=f"a list of {n} positive numbers (the poles of channel "
                           f"{i + 1}'s Eq. 11, plant.order[{i}] = {n})")
        if poles is None:
            return None
        out.append(poles)
    return tuple(out)


def _simulation(chk: Checker, raw: dict[str, Any]) -> ChannelsSimulation | None:
    values = single_simulation(chk, raw)  # the rules of [simulation], written once
    if any(values[key] is None for key in ("t_final", "sample_time", "substeps")) or \
            ("state_limit" in raw and values["state_limit"] is None):
        return None
    return ChannelsSimulation(**values)  # state_limit None: defaulted from the references


def _state_limit(problems: list[Finding], simulation: ChannelsSimulation | None,
                 derived: tuple, order: tuple[int, ...], mu: tuple[float, ...] | None
                 ) -> ChannelsSimulation | None:
    """The references checked on the run's grid, and ``simulation.state_limit`` when it
    is absent: the single-input default (:func:`~smcde.scenario.value_checks.
    default_state_limit`) of each channel, the largest of them (one limit for every state)."""
    if simulation is None:
        return None
    grid = (simulation.t_final, simulation.sample_time)
    limits = []
    for i, (derivs, n) in enumerate(zip(derived, order)):
        found = reference_findings(tuple(derivs), *grid)
        problems.extend(Finding(f"reference.y_d[{i}]" if f.key == "reference.y_d" else f.key,
                                f.message) for f in found)
        limits.append(default_state_limit(reference_scales(tuple(derivs), *grid), n,
                                          mu[i] if mu else None))
    if simulation.state_limit is not None:
        return simulation
    return dataclasses.replace(simulation, state_limit=max(limits, default=default_state_limit(
        None, None, None)))


_RESERVED = set(FUNCTIONS) | set(CONSTANTS) | {"t", "b"}


def _valid_name(name: Any) -> bool:
    return isinstance(name, str) and name.isidentifier() and name.isascii() and \
        not name.startswith("_") and name not in _RESERVED and \
        not (name[0] == "x" and name.lstrip("x_").isdigit())


def _params(chk: Checker, raw: Any) -> dict[str, float]:
    if not isinstance(raw, dict):
        chk.bad("plant.params", raw, "a table of name = number")
        return {}
    out = {}
    for name, value in raw.items():
        if not _valid_name(name):
            chk.bad(f"plant.params.{name}", name, "a parameter name: an ASCII identifier "
                    "that is not t, b, x<i>, a constant or a function name")
            continue
        v = chk.number(f"plant.params.{name}", value)
        if v is not None:
            out[name] = v
    return out


def _definitions(chk: Checker, raw: Any, params: dict[str, float], states: int
                 ) -> dict[str, tuple[str, sp.Expr, sp.Expr]]:
    """``[plant.definitions]``, in order: (text, the expression with the definitions above
    it substituted, the expression over their names)."""
    if not isinstance(raw, dict):
        chk.bad("plant.definitions", raw, 'a table of name = "expression"')
        return {}
    out: dict[str, tuple[str, sp.Expr, sp.Expr]] = {}
    for name, text in raw.items():
        key = f"plant.definitions.{name}"
        if not _valid_name(name) or name in params:
            chk.bad(key, name, "a new name: an ASCII identifier that is not t, b, x<i>, a "
                    "constant, a function or a parameter of [plant.params]")
            continue
        if not isinstance(text, str):
            chk.bad(key, text, "an expression (a string)")
            continue
        try:
            expr = parse_expression(text, key=key, order=states,
                                    parameters=(*params, *out)).expr
        except ExpressionError as exc:
            chk.problems.extend(exc.problems)
            continue
        out[name] = (text, expr.xreplace({sp.Symbol(k, real=True): e for k, (_, e, _)
                                          in out.items()}), expr)
    return out


def _substituted(exprs: tuple | None, substitute: dict) -> tuple | None:
    """``exprs`` (a tuple, or a tuple of rows) with the definitions substituted."""
    if exprs is None:
        return None
    return tuple(_substituted(e, substitute) if isinstance(e, tuple) else e.xreplace(substitute)
                 for e in exprs)


def _matrix_texts(chk: Checker, key: str, value: Any, m: int
                  ) -> tuple[tuple[str, ...], ...] | None:
    square = isinstance(value, list) and len(value) == m and all(
        isinstance(row, list) and len(row) == m for row in value)
    if not square:
        lengths = [len(r) if isinstance(r, list) else "-" for r in value] \
            if isinstance(value, list) else []
        shape = f"{len(value)} rows of lengths {lengths}" if isinstance(value, list) \
            else "not a list"
        chk.bad(key, value, f"a {m} x {m} list of lists of expressions (row i: b_i1..b_im, "
                f"plant.outputs = {m}; got {shape})")
        return None
    if not all(isinstance(v, (str, int, float)) and not isinstance(v, bool)
               for row in value for v in row):
        chk.bad(key, value, f"a {m} x {m} list of lists of expressions (strings or numbers)")
        return None
    return tuple(tuple(v if isinstance(v, str) else repr(float(v)) for v in row)
                 for row in value)


def _parse_all(chk: Checker, key: str, texts: tuple[str, ...] | None, states: int,
               names: tuple[str, ...], state: bool) -> tuple | None:
    if texts is None:
        return None
    out = []
    for i, text in enumerate(texts):
        try:
            expr = parse_expression(text, key=f"{key}[{i}]", order=states, parameters=names,
                                    allow_state=state).expr
        except ExpressionError as exc:
            chk.problems.extend(exc.problems)
            return None
        out.append(expr)
    return tuple(out)


def _parse_matrix(chk: Checker, key: str, texts, states: int, names: tuple[str, ...],
                  substitute: dict) -> tuple | None:
    rows = []
    for i, row in enumerate(texts):
        parsed = _parse_all(chk, f"{key}[{i}]", row, states, names, True)
        if parsed is None:
            return None
        if any(e.xreplace(substitute).has(sp.Symbol("t", real=True)) for e in parsed):
            chk.bad(f"{key}[{i}]", list(row), "expressions of the states and [plant.params] "
                    "(not of t)")
            return None
        rows.append(parsed)
    return tuple(rows)
