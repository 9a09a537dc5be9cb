"""``[tune]`` of a multi-input scenario: DE over the gains of every channel.

The keys and rules of the single-input ``[tune]`` (:func:`smcde.scenario.study_schema.
tune_section`: population, generations, F, CR, seed, the weights, ``normalise``,
``plants``, ``[tune.vary]``, ``second_half``), with what differs for m channels:

- ``[tune.bounds]``: ``eta``, ``k`` and ``boundary_layer`` take one ``[lower, upper]``
  pair shared by every channel (each channel's gain is still its own coordinate) or a
  list of m pairs, one per channel; ``c`` and ``m`` take one pair (every free c_ij, or
  every m_ij, of every channel), or a list of m entries, each one pair for that
  channel's components or a list of its n_i - 1 (c) or n_i (m) pairs (``[]`` for the
  c of a channel of order 1, which has none).
- ``tune.ise_scale`` and ``tune.tv_scale``: a list of m positive numbers, the untuned
  gains' ISE and TV(u) per channel (what :func:`smcde.tune` writes into ``tuned.toml``).
- ``tune.over_channels``: ``"sum"`` (the default) adds the channels' costs, ``"worst"``
  takes their largest.
- ``tune.noise_seeds`` and ``tune.noise_quantile`` are refused: a multi-input scenario
  has no sensor model yet, so every run is deterministic (common random numbers hold
  trivially).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..errors import Finding
from .checker import Checker
from .rules import suggest_then
from .study_schema import _bound_pair, tune_section

__all__ = ["ChannelsTuneSpec", "CHANNEL_TUNE_KEYS", "CHANNEL_TUNABLE", "OVER_CHANNELS",
           "channels_tune_section"]

#: gains ``smcde tune`` varies per channel (law "smc": the only law of many inputs)
CHANNEL_TUNABLE = ("c", "eta", "k", "m", "boundary_layer")
#: ``tune.over_channels``: how the channels' costs make the cost of a gain vector
OVER_CHANNELS = ("sum", "worst")
CHANNEL_TUNE_KEYS = ("population", "generations", "F", "CR", "seed", "weight_ise",
                     "weight_tv", "plants", "bounds", "vary", "second_half", "normalise",
                     "ise_scale", "tv_scale", "over_channels")
_NOT_BUILT = ("noise_seeds", "noise_quantile")


@dataclass(frozen=True)
class ChannelsTuneSpec:
    """``[tune]`` of a multi-input scenario (module docstring).

    ``bounds`` maps a gain to one ``(lower, upper)`` pair per coordinate, in the order of
    the coordinates: per channel for ``eta``, ``k``, ``boundary_layer`` (m pairs); channel
    by channel, component by component for ``c`` (sum of n_i - 1 pairs) and ``m``
    (N pairs).
    """

    population: int = 50
    generations: int = 200
    F: float = 0.7
    CR: float = 0.6
    seed: int = 1
    weight_ise: float = 1.0
    weight_tv: float = 1.0
    plants: int = 0
    bounds: dict[str, tuple[tuple[float, float], ...]] = field(default_factory=dict)
    vary: dict[str, str] = field(default_factory=dict)
    second_half: str = "no-worse"
    normalise: bool = True
    ise_scale: tuple[float, ...] | None = None
    tv_scale: tuple[float, ...] | None = None
    over_channels: str = "sum"


def _pairs(chk: Checker, key: str, name: str, value: Any, width: int, what: str
           ) -> list | None:
    """``width`` pairs from one pair (shared) or a list of ``width`` pairs."""
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        if len(value) != width:
            chk.bad(key, value, f"one [lower, upper] pair (shared) or {width} pairs, one per "
                    f"{what}")
            return None
        pairs = [_bound_pair(chk, f"{key}[{i}]", name, v) for i, v in enumerate(value)]
        return pairs if all(p is not None for p in pairs) else None
    pair = _bound_pair(chk, key, name, value)
    return None if pair is None else [pair] * width


def _bounds(chk: Checker, raw: Any, order: tuple[int, ...] | None) -> dict:
    if not isinstance(raw, dict):
        chk.bad("tune.bounds", raw, "a table of gain = [lower, upper]")
        return {}
    out = {}
    m = len(order) if order else None
    for name, value in raw.items():
        key = f"tune.bounds.{name}"
        if name not in CHANNEL_TUNABLE:
            chk.problems.append(Finding(key, "not a tunable gain of a multi-input scenario"
                                        + suggest_then(str(name), CHANNEL_TUNABLE,
                                                       "tunable: " + ", ".join(CHANNEL_TUNABLE))))
            continue
        if m is None:  # plant.order is wrong: reported there
            continue
        if name not in ("c", "m"):
            pairs = _pairs(chk, key, name, value, m, "channel")
            if pairs is not None:
                out[name] = tuple(pairs)
            continue
        widths = [n - 1 if name == "c" else n for n in order]
        if name == "c" and not any(widths):
            chk.problems.append(Finding(key, f"every channel is of order 1 (plant.order = "
                                        f"{list(order)}): no free surface coefficient"))
            continue
        component = "c_i1..c_i,n_i-1" if name == "c" else "m_i1..m_in_i"
        if not (isinstance(value, list) and value and isinstance(value[0], list)):
            pair = _bound_pair(chk, key, name, value)  # one pair: every component
            if pair is not None:
                out[name] = tuple(pair for w in widths for _ in range(w))
            continue
        if len(value) != m:
            chk.bad(key, value, f"one [lower, upper] pair (every {name} of every channel) or "
                    f"a list of m = {m} entries, one per channel (a pair, or a list of its "
                    f"{component} pairs)")
            continue
        pairs, ok = [], True
        for i, (entry, w) in enumerate(zip(value, widths)):
            if not w:  # a channel of order 1 has no free c: its entry is []
                if entry != []:
                    chk.bad(f"{key}[{i}]", entry, f"[] (channel {i + 1} is of order 1: it "
                            "has no free surface coefficient)")
                    ok = False
                continue
            got = _pairs(chk, f"{key}[{i}]", name, entry, w,
                         f"{name} of channel {i + 1} ({w} of them)")
            ok = ok and got is not None
            pairs.extend(got or [])
        if ok:
            out[name] = tuple(pairs)
    return out


def _scales(chk: Checker, key: str, value: Any, m: int | None, what: str
            ) -> tuple[float, ...] | None:
    if m is None:
        return None
    pos = lambda v: 0 < v < float("inf")  # noqa: E731
    values = chk.vector(key, value, m, pos, "positive finite numbers", message=(
        f"a list of m = {m} positive finite numbers (the untuned gains' {what} per channel)"))
    return values


def channels_tune_section(chk: Checker, raw: Any, order: tuple[int, ...] | None
                          ) -> ChannelsTuneSpec | None:
    """``[tune]`` of a multi-input scenario (module docstring); None where a problem was
    recorded."""
    if not isinstance(raw, dict):
        chk.bad("tune", raw, "a table [tune]")
        return None
    before = len(chk.problems)
    for key in raw:
        if key in _NOT_BUILT:
            chk.problems.append(Finding(f"tune.{key}", "is not built for multi-input scenarios "
                                        "(no sensor model yet: every run is deterministic)"))
        elif key not in CHANNEL_TUNE_KEYS:
            chk.problems.append(Finding(f"tune.{key}", "unknown key" + suggest_then(
                str(key), CHANNEL_TUNE_KEYS, "known keys: " + ", ".join(CHANNEL_TUNE_KEYS))))
    # the single-input rules of the shared keys, written once
    shared = {k: v for k, v in raw.items() if k not in (
        "bounds", "ise_scale", "tv_scale", "over_channels", *_NOT_BUILT)}
    t = tune_section(chk, shared, None)
    m = len(order) if order else None
    for key, what in (("ise_scale", "ISE"), ("tv_scale", "TV(u)")):
        t[key] = None
        if key in raw:
            t[key] = _scales(chk, f"tune.{key}", raw[key], m, what)
            if t["normalise"] is False:
                chk.problems.append(Finding(
                    f"tune.{key}", f"= {raw[key]!r} needs tune.normalise = true (it is false, "
                    "or a weight is written, which makes it false): the scale divides a "
                    "term of the normalised cost only"))
    over = raw.get("over_channels", "sum")
    if over not in OVER_CHANNELS:
        chk.bad("tune.over_channels", over, " | ".join(f'"{c}"' for c in OVER_CHANNELS)
                + ": the channels' costs added, or their largest")
    t["over_channels"] = over
    t["bounds"] = _bounds(chk, raw.get("bounds", {}), order)
    for name in ("noise_seeds", "noise_quantile"):
        t.pop(name, None)
    if len(chk.problems) > before:
        return None
    return ChannelsTuneSpec(**t)
