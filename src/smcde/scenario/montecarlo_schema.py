"""``[montecarlo.derived]``: batch keys computed per sample from the sampled parameters.

A motor's rotor inertia is the motor's plus the load's: with ``Jm`` and ``Jl`` in
``[plant.params]`` and drawn by ``--vary``, ``"plant.params.Jr" = "Jm + Jl"`` makes
every variant's Jr the sum of its own draws (and, with ``b = "kt / (Rm * Jr)"``, its b
too). An expression names ``[plant.params]`` (a drawn value where the parameter is
varied, its value in the scenario otherwise) and constants; t and the states are
refused, and so is a target that another expression uses (the order would matter).
Targets are the scalar batch keys of :data:`smcde.scenario.rules.RULES` and
``plant.params.NAME`` / ``controller.params.NAME``.
"""

from __future__ import annotations

from typing import Any

from ..errors import ExpressionError, Finding
from .checker import Checker, show
from .expressions import parse_expression
from .rules import RULES, suggest_then

__all__ = ["MONTECARLO_KEYS", "DERIVED_TARGETS", "montecarlo_section"]

MONTECARLO_KEYS = ("derived",)
#: Scalar keys a derived expression may set (besides the parameters).
DERIVED_TARGETS = tuple(key for key in RULES if key not in ("controller.c", "controller.m",
                                                            "plant.x0")
                        and not key.startswith("sensor."))


def montecarlo_section(chk: Checker, raw: dict[str, Any], params: dict[str, float],
                       parsed: dict[str, Any]) -> dict[str, Any]:
    """The values of ``[montecarlo]``; parsed expressions go into ``parsed``."""
    derived = raw.get("derived", {})
    if not isinstance(derived, dict):
        chk.bad("montecarlo.derived", derived, 'a table of "key" = "expression" strings')
        return {"derived": {}}
    out: dict[str, str] = {}
    targets = [*DERIVED_TARGETS, *(f"plant.params.{p}" for p in params),
               *(f"controller.params.{p}" for p in params)]
    used: dict[str, str] = {}
    for target, text in derived.items():
        key = f"montecarlo.derived.{target}"
        if target not in targets:
            chk.problems.append(Finding(key, "not a scalar batch key" + suggest_then(
                str(target), targets, "e.g. plant.params.NAME, controller.b_hat")))
            continue
        if not isinstance(text, str):
            chk.bad(key, text, "an expression of [plant.params], as a string")
            continue
        try:
            parsed_text = parse_expression(text, key=key, parameters=tuple(params),
                                           allow_state=False)
        except ExpressionError as exc:
            chk.problems.extend(exc.problems)
            continue
        expr = parsed_text.expr
        if any(s.name == "t" for s in expr.free_symbols):
            chk.problems.append(Finding(key, f"= {show(text)} depends on t, but a derived "
                                        "value is one number per sample"))
            continue
        for symbol in expr.free_symbols:
            used.setdefault(symbol.name, target)
        out[target] = text
        parsed[key] = parsed_text
    for target in out:
        name = target.removeprefix("plant.params.")
        if target.startswith("plant.params.") and name in used:
            chk.problems.append(Finding(f"montecarlo.derived.{target}", f"is derived, and "
                                        f"montecarlo.derived.{used[name]} uses {name}: an "
                                        "expression names drawn or given parameters only"))
    return {"derived": out}
