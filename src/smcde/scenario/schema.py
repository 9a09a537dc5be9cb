"""The scenario TOML schema: key names, types, defaults, ranges.

The key names are a promised interface (see the README's scenario reference).
:func:`validate` checks a raw mapping and collects every problem instead of
stopping at the first, so a user fixes a file in one pass.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

from ..errors import ExpressionError, Finding
from .checker import Checker, show
from .controller_schema import CONTROLLER_KEYS, SWITCHING, controller_section, observer_rules
from .expressions import CONSTANTS, FUNCTIONS, derivatives, parse_expression
from .names import names_section
from .rules import MAX_STEPS, suggest, suggest_then
from .sensor_schema import ACTUATOR_KEYS, SENSOR_KEYS, actuator_section, sensor_section
from .study_schema import ESTIMATION_KEYS, TUNE_KEYS, estimation_section, tune_section
from .value_checks import check_reference, check_substitutions

__all__ = ["SECTIONS", "PLANT_KEYS", "SWITCHING", "KEYS", "validate"]

SECTIONS = ("plant", "reference", "controller", "simulation", "estimation", "tune", "sensor",
            "actuator")
TOP_KEYS = ("name", "description", "notes", "names", *SECTIONS)
MAX_ORDER = 12
_ASCII_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

PLANT_KEYS = ("order", "f", "b", "u_max", "u_min", "disturbance", "disturbance_bound", "x0",
              "params")
REFERENCE_KEYS = ("y_d", "mu")
SIMULATION_KEYS = ("t_final", "sample_time", "substeps", "state_limit", "allow_unstable_step")
KEYS = {"plant": PLANT_KEYS, "reference": REFERENCE_KEYS, "controller": CONTROLLER_KEYS,
        "simulation": SIMULATION_KEYS, "estimation": ESTIMATION_KEYS, "tune": TUNE_KEYS,
        "sensor": SENSOR_KEYS, "actuator": ACTUATOR_KEYS}
_REQUIRED = {"plant.order", "plant.b", "plant.u_max", "reference.y_d"}


def _section(data: Any, name: str, problems: list[Finding]) -> dict[str, Any]:
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        problems.append(Finding(name, f"= {show(raw)} is invalid: expected a table [{name}]"))
        return {}
    for key in raw:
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
    out["sensor"] = sensor_section(chk, raw["sensor"], "sensor" in data, order)
    out["actuator"] = actuator_section(chk, raw["actuator"], "actuator" in data)
    observer_rules(chk, out["controller"], out["sensor"], order)
    if out["controller"]["b_hat"] == "estimate" and "b" not in out["estimation"]["parameters"]:
        problems.append(Finding("estimation.parameters", "controller.b_hat = 'estimate' needs "
                                "bounds for b (and any parameter of f to estimate), e.g. "
                                "b = [1.0, 50.0]"))
    out["parsed"] = _expressions(chk, plant, out["reference"]) if plant.get("order") else {}
    check_substitutions(problems, out["parsed"], plant["params"], out["controller"]["params"])
    if "reference.derivatives" in out["parsed"]:
        check_reference(problems, out["parsed"]["reference.derivatives"],
                        out["simulation"]["t_final"], out["simulation"]["sample_time"])
    out["parsed"].update(excitation)
    return out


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
    p["b"] = chk.ruled("plant.b", raw["b"]) if "b" in raw else None
    p["u_max"] = chk.ruled("plant.u_max", raw["u_max"]) if "u_max" in raw else None
    if "u_min" in raw:
        p["u_min"] = chk.ruled("plant.u_min", raw["u_min"])
    else:  # a symmetric actuator (rules.follows_u_max keeps it so when u_max changes)
        p["u_min"] = -p["u_max"] if p["u_max"] is not None else None
    p["disturbance_bound"] = (chk.ruled("plant.disturbance_bound", raw["disturbance_bound"])
                              if "disturbance_bound" in raw else None)
    p["x0"] = (chk.vector("plant.x0", raw["x0"], n) if "x0" in raw else
               tuple(0.0 for _ in range(n or 0)))
    p["params"] = _params(chk, raw.get("params", {}))
    return p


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
    """``[controller.params]``: the controller's values of f's parameters (f-hat)."""
    if not isinstance(raw, dict):
        chk.bad("controller.params", raw, "a table of name = number")
        return {}
    out = {}
    for name, value in raw.items():
        key = f"controller.params.{name}"
        if name not in params:
            chk.problems.append(Finding(key, "not a parameter of plant.f" + suggest_then(
                str(name), params, "declare it in [plant.params]")))
            continue
        v = chk.number(key, value)
        if v is not None:
            out[name] = v
    return out


def _reference(chk: Checker, raw: dict[str, Any]) -> dict[str, Any]:
    return {
        "y_d": raw.get("y_d", "0"),
        "mu": chk.number("reference.mu", raw.get("mu", 0.01), lambda v: v > 0,
                         "a positive number"),
    }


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
    s["state_limit"] = chk.number("simulation.state_limit", raw.get("state_limit", 1e6),
                                  lambda v: v > 0, "a positive number")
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
    for key, text, state, params in (("plant.f", plant["f"], True, names),
                                     ("plant.disturbance", plant["disturbance"], False, names),
                                     ("reference.y_d", reference["y_d"], False, ())):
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
