"""The scenario TOML schema: key names, types, defaults, ranges.

The key names are a promised interface (see the README's scenario reference).
:func:`validate` checks a raw mapping and collects every problem instead of
stopping at the first, so a user fixes a file in one pass.
"""

from __future__ import annotations

import re
import warnings
from functools import lru_cache
from typing import Any

from ..errors import ExpressionError, Finding, ScaleWarning
from .checker import Checker, show
from .codes import ReferenceSource
from .controller_schema import CONTROLLER_KEYS, SWITCHING, controller_section, observer_rules
from .expressions import CONSTANTS, FUNCTIONS, derivatives, parse_expression
from .input_gain import gain_names, gain_problem, gain_value, parse_gain
from .montecarlo_schema import MONTECARLO_KEYS, montecarlo_section
from .names import names_section
from .rules import MAX_STEPS, limits_problem, suggest, suggest_then
from .sensor_schema import ACTUATOR_KEYS, SENSOR_KEYS, actuator_section, sensor_section
from .study_schema import ESTIMATION_KEYS, TUNE_KEYS, estimation_section, tune_section
from .value_checks import (
    check_reference,
    check_sensor_scales,
    check_substitutions,
    command_scales,
    default_state_limit,
    reference_scales,
    scale_findings,
)

__all__ = ["SECTIONS", "PLANT_KEYS", "SWITCHING", "KEYS", "COMMAND_KEYS", "REFERENCE_SOURCES",
           "validate"]

SECTIONS = ("plant", "reference", "controller", "simulation", "estimation", "tune", "sensor",
            "actuator", "montecarlo")
TOP_KEYS = ("name", "description", "notes", "names", *SECTIONS)
MAX_ORDER = 12
_ASCII_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

PLANT_KEYS = ("order", "f", "b", "u_max", "u_min", "disturbance", "disturbance_bound", "x0",
              "params")
REFERENCE_KEYS = ("y_d", "mu", "source", "command", "filter_bandwidth", "rate_limit",
                  "accel_limit", "command_min", "command_max")
#: ``[reference]`` keys of the run-time reference (``source = "command"`` only)
COMMAND_KEYS = REFERENCE_KEYS[3:]
#: ``reference.source`` values (:class:`~smcde.scenario.codes.ReferenceSource`)
REFERENCE_SOURCES = ReferenceSource.keys()
SIMULATION_KEYS = ("t_final", "sample_time", "substeps", "state_limit", "allow_unstable_step")
KEYS = {"plant": PLANT_KEYS, "reference": REFERENCE_KEYS, "controller": CONTROLLER_KEYS,
        "simulation": SIMULATION_KEYS, "estimation": ESTIMATION_KEYS, "tune": TUNE_KEYS,
        "sensor": SENSOR_KEYS, "actuator": ACTUATOR_KEYS, "montecarlo": MONTECARLO_KEYS}
_REQUIRED = {"plant.order", "plant.b", "plant.u_max", "reference.y_d"}


def _section(data: Any, name: str, problems: list[Finding]) -> dict[str, Any]:
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        problems.append(Finding(name, f"= {show(raw)} is invalid: expected a table [{name}]"))
        return {}
    for key in raw:
        if name == "plant" and key == "outputs":  # 1: this single-input form (else channels.py)
            if type(raw[key]) is not int or raw[key] != 1:
                problems.append(Finding("plant.outputs", f"= {show(raw[key])} is invalid: "
                                        "expected an integer from 1 to 12 (above 1, plant.b "
                                        "is an m x m list of lists)"))
            continue
        if key not in KEYS[name]:
            problems.append(Finding(f"{name}.{key}", "unknown key" + suggest_then(
                key, KEYS[name], f"known keys: {', '.join(KEYS[name])}")))
    return raw


def validate(data: Any, problems: list[Finding]) -> dict[str, Any]:
    """Check a raw scenario mapping; append every problem found to ``problems``.

    Returns the resolved values per section (meaningful only if no problem was added).
    """
    if not isinstance(data, dict):
        problems.append(Finding("", "a scenario must be a TOML table"))
        return {}
    for key in data:
        if key not in TOP_KEYS:
            problems.append(Finding(key, "unknown top-level key" + suggest(key, TOP_KEYS)))
    raw = {name: _section(data, name, problems) for name in SECTIONS}
    for dotted in sorted(_REQUIRED):
        section, key = dotted.split(".")
        if dotted == "reference.y_d" and raw["reference"].get("source") == "command":
            continue  # the reference is the filter's output of reference.command
        if key not in raw[section]:
            problems.append(Finding(dotted, "is required"))
    chk = Checker(problems)
    out: dict[str, Any] = {
        "name": _text(chk, "name", data.get("name", "unnamed")),
        "description": _text(chk, "description", data.get("description", "")),
        "notes": _notes(chk, data.get("notes", {})),
    }
    plant = _plant(chk, raw["plant"])
    # an invalid order is reported once: lengths are then not checked against a guess
    order = plant.get("order")
    out["names"] = names_section(chk, data.get("names", {}), order)
    out["plant"] = plant
    out["reference"] = _reference(chk, raw["reference"])
    out["controller"] = controller_section(chk, raw["controller"], order, plant.get("b"))
    out["controller"]["params"] = _controller_params(chk, raw["controller"].get("params", {}),
                                                     plant.get("params", {}))
    out["simulation"] = _simulation(chk, raw["simulation"])
    excitation: dict[str, Any] = {}
    out["estimation"] = estimation_section(chk, raw["estimation"], plant.get("params", {}),
                                           excitation)
    out["tune"] = tune_section(chk, raw["tune"], order)
    out["montecarlo"] = montecarlo_section(chk, raw["montecarlo"], plant.get("params", {}),
                                           excitation)
    out["sensor"] = sensor_section(chk, raw["sensor"], "sensor" in data, order)
    out["actuator"] = actuator_section(chk, raw["actuator"], "actuator" in data)
    observer_rules(chk, out["controller"], out["sensor"], order)
    _gain_defaults(chk, plant, raw["controller"], out["controller"],
                   out["estimation"]["parameters"])
    out["parsed"] = _expressions(chk, plant, out["reference"]) if plant.get("order") else {}
    if plant.get("b_parsed") is not None:
        out["parsed"]["plant.b"] = plant.pop("b_parsed")
    plant.pop("b_parsed", None)
    check_substitutions(problems, out["parsed"], plant["params"], out["controller"]["params"])
    if "reference.derivatives" in out["parsed"]:
        grid = (out["parsed"]["reference.derivatives"], out["simulation"]["t_final"],
                out["simulation"]["sample_time"])
        check_reference(problems, *grid)
        if out["simulation"]["state_limit"] is None:
            out["simulation"]["state_limit"] = default_state_limit(
                reference_scales(*grid), order, out["reference"].get("mu"))
        if out["sensor"]["present"]:  # an exact sensor has no errors to weigh
            check_sensor_scales(problems, out["sensor"], out["controller"],
                                reference_scales(*grid), plant.get("x0"),
                                out["reference"].get("mu"))
        if not problems:  # off the scale by orders of magnitude: warned, not refused
            for finding in scale_findings(out["sensor"], reference_scales(*grid),
                                          plant.get("x0"), out["reference"].get("mu"),
                                          plant.get("b"), plant.get("u_min"),
                                          plant.get("u_max")):
                warnings.warn(ScaleWarning(f"{finding.key} {finding.message}"), stacklevel=2)
    if out["simulation"].get("state_limit", 0.0) is None:
        # a command's scale is max |r| on the run's grid (its derivatives are the filter's)
        command = out["parsed"].get("reference.command")
        scales = None if command is None or problems else reference_scales(
            (command.expr,), out["simulation"]["t_final"], out["simulation"]["sample_time"])
        out["simulation"]["state_limit"] = default_state_limit(
            scales, order, out["reference"].get("mu"))
    if out["parsed"].get("reference.command") is not None:
        _command_scale_checks(problems, out)
    out["parsed"].update(excitation)
    return out


def _command_scale_checks(problems: list[Finding], out: dict[str, Any]) -> None:
    """The sensor's refusals and the scale warnings of an expression reference, for
    ``reference.source = "command"``: the scales from the command's range and the
    filter (:func:`smcde.scenario.value_checks.command_scales`)."""
    ref, plant, sim = out["reference"], out["plant"], out["simulation"]
    found = command_scales(out["parsed"]["reference.command"].expr, sim["t_final"],
                           sim["sample_time"], plant.get("order"), ref["filter_bandwidth"],
                           rate_limit=ref["rate_limit"], accel_limit=ref["accel_limit"],
                           low=ref["command_min"], high=ref["command_max"])
    if found is None:
        return
    if out["sensor"]["present"]:
        check_sensor_scales(problems, out["sensor"], out["controller"], found.scales,
                            plant.get("x0"), ref.get("mu"), sources=found.sources)
    if not problems:
        for finding in scale_findings(out["sensor"], found.scales, plant.get("x0"),
                                      ref.get("mu"), plant.get("b"), plant.get("u_min"),
                                      plant.get("u_max"), sources=found.sources):
            warnings.warn(ScaleWarning(f"{finding.key} {finding.message}"), stacklevel=3)


def _text(chk: Checker, key: str, value: Any) -> str:
    if not isinstance(value, str):
        chk.bad(key, value, "a string")
        return ""
    return value


def _plant(chk: Checker, raw: dict[str, Any]) -> dict[str, Any]:
    p: dict[str, Any] = {}
    p["order"] = chk.integer("plant.order", raw["order"], 1, MAX_ORDER) if "order" in raw else None
    n = p["order"]
    p["f"] = raw.get("f", "0")
    p["disturbance"] = raw.get("disturbance", "0")
    p["params"] = _params(chk, raw.get("params", {}))
    p["b"], p["b_expression"], p["b_parsed"] = _gain(chk, raw, n, p["params"])
    p["u_max"] = chk.ruled("plant.u_max", raw["u_max"]) if "u_max" in raw else None
    if "u_min" in raw:
        p["u_min"] = chk.ruled("plant.u_min", raw["u_min"])
        if p["u_min"] is not None and p["u_max"] is not None:
            wrong = limits_problem(p["u_min"], p["u_max"])
            if wrong:
                chk.problems.append(Finding("plant.u_min", wrong[len("plant.u_min "):]))
    elif p["u_max"] is not None and p["u_max"] <= 0:
        chk.problems.append(Finding("plant.u_max", (
            f"= {show(raw['u_max'])} needs plant.u_min: without it the actuator is symmetric, "
            "[-u_max, u_max], which needs u_max > 0; give both limits, e.g. u_min = -1.0, "
            "u_max = -0.1")))
        p["u_min"] = None
    else:  # a symmetric actuator (rules.follows_u_max keeps it so when u_max changes)
        p["u_min"] = -p["u_max"] if p["u_max"] is not None else None
    p["disturbance_bound"] = (chk.ruled("plant.disturbance_bound", raw["disturbance_bound"])
                              if "disturbance_bound" in raw else None)
    p["x0"] = (chk.vector("plant.x0", raw["x0"], n) if "x0" in raw else
               tuple(0.0 for _ in range(n or 0)))
    return p


def _gain(chk: Checker, raw: dict[str, Any], order: int | None, params: dict[str, float]
          ) -> tuple[float | None, str, Any]:
    """``plant.b``: a number, or an expression of ``[plant.params]`` and its value."""
    if "b" not in raw:
        return None, "", None
    if not isinstance(raw["b"], str):
        return chk.ruled("plant.b", raw["b"]), "", None
    try:
        parsed = _parsed_gain(raw["b"], order or 0, tuple(params))
    except ExpressionError as exc:
        if exc.reason.startswith("depends on"):  # t or a state: refused, saying why
            chk.problems.append(Finding("plant.b", f"= {show(raw['b'])} {exc.reason}"))
        else:
            chk.bad("plant.b", raw["b"], "a finite nonzero number or an expression of "
                    f"[plant.params] ({exc.reason})")
        return None, "", None
    names = gain_names(parsed.expr)
    value = gain_value(parsed.expr, params)
    problem = gain_problem("plant.b", raw["b"], value, {k: params[k] for k in names})
    if problem is not None:
        chk.problems.append(problem)
        return None, "", None
    return value, raw["b"], parsed


@lru_cache(maxsize=256)
def _parsed_gain(text: str, order: int, params: tuple[str, ...]):
    return parse_gain(text, "plant.b", order, params)


def _gain_defaults(chk: Checker, plant: dict[str, Any], raw: dict[str, Any],
                   controller: dict[str, Any], estimated: dict[str, Any]) -> None:
    """b_hat of an expression b: the expression at the controller's parameter values
    (``[controller.params]``, else ``[plant.params]``), as f-hat takes them; and what
    ``b_hat = "estimate"`` needs of ``[estimation.parameters]``."""
    parsed = plant.get("b_parsed")
    inside = set(gain_names(parsed.expr)) if parsed is not None else set()
    if controller.get("b_hat") == "estimate":
        both = sorted(inside & set(estimated))
        if "b" in estimated and both:
            chk.problems.append(Finding("estimation.parameters", f"b and {', '.join(both)} "
                                        f"are both estimated, but plant.b = "
                                        f"{plant['b_expression']!r} depends on {', '.join(both)}"
                                        ": estimate b or the parameters b depends on"))
        elif "b" not in estimated and not inside & set(estimated):
            needed = f"b or a parameter of plant.b ({', '.join(sorted(inside))})" if inside \
                else "b"
            chk.problems.append(Finding("estimation.parameters", "controller.b_hat = "
                                        f"'estimate' needs bounds for {needed} (and any "
                                        "parameter of f to estimate), e.g. b = [1.0, 50.0]"))
        return
    if parsed is None or "b_hat" in raw:
        return
    values = {**plant["params"], **controller.get("params", {})}
    value = gain_value(parsed.expr, values)
    problem = gain_problem("controller.b_hat", plant["b_expression"], value,
                           {k: values[k] for k in sorted(inside)})
    if problem is not None:  # plant.b is finite at [plant.params]: a controller value isn't
        chk.problems.append(Finding(problem.key, "(the default, plant.b at "
                                    "[controller.params]) " + problem.message))
        value = None
    controller["b_hat"] = value


def _params(chk: Checker, raw: Any) -> dict[str, float]:
    if not isinstance(raw, dict):
        chk.bad("plant.params", raw, "a table of name = number")
        return {}
    out = {}
    reserved = set(FUNCTIONS) | set(CONSTANTS) | {"t", "b"}
    for name, value in raw.items():
        key = f"plant.params.{name}"
        # ASCII before any normalisation: Python would read a full-width t as t
        valid = isinstance(name, str) and _ASCII_NAME.fullmatch(name) is not None \
            and not name.startswith("_") \
            and name not in reserved and not (name[0] == "x" and name.lstrip("x_").isdigit())
        if not valid:
            chk.bad(key, name, "a parameter name: an ASCII identifier [A-Za-z][A-Za-z0-9_]* "
                               "that is not t, b, x<i>, a constant or a function name")
            continue
        v = chk.number(key, value)
        if v is not None:
            out[name] = v
    return out


def _controller_params(chk: Checker, raw: Any, params: dict[str, float]) -> dict[str, float]:
    """``[controller.params]``: the controller's values of the plant's parameters (f-hat,
    and b-hat where b is an expression of them); the multi-input scenarios use it too."""
    if not isinstance(raw, dict):
        chk.bad("controller.params", raw, "a table of name = number")
        return {}
    out = {}
    for name, value in raw.items():
        key = f"controller.params.{name}"
        if name not in params:
            chk.problems.append(Finding(key, "not a parameter of the plant" + suggest_then(
                str(name), params, "declare it in [plant.params]")))
            continue
        v = chk.number(key, value)
        if v is not None:
            out[name] = v
    return out


def _reference(chk: Checker, raw: dict[str, Any]) -> dict[str, Any]:
    out = {
        "y_d": raw.get("y_d", "0"),
        "mu": chk.number("reference.mu", raw.get("mu", 0.01), lambda v: v > 0,
                         "a positive number"),
        "source": raw.get("source", "expression"),
        "command": "", **dict.fromkeys(COMMAND_KEYS[1:]),
    }
    if out["source"] not in REFERENCE_SOURCES:
        chk.bad("reference.source", out["source"],
                " or ".join(f'"{key}"' for key in REFERENCE_SOURCES))
        return out
    if out["source"] != "command":
        for key in COMMAND_KEYS:
            if key in raw:
                chk.problems.append(Finding(f"reference.{key}", 'is used only with '
                                            'reference.source = "command" (the run-time '
                                            'reference); the source here is "expression"'))
        return out
    if "y_d" in raw:
        chk.problems.append(Finding("reference.y_d", 'is not used with reference.source = '
                                    '"command": y_d is the reference filter\'s output of '
                                    'reference.command; leave y_d out'))
    for key in ("command", "filter_bandwidth"):
        if key not in raw:
            chk.problems.append(Finding(f"reference.{key}", 'is required with '
                                        'reference.source = "command"'))
    out["command"] = raw.get("command", "0")
    if "filter_bandwidth" in raw:
        out["filter_bandwidth"] = chk.number(
            "reference.filter_bandwidth", raw["filter_bandwidth"], lambda v: v > 0,
            "a positive number of rad/s (every pole of the reference filter at -w)")
    for key in ("rate_limit", "accel_limit"):
        if key in raw:
            out[key] = chk.number(f"reference.{key}", raw[key], lambda v: v > 0,
                                  "a positive number (units of y per second"
                                  + ("" if key == "rate_limit" else " squared") + ")")
    for key in ("command_min", "command_max"):
        if key in raw:
            out[key] = chk.number(f"reference.{key}", raw[key])
    low, high = out["command_min"], out["command_max"]
    if low is not None and high is not None and not low < high:
        chk.bad("reference.command_max", high,
                f"a number above reference.command_min = {low!r}")
    return out


def _simulation(chk: Checker, raw: dict[str, Any]) -> dict[str, Any]:
    s: dict[str, Any] = {}
    s["t_final"] = chk.number("simulation.t_final", raw.get("t_final", 20.0), lambda v: v > 0,
                              "a positive number of seconds")
    s["sample_time"] = chk.number("simulation.sample_time", raw.get("sample_time", 0.001),
                                  lambda v: v > 0, "a positive number of seconds")
    substeps = raw.get("substeps", "auto")
    if substeps == "auto":
        s["substeps"] = "auto"  # chosen from the plant's stiffness (model/stiffness.py)
    elif isinstance(substeps, int) and not isinstance(substeps, bool) and 1 <= substeps <= 1000:
        s["substeps"] = substeps
    else:
        chk.bad("simulation.substeps", substeps, '"auto" or an integer from 1 to 1000')
        s["substeps"] = None
    s["allow_unstable_step"] = chk.boolean("simulation.allow_unstable_step",
                                           raw.get("allow_unstable_step", False))
    # absent: None here, then DIVERGENCE_FACTOR x the signals' scale (default_state_limit)
    s["state_limit"] = None if "state_limit" not in raw else chk.number(
        "simulation.state_limit", raw["state_limit"], lambda v: v > 0, "a positive number")
    tf, ts = s["t_final"], s["sample_time"]
    if tf and ts:
        steps = tf / ts
        if steps > MAX_STEPS:  # also t_final / sample_time = inf (5e-324, 1e308)
            chk.bad("simulation.t_final", tf, f"at most {MAX_STEPS:.0e} samples "
                    f"(t_final / sample_time = {steps:.3g} with sample_time = {ts:g})")
        elif steps < 1 or abs(steps - round(steps)) > 1e-6:
            chk.bad("simulation.t_final", tf, f"a whole multiple (at least 1) of sample_time = "
                    f"{ts} (t_final / sample_time = {steps:.12g})")
        elif round(steps) * (s["substeps"] if isinstance(s["substeps"], int) else 1) \
                > MAX_STEPS:
            chk.bad("simulation.t_final", tf, f"at most {MAX_STEPS:.0e} integration steps "
                    "(t_final / sample_time x substeps), to bound memory")
    return s


def _expressions(chk: Checker, plant: dict[str, Any], reference: dict[str, Any]
                 ) -> dict[str, Any]:
    """Parse f, d and y_d (and differentiate y_d n times) once.

    A bad expression is reported with the other problems; the parsed expressions
    are kept in the scenario so that nothing after validation parses text again.
    """
    names = tuple(plant["params"])
    parsed: dict[str, Any] = {}
    # the command is not differentiated: the reference filter makes y_d^(0..n) of it
    signal = ("reference.command", reference["command"]) \
        if reference.get("source") == "command" else ("reference.y_d", reference["y_d"])
    for key, text, state, params in (("plant.f", plant["f"], True, names),
                                     ("plant.disturbance", plant["disturbance"], False, names),
                                     (*signal, False, ())):
        try:
            parse = _parsed if isinstance(text, str) else _parsed.__wrapped__  # not kept
            parsed[key] = parse(text, key, plant["order"], params, state)
            if key == "reference.y_d":
                parsed["reference.derivatives"] = _derivatives(parsed[key].expr,
                                                               plant["order"], key, text)
        except ExpressionError as exc:
            chk.problems.extend(exc.problems)
    return parsed


# Pure functions of their arguments: an unchanged expression (with_values, a parameter
# loop) is parsed and differentiated once per process; errors are raised again, not kept.
@lru_cache(maxsize=1024)
def _parsed(text: str, key: str, order: int, params: tuple[str, ...], state: bool):
    return parse_expression(text, key=key, order=order, parameters=params, allow_state=state)


@lru_cache(maxsize=256)
def _derivatives(expr, order: int, key: str, text: str) -> tuple:
    return derivatives(expr, order, key=key, text=text)


def _notes(chk: Checker, raw: Any) -> dict[str, str]:
    """``[notes]``: dotted key -> why that value was chosen (shown in reports)."""
    if not isinstance(raw, dict) or not all(isinstance(v, str) for v in raw.values()):
        chk.bad("notes", raw, 'a table of "section.key" = "reason" strings')
        return {}
    return dict(raw)
