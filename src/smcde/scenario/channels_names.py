"""``[names]`` of a multi-input scenario: the single-input keys, a list per channel.

Optional. The figures and the printed summary of a multi-input run use them; without
them the states are x_1..x_N, the inputs u_1..u_m, and nothing is invented::

    [names]
    states = [["q1", "q1 rate"], ["q2", "q2 rate"]]   # n_i names per channel
    units = [["rad", "rad/s"], ["rad", "rad/s"]]      # n_i units per channel ("" none)
    input = ["tau1", "tau2"]                          # one per input u_j
    input_unit = ["N m", "N m"]                       # one per input u_j
    time_unit = "s"

Each text follows the single-input rules (:mod:`smcde.scenario.names`: printable, at
most 40 characters, mathtext Matplotlib can draw).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import Finding
from .checker import Checker, show
from .names import NAMES_KEYS, _text

__all__ = ["ChannelsNamesSpec", "channels_names_section"]


@dataclass(frozen=True)
class ChannelsNamesSpec:
    """``[names]`` of a multi-input scenario.

    Attributes
    ----------
    states, units : tuple of tuple of str, or None
        Per channel, n_i entries (None: x_q, no unit).
    inputs, input_units : tuple of str, or None
        Per input u_j (None: ``u_j``, no unit).
    time_unit : str
        Default ``"s"``.

    Examples
    --------
    >>> n = ChannelsNamesSpec(states=(("q1", "w1"), ("q2", "w2")),
    ...                       units=(("rad", "rad/s"), ("rad", "")), inputs=("tau1", "tau2"),
    ...                       input_units=("N m", "N m"))
    >>> n.state(1, 1, (0, 2)), n.state(1, 0, (0, 2)), n.input_label(0)
    ('x_4 (w2)', 'x_3 (q2) [rad]', 'u_1 (tau1) [N m]')
    """

    states: tuple[tuple[str, ...], ...] | None = None
    units: tuple[tuple[str, ...], ...] | None = None
    inputs: tuple[str, ...] | None = None
    input_units: tuple[str, ...] | None = None
    time_unit: str = "s"

    def state(self, i: int, q: int, offsets: tuple[int, ...]) -> str:
        """The label of state q (0-based) of channel i (0-based): ``x_3 (q2) [rad]``."""
        label = f"x_{offsets[i] + q + 1}"
        if self.states:
            label += f" ({self.states[i][q]})"
        if self.units and self.units[i][q]:
            label += f" [{self.units[i][q]}]"
        return label

    def output_unit(self, i: int) -> str:
        """The unit of y_i (``""`` when not given)."""
        return self.units[i][0] if self.units else ""

    def output_label(self, i: int, what: str | None = None) -> str:
        """``what`` (default ``y_i``, with its name) in y_i's unit: ``y_1 (q1) [rad]``."""
        if what is None:
            what = f"y_{i + 1}" + (f" ({self.states[i][0]})" if self.states else "")
        unit = self.output_unit(i)
        return what + (f" [{unit}]" if unit else "")

    def input_unit(self, j: int) -> str:
        """The unit of u_j (``""`` when not given)."""
        return self.input_units[j] if self.input_units else ""

    def input_label(self, j: int, what: str | None = None) -> str:
        """``what`` (default ``u_j`` with its name) in u_j's unit: ``u_1 (tau1) [N m]``."""
        if what is None:
            what = f"u_{j + 1}" + (f" ({self.inputs[j]})" if self.inputs else "")
        unit = self.input_unit(j)
        return what + (f" [{unit}]" if unit else "")

    @property
    def time_label(self) -> str:
        """``t [s]``."""
        return f"t [{self.time_unit}]"

    def to_dict(self) -> dict[str, Any]:
        """The TOML table (only what was given)."""
        out: dict[str, Any] = {}
        for key, value in (("states", self.states), ("units", self.units)):
            if value:
                out[key] = [list(row) for row in value]
        for key, value in (("input", self.inputs), ("input_unit", self.input_units)):
            if value:
                out[key] = list(value)
        if self.time_unit != "s":
            out["time_unit"] = self.time_unit
        return out


def channels_names_section(chk: Checker, raw: Any, order: tuple[int, ...] | None,
                           m: int | None) -> ChannelsNamesSpec:
    """Validate ``[names]`` of a multi-input scenario with orders n_i (None: the order or
    m invalid, the lengths unchecked)."""
    if not isinstance(raw, dict):
        chk.bad("names", raw, "a table [names]")
        return ChannelsNamesSpec()
    for key in raw:
        if key not in NAMES_KEYS:
            chk.problems.append(Finding(f"names.{key}", f"unknown key; known keys: "
                                        f"{', '.join(NAMES_KEYS)}"))
    values: dict[str, Any] = {}
    for key in ("states", "units"):
        if key not in raw:
            continue
        rows = raw[key]
        expected = ("a list of one list per channel" if order is None else
                    f"a list of {len(order)} lists (one per channel) of "
                    f"{', '.join(str(n) for n in order)} strings (n_i per channel)")
        if not isinstance(rows, list) or (order is not None and (
                len(rows) != len(order) or any(not isinstance(r, list) or len(r) != n
                                               for r, n in zip(rows, order)))):
            chk.problems.append(Finding(f"names.{key}", f"= {show(rows)} is invalid: "
                                        f"expected {expected}"))
            continue
        texts = [[_text(chk, f"names.{key}[{i}][{q}]", v) for q, v in enumerate(row)]
                 for i, row in enumerate(rows)]
        if all(t is not None for row in texts for t in row):
            values[key] = tuple(tuple(row) for row in texts)
    for key, field_name in (("input", "inputs"), ("input_unit", "input_units")):
        if key not in raw:
            continue
        items = raw[key]
        if not isinstance(items, list) or (m is not None and len(items) != m):
            count = "one" if m is None else f"{m}"
            chk.problems.append(Finding(f"names.{key}", f"= {show(items)} is invalid: "
                                        f"expected a list of {count} strings, one per input "
                                        "u_j"))
            continue
        texts = [_text(chk, f"names.{key}[{j}]", v) for j, v in enumerate(items)]
        if all(t is not None for t in texts):
            values[field_name] = tuple(texts)
    if "time_unit" in raw:
        text = _text(chk, "names.time_unit", raw["time_unit"])
        if text is not None:
            values["time_unit"] = text
    return ChannelsNamesSpec(**values)
