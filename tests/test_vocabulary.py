"""One vocabulary: below the scenario schema the package compares the named codes, never
the scenario's words for a law, a compensation, a switching function or an observer."""

from __future__ import annotations

import re
from pathlib import Path

import smcde

SRC = Path(smcde.__file__).resolve().parent

_WORDS = ("smc|super-twisting|none|paper|deadzone|chen-ge-ren|back-calculation|clamping|"
          "sign|sat|tanh|auto|finite-difference|levant|high-gain|extended-kalman")
_MEMBERS = ("SMC|SUPER_TWISTING|NONE|PAPER|DEADZONE|CHEN_GE_REN|BACK_CALCULATION|CLAMPING|"
            "SIGN|SAT|TANH|FINITE_DIFFERENCE|LEVANT|HIGH_GAIN|EXTENDED_KALMAN")
#: ``x == "paper"``, ``x in ("sat", "tanh")``, ``x == Compensation.PAPER.key``
COMPARED = re.compile(rf"(==|!=|\bin\b)\s*\(?\s*[\"']({_WORDS})[\"']"
                      rf"|(==|!=)\s*[A-Za-z_.]+\.({_MEMBERS})\.key\b")
#: where a word is turned into its code: the schema and the observer's "auto" rule
#: (``controller.observer`` and ``estimation.substeps`` take "auto")
ALLOWED = {"scenario", "control/sensing.py", "model/stiffness.py", "estimation"}


def test_no_word_of_a_kind_is_compared_below_the_scenario_schema():
    found = []
    for path in sorted(SRC.rglob("*.py")):
        where = str(path.relative_to(SRC))
        if any(where == a or where.startswith(a + "/") for a in ALLOWED):
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if COMPARED.search(line):
                found.append(f"{where}:{number}: {line.strip()}")
    assert found == []


def test_the_switching_function_is_not_a_kind():
    from smcde.control.controller import ControllerConfig
    assert "switching" in ControllerConfig._fields and "kind" not in ControllerConfig._fields
