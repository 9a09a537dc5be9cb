"""The C of the FMU: the controller of ``export c`` with its tunable gains, and the FMI
2.0 Co-Simulation wrapper around it.

:func:`tunable_source` takes the text :func:`smcde.export.c_code.c_source` prints and
turns the ``static const double`` definitions of the gains an importer may change
(:data:`TUNABLES`) into reads of the instance's parameter array: each definition
line is replaced by a comment, its literal becomes the parameter's default, every
other line stays as ``export c`` printed it. The wrapper (:mod:`smcde.export.fmu_wrapper`)
defines ``{p}_k`` and the others as macros that read the array of the instance
being stepped, before it includes the controller's source.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import ScenarioError
from ..model.problem import Problem
from ..scenario.codes import Compensation
from ..scenario.rules import RULES

__all__ = ["TUNABLES", "Tunable", "tunable_source", "c_value"]

#: (FMU parameter name = scenario key after "controller.", C constant after the prefix):
#: the gains whose constant enters the step only as itself, so that a new value needs
#: no derived number recomputed. Not tunable: c (its Hurwitz check runs when the
#: scenario loads), m and Ts (Phi = exp(A Ts), Gamma and the rows of A^0..A^n are
#: derived from them), u_min and u_max (plant limits), the observer's gains and f-hat's
#: parameters (the observer's tables are derived from them).
TUNABLES = (("b_hat", "b_hat"), ("k", "k"), ("eta", "eta"), ("boundary_layer", "phi"),
            ("k1", "k1"), ("k2", "k2"), ("antiwindup_gain", "k_aw"), ("deadzone", "deadzone"),
            ("aux_gain", "kappa"), ("aux_threshold", "xi_min"))

#: the C condition on a value v for each rule word of :data:`smcde.scenario.rules.RULES`
_CONDITIONS = {"nonzero": "v != 0.0", "positive": "v > 0.0", ">= 0": "v >= 0.0"}


@dataclass(frozen=True)
class Tunable:
    """One tunable parameter of the FMU.

    Attributes
    ----------
    name : str
        The FMU variable's name (the scenario key after ``controller.``).
    c_name : str
        The C constant of ``export c`` it replaces (``{p}_phi`` for boundary_layer).
    literal : str
        That constant's C literal, the default.
    value : float
        The literal's value (the scenario's resolved number).
    condition : str
        The C condition on ``v`` a new value must meet (isfinite(v) besides).
    expected : str
        What the value must be, worded as the scenario's check words it.
    """

    name: str
    c_name: str
    literal: str
    value: float
    condition: str
    expected: str


def c_value(literal: str) -> float:
    """The double of a C floating literal (decimal or hexadecimal)."""
    text = literal.strip()
    try:
        return float(text)
    except ValueError:
        return float.fromhex(text)


def _rule(problem: Problem, name: str) -> tuple[str, str]:
    key = f"controller.{name}"
    _, expected, word = RULES[key]
    if name == "antiwindup_gain" and (
            problem.scenario.controller.compensation_code == Compensation.BACK_CALCULATION):
        word, expected = "positive", "a positive number for compensation = back-calculation"
    return _CONDITIONS[word], expected


def tunable_source(problem: Problem, source: str, p: str) -> tuple[str, tuple[Tunable, ...]]:
    """The controller's source with the tunable constants removed, and those constants.

    Parameters
    ----------
    problem : Problem
        The problem ``source`` was printed from.
    source : str
        ``smcde_controller.c`` as :func:`~smcde.export.c_code.c_source` printed it.
    p : str
        Its prefix.

    Returns
    -------
    source : str
        Each definition ``static const double {p}_<c_name> = <literal>; ...`` of a
        tunable gain replaced by a comment naming it.
    tunables : tuple of Tunable
        The gains found, in the order of :data:`TUNABLES`.

    Raises
    ------
    ScenarioError
        b_hat's definition is missing (the source is not one ``export c`` printed).
    """
    found = []
    for name, suffix in TUNABLES:
        c_name = f"{p}_{suffix}"
        pattern = re.compile(rf"^static const double {c_name} = ([^;]+);(.*)$", re.M)
        hits = pattern.findall(source)
        if not hits:
            continue
        if len(hits) > 1:
            raise ScenarioError(f"{c_name} is defined {len(hits)} times in the C source: "
                                "expected once")
        literal = hits[0][0]
        condition, expected = _rule(problem, name)
        found.append(Tunable(name, c_name, literal, c_value(literal), condition, expected))
        source = pattern.sub(f"/* {c_name}: the FMU's tunable parameter {name} "
                             "(smcde_fmu.c) */", source)
    if not any(t.name == "b_hat" for t in found):
        raise ScenarioError(f"{p}_b_hat: no 'static const double {p}_b_hat = ...;' in the C "
                            "source: expected the text smcde.export.c_code.c_source prints")
    return source, tuple(found)
