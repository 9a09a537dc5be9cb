"""``[sensor]`` and ``[actuator]`` keys: what the controller measures, what the plant gets.

Absent, ``[sensor]`` means every state x_1..x_n measured exactly at every sample (the
paper's assumption) and ``[actuator]`` an ideal actuator: u = sat(v) reaches the plant.

``[sensor]``
    ``measured`` = ``"state"`` (every state), ``"y"`` (x_1 only) or a list of 1-based
    state indices that contains 1 (y is always measured) ["y"];
    ``noise_std`` Gaussian noise, one number or one per measured channel [0];
    ``quantization`` the step of the measured value (e.g. 2 pi / counts), 0 for none [0];
    ``bias`` added to each channel [0]; ``delay`` whole samples [0]; ``seed`` of the
    noise [1]; ``stream`` the noise stream of the seed the run uses: variant i of a
    batch uses stream ``stream + i``, so the scenario of variant i
    (``BatchResult.scenario_of``) sets ``stream`` to re-run its very noise [0];
    ``outlier_probability`` the chance, per sample and channel, of an outlier [0] and
    ``outlier_std`` the standard deviation of the Gaussian error an outlier adds
    (required, > 0, with a probability above 0).
``[actuator]``
    ``time_constant`` of a first-order lag, seconds, 0 for none [0]; ``rate_limit``
    slew bound on the actuator's output, units per second [none]; ``dead_zone`` half
    width delta of a dead zone on the output, 0 for none [0].
"""

from __future__ import annotations

import math
from typing import Any

from .checker import Checker

__all__ = ["SENSOR_KEYS", "ACTUATOR_KEYS", "sensor_section", "actuator_section", "MAX_DELAY"]

SENSOR_KEYS = ("measured", "noise_std", "quantization", "bias", "delay", "seed", "stream",
               "outlier_probability", "outlier_std")
ACTUATOR_KEYS = ("time_constant", "rate_limit", "dead_zone")
#: Largest sensor delay in samples.
MAX_DELAY = 10_000


def _measured(chk: Checker, value: Any, n: int | None) -> tuple[int, ...] | None:
    if n is None:
        return None
    if value == "state":
        return tuple(range(1, n + 1))
    if value == "y":
        return (1,)
    expected = (f'"state", "y" or a list of distinct state indices from 1 to {n} that '
                "contains 1 (y = x_1 is always measured)")
    if not isinstance(value, list) or not value or not all(
            isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= n for i in value) \
            or len(set(value)) != len(value) or 1 not in value:
        chk.bad("sensor.measured", value, expected)
        return None
    return tuple(sorted(value))


def _per_channel(chk: Checker, key: str, value: Any, measured: tuple[int, ...] | None,
                 nonnegative: bool) -> tuple[float, ...] | None:
    """One number for every channel, or one per channel (m of them)."""
    what = "a number >= 0" if nonnegative else "a finite number"
    m = len(measured) if measured is not None else None
    if isinstance(value, list):
        if m is None:
            return None
        channels = ", ".join(f"x_{i}" for i in measured)
        return chk.vector(key, value, m, (lambda v: v >= 0) if nonnegative else
                          (lambda v: True),
                          message=f"{what} for every channel, or a list of {m} such "
                                  f"number{'s' if m != 1 else ''}, "
                                  f"one per measured channel ({channels}: sensor.measured)")
    number = chk.number(key, value, (lambda v: v >= 0) if nonnegative else (lambda v: True),
                        f"{what}, or a list of one per measured channel")
    return None if number is None or m is None else tuple(number for _ in range(m))


def sensor_section(chk: Checker, raw: dict[str, Any], present: bool, n: int | None
                   ) -> dict[str, Any]:
    """The values of ``[sensor]`` (``present`` false: the exact full-state sensor)."""
    measured = _measured(chk, raw.get("measured", "y") if present else "state", n)
    out: dict[str, Any] = {"present": present, "measured": measured}
    for key, nonnegative in (("noise_std", True), ("quantization", True), ("bias", False)):
        out[key] = _per_channel(chk, f"sensor.{key}", raw.get(key, 0.0), measured, nonnegative)
    out["delay"] = chk.integer("sensor.delay", raw.get("delay", 0), 0, MAX_DELAY)
    out["seed"] = chk.integer("sensor.seed", raw.get("seed", 1), 0, 2**63 - 1)
    out["stream"] = chk.integer("sensor.stream", raw.get("stream", 0), 0, 2**62)
    p = out["outlier_probability"] = chk.number(
        "sensor.outlier_probability", raw.get("outlier_probability", 0.0),
        lambda v: 0 <= v <= 1, "a probability from 0 to 1 (per sample and channel)")
    out["outlier_std"] = chk.number("sensor.outlier_std", raw.get("outlier_std", 0.0),
                                    lambda v: v >= 0, "a number >= 0")
    if p and not out["outlier_std"]:
        chk.bad("sensor.outlier_std", raw.get("outlier_std", 0.0),
                f"a number > 0 for outlier_probability = {p:g} (the std of the error an "
                "outlier adds)")
    return out


def actuator_section(chk: Checker, raw: dict[str, Any], present: bool) -> dict[str, Any]:
    """The values of ``[actuator]`` (``present`` false: the ideal actuator)."""
    out: dict[str, Any] = {"present": present}
    out["time_constant"] = chk.number("actuator.time_constant", raw.get("time_constant", 0.0),
                                      lambda v: v >= 0, "a time constant >= 0 (seconds)")
    rate = raw.get("rate_limit", math.inf)
    out["rate_limit"] = math.inf if rate == math.inf else chk.number(
        "actuator.rate_limit", rate, lambda v: v > 0, "a slew bound > 0 (units of u per second)")
    out["dead_zone"] = chk.number("actuator.dead_zone", raw.get("dead_zone", 0.0),
                                  lambda v: v >= 0, "a dead-zone half width >= 0")
    return out
