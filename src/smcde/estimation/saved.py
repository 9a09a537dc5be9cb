"""An ``estimation.json`` written by ``smcde estimate``, read back for a later run.

``smcde simulate SCENARIO --estimation FILE`` takes b_hat and the f-hat parameters
from such a file: the same run as writing them into the scenario by hand.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import DataError
from ..scenario.spec import Scenario

__all__ = ["read_estimate", "with_estimate"]

#: Largest estimation.json read (it holds a few numbers; anything bigger is not one).
MAX_BYTES = 1 << 20


def read_estimate(path: str | Path) -> dict[str, float]:
    """The estimated values ``x`` of an ``estimation.json``, checked.

    Raises
    ------
    DataError
        Not readable, not an estimation.json, not a successful estimate, or a value
        that is not a finite number.
    """
    path = Path(path)

    def bad(reason: str) -> DataError:
        return DataError(f"--estimation {path}", reason)

    try:
        with open(path, "rb") as handle:
            raw = handle.read(MAX_BYTES + 1)
    except OSError as exc:
        raise bad(f"cannot be read ({exc.strerror or exc})") from None
    if len(raw) > MAX_BYTES:
        raise bad(f"larger than {MAX_BYTES} bytes: not an estimation.json")
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise bad(f"is not JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("x"), dict) or "fun" not in data:
        raise bad("is not an estimation.json written by smcde estimate (no \"x\" and \"fun\")")
    if data.get("success") is not True:
        raise bad(f"holds a failed estimate (success = {data.get('success')!r}, J = "
                  f"{data.get('fun')!r}): a controller is not built on it")
    values = {}
    for name, value in data["x"].items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise bad(f"x.{name} = {value!r} is not a finite number")
        values[str(name)] = float(value)
    if not values:
        raise bad("x is empty: nothing was estimated")
    return values


def with_estimate(scenario: Scenario, values: dict[str, float]) -> Scenario:
    """The scenario with ``b`` as ``controller.b_hat`` and the rest as ``[controller.params]``.

    Validated again (:meth:`Scenario.with_values`): a name that is not a parameter of
    ``plant.f`` is refused.
    """
    values = dict(values)
    changes: dict = {}
    if "b" in values:
        changes["controller.b_hat"] = values.pop("b")
    elif scenario.controller.b_hat == "estimate":
        raise DataError("--estimation", "the file has no estimate of b, but "
                        "controller.b_hat = \"estimate\" needs one")
    if values:
        params = dict(scenario.controller.params)
        params.update(values)
        changes["controller.params"] = params
    return scenario.with_values(changes)
