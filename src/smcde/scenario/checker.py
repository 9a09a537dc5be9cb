"""Reading one scenario key at a time and recording what is wrong with it.

:class:`Checker` is the scalar side of :mod:`smcde.scenario.rules`: the schema asks
it for a number, an integer or a vector, and it either returns the value or records
a :class:`~smcde.errors.Finding` naming the key, the value and what was expected, so
every problem of a file is reported together.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import Finding
from .rules import RULES

__all__ = ["Checker", "show"]


def show(value: Any) -> str:
    """A short repr of a bad value for a message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _finite(v: int | float) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


class Checker:
    """Reads one key at a time, records problems, returns a value or None."""

    def __init__(self, problems: list[Finding]):
        self.problems = problems

    def bad(self, key: str, value: Any, expected: str) -> None:
        """Record that ``key = value`` is invalid and what was expected."""
        self.problems.append(Finding(key, f"= {show(value)} is invalid: expected {expected}"))

    def boolean(self, key: str, value: Any) -> bool:
        """true or false; anything else is recorded as a problem (and read as given)."""
        if not isinstance(value, bool):
            self.bad(key, value, "true or false")
        return value

    def number(self, key: str, value: Any, ok: Callable[[float], bool] = lambda v: True,
               expected: str = "a finite number") -> float | None:
        """A finite number for which ``ok`` holds, or None (problem recorded)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.bad(key, value, expected)
            return None
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number) or not ok(number):
            self.bad(key, value, expected)
            return None
        return number

    def ruled(self, key: str, value: Any) -> float | None:
        """A number checked by the rule of ``key`` in :data:`smcde.scenario.rules.RULES`."""
        ok, expected, _ = RULES[key]
        return self.number(key, value, lambda v: bool(ok(np.float64(v))), expected)

    def integer(self, key: str, value: Any, lo: int, hi: int) -> int | None:
        """An integer in [lo, hi], or None (problem recorded)."""
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            self.bad(key, value, f"an integer from {lo} to {hi}")
            return None
        return value

    def vector(self, key: str, value: Any, n: int | None,
               ok: Callable[[float], bool] = lambda v: True,
               expected: str = "finite numbers", *, message: str | None = None
               ) -> tuple[float, ...] | None:
        """A list of n finite numbers for which ``ok`` holds, or None (problem recorded).

        ``message`` replaces the whole expectation (default: a list of n ``expected``,
        one per state)."""
        what = message or (f"a list of {n} {expected}" if n else f"a list of {expected}")
        if not isinstance(value, list) or (n is not None and len(value) != n):
            self.bad(key, value, what + (f" (one per state, plant.order = {n})"
                                         if n and message is None else ""))
            return None
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or \
                    not _finite(v) or not ok(float(v)):
                self.bad(key, value, what)
                return None
            out.append(float(v))
        return tuple(out)
