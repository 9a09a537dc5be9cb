"""An ``estimation.json`` written by ``smcde estimate``, read back for a later run.

``smcde simulate SCENARIO --estimation FILE`` takes b_hat and the f-hat parameters
from such a file: the same run as writing them into the scenario by hand. The file
records the identity of the scenario it was made for (:func:`scenario_identity`: its
name and a hash of its plant and controller tables); applying it to another scenario
(or a file that records none) needs ``force`` (``--force-estimation``).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

from ..errors import DataError
from ..files.inputs import read_regular
from ..model.plant import Plant
from ..scenario.spec import Scenario

__all__ = ["read_estimate", "with_estimate", "scenario_identity", "check_identity",
           "IDENTITY_KEY"]

#: The key of ``estimation.json`` that holds :func:`scenario_identity`.
IDENTITY_KEY = "scenario_identity"

#: Largest estimation.json read (it holds a few numbers; anything bigger is not one).
MAX_BYTES = 1 << 20


def scenario_identity(scenario: Scenario) -> dict[str, str]:
    """``{"name", "plant", "controller"}``: the scenario's name and the SHA-256 of its
    resolved ``[plant]`` and ``[controller]`` tables (canonical JSON: sorted keys), so
    that a change of any value in them, not of their formatting, is seen.

    Examples
    --------
    >>> import smcde
    >>> sc = smcde.load_scenario("liu-motor")
    >>> ident = scenario_identity(sc)
    >>> ident["name"], len(ident["plant"])
    ('liu-motor', 64)
    >>> scenario_identity(sc.with_values({"plant.b": 120.0}))["plant"] == ident["plant"]
    False
    """
    tables = scenario.to_dict()

    def digest(section: str) -> str:
        text = json.dumps(tables.get(section, {}), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    return {"name": scenario.name, "plant": digest("plant"), "controller": digest("controller")}


def check_identity(recorded: Any, scenario: Scenario, where: str, *, force: bool = False
                   ) -> None:
    """Refuse an estimate made for another scenario (or recording none) unless ``force``.

    Raises
    ------
    DataError
        Naming what differs (the name, the plant table, the controller table) and
        the flag that applies the file anyway.
    """
    if force:
        return
    consent = "pass --force-estimation to apply it anyway"
    if not isinstance(recorded, dict) or not all(isinstance(recorded.get(k), str)
                                                 for k in ("name", "plant", "controller")):
        raise DataError(where, f"records no scenario identity (\"{IDENTITY_KEY}\": written "
                               f"by hand or by an older smcde), so it cannot be checked "
                               f"against scenario {scenario.name!r}; {consent}")
    ours = scenario_identity(scenario)
    differ = [f"the name ({recorded['name']!r}, here {ours['name']!r})"
              if recorded["name"] != ours["name"] else ""]
    differ += [f"the {table} table (sha256 {recorded[table][:12]}..., here "
               f"{ours[table][:12]}...)" for table in ("plant", "controller")
               if recorded[table] != ours[table]]
    differ = [d for d in differ if d]
    if differ:
        verb = "differs" if len(differ) == 1 else "differ"
        raise DataError(where, f"was made for another scenario: {'; '.join(differ)} {verb}; "
                               f"{consent}")


def read_estimate(path: str | Path, scenario: Scenario | None = None, *,
                  force: bool = False) -> dict[str, float]:
    """The estimated values ``x`` of an ``estimation.json``, checked.

    With ``scenario``, the file must record that scenario's identity
    (:func:`check_identity`) unless ``force``.

    Raises
    ------
    DataError
        Not readable, not an estimation.json, not a successful estimate, a value
        that is not a finite number, or (with ``scenario``) made for another scenario.
    """
    path = Path(path)

    def bad(reason: str) -> DataError:
        return DataError(f"--estimation {path}", reason)

    try:
        raw = read_regular(path, MAX_BYTES)  # a FIFO is refused, not waited on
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
    if scenario is not None:
        with_estimate(scenario, values)  # a name that is not a parameter: that error first
        check_identity(data.get(IDENTITY_KEY), scenario, f"--estimation {path}", force=force)
    return values


def with_estimate(scenario: Scenario, values: dict[str, float]) -> Scenario:
    """The scenario with ``b`` as ``controller.b_hat`` and the rest as ``[controller.params]``
    (``plant.b`` an expression and ``b_hat = "estimate"``: b_hat is the expression at them).

    Validated again (:meth:`Scenario.with_values`): a name that is not a parameter of
    ``plant.f`` is refused.
    """
    values = dict(values)
    changes: dict = {}
    through = sorted(set(values) & set(Plant.from_scenario(scenario).b_parameters))
    if "b" in values:
        changes["controller.b_hat"] = values.pop("b")
    elif scenario.controller.b_hat == "estimate" and through:
        # b = the expression of plant.b at the estimated (and the controller's) values
        params = {**scenario.plant.params, **scenario.controller.params, **values}
        changes["controller.b_hat"] = Plant.from_scenario(scenario).b_at(params)
    elif scenario.controller.b_hat == "estimate":
        raise DataError("--estimation", "the file has no estimate of b, but "
                        "controller.b_hat = \"estimate\" needs one")
    if values:
        params = dict(scenario.controller.params)
        params.update(values)
        changes["controller.params"] = params
    return scenario.with_values(changes)
