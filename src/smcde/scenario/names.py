"""``[names]``: what the states, the input and time are called, and their units.

Optional. Figures, reports and the CSV header use them; without them states are
x_1..x_n, the input u, and nothing is invented (no "angle" or "speed" for a plant
that has neither).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from ..errors import Finding
from .checker import Checker, show

__all__ = ["NamesSpec", "names_section", "NAMES_KEYS"]

NAMES_KEYS = ("states", "units", "input", "input_unit", "time_unit")
_MAX = 40


@dataclass(frozen=True)
class NamesSpec:
    """``[names]``: display names and units.

    Attributes
    ----------
    states, units : tuple of str, or None
        One per state (None: x_1..x_n, no unit).
    input, input_unit : str
        The input's name (default ``"u"``) and unit (default ``""``).
    time_unit : str
        Default ``"s"``.
    """

    states: tuple[str, ...] | None = None
    units: tuple[str, ...] | None = None
    input: str = "u"
    input_unit: str = ""
    time_unit: str = "s"

    def state(self, i: int) -> str:
        """The label of state i (0-based): ``x_2 (speed) [rad/s]`` or ``x_2``."""
        label = f"x_{i + 1}"
        if self.states:
            label += f" ({self.states[i]})"
        if self.units and self.units[i]:
            label += f" [{self.units[i]}]"
        return label

    @property
    def input_label(self) -> str:
        """``u`` or ``u (torque) [N m]``."""
        label = "u" if self.input == "u" else f"u ({self.input})"
        return label + (f" [{self.input_unit}]" if self.input_unit else "")

    @property
    def time_label(self) -> str:
        """``t [s]``."""
        return f"t [{self.time_unit}]"

    def to_dict(self) -> dict[str, Any]:
        """The TOML table (only what was given)."""
        out: dict[str, Any] = {}
        if self.states:
            out["states"] = list(self.states)
        if self.units:
            out["units"] = list(self.units)
        for key, default in (("input", "u"), ("input_unit", ""), ("time_unit", "s")):
            if getattr(self, key) != default:
                out[key] = getattr(self, key)
        return out


def _text(chk: Checker, key: str, value: Any) -> str | None:
    ok = isinstance(value, str) and len(value) <= _MAX and value.isprintable()
    if not ok:
        chk.bad(key, value, f"a printable string of at most {_MAX} characters")
        return None
    problem = mathtext_problem(value)
    if problem:
        chk.bad(key, value, problem)
        return None
    return value


def mathtext_problem(text: str) -> str | None:
    """Why Matplotlib could not draw ``text`` as a label, or None if it can.

    Text between pairs of ``$`` is mathtext, rendered here as it would be in a figure
    (Matplotlib is imported only when a ``$`` is present), so a label that would fail
    is refused at validation, not after the run. A lone ``$`` is refused too: in a
    composed label (``x_1 (name) [unit]``) it would pair with another's.
    """
    dollars = text.count("$") - text.count(r"\$")
    if not dollars:
        return None
    if dollars % 2:
        return r"mathtext between pairs of $ (an odd number here; write \$ for a dollar sign)"
    try:
        _mathtext_parser().parse(text)
    except Exception as exc:  # noqa: BLE001 - Matplotlib's parse errors are ValueErrors, mostly
        reason = next((line.strip() for line in str(exc).splitlines() if line.strip()), "")
        return f"mathtext Matplotlib can draw (it stops at {reason!r})"
    return None


@functools.lru_cache(maxsize=1)
def _mathtext_parser():
    from matplotlib.mathtext import MathTextParser

    return MathTextParser("path")


def names_section(chk: Checker, raw: Any, n: int | None) -> NamesSpec:
    """Validate ``[names]`` for a plant of order n (None: order invalid, lengths unchecked)."""
    if not isinstance(raw, dict):
        chk.bad("names", raw, "a table [names]")
        return NamesSpec()
    for key in raw:
        if key not in NAMES_KEYS:
            chk.problems.append(Finding(f"names.{key}", f"unknown key; known keys: "
                                        f"{', '.join(NAMES_KEYS)}"))
    values: dict[str, Any] = {}
    for key in ("states", "units"):
        if key not in raw:
            continue
        items = raw[key]
        if not isinstance(items, list) or (n is not None and len(items) != n):
            chk.problems.append(Finding(f"names.{key}", f"= {show(items)} is invalid: "
                                        f"expected a list of {n} strings, one per state"))
            continue
        texts = [_text(chk, f"names.{key}[{i}]", v) for i, v in enumerate(items)]
        if all(t is not None for t in texts):
            values[key] = tuple(texts)
    for key in ("input", "input_unit", "time_unit"):
        if key in raw:
            text = _text(chk, f"names.{key}", raw[key])
            if text is not None:
                values[key] = text
    return NamesSpec(**values)
