"""``[estimation]`` and ``[tune]`` keys: the identification experiment, the optimisers,
and the gains ``smcde tune`` varies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..errors import ExpressionError, Finding
from .checker import Checker
from .codes import OBSERVER_GAINS, SUPER_TWISTING_GAINS
from .expressions import parse_expression
from .rules import suggest_then

__all__ = ["EstimationSpec", "ESTIMATION_KEYS", "TUNE_KEYS", "TUNABLE", "SCALAR_TUNABLE", "METHODS",
           "SECOND_HALF", "EXCITATIONS", "FORMULATIONS", "estimation_section", "tune_section"]

METHODS = ("de", "pso", "lstsq")
EXCITATIONS = ("multisine", "prbs")
#: ``estimation.formulation``: auto (the data decide: a t, u, y log is fitted by output
#: error, the experiment and u, Y files by equation error) or one named form.
FORMULATIONS = ("auto", "output-error", "equation-error", "multiple-shooting")
ESTIMATION_KEYS = ("method", "F", "CR", "population", "generations", "seed", "samples",
                   "excitation", "amplitude", "sample_time", "noise", "disturbance",
                   "known_disturbance", "tol", "repeats", "parameters", "formulation",
                   "segment_samples")
TUNE_KEYS = ("population", "generations", "F", "CR", "seed", "weight_ise", "weight_tv",
             "plants", "bounds", "vary", "second_half", "noise_seeds", "noise_quantile",
             "normalise", "ise_scale", "tv_scale")
#: ``tune.second_half``: the tuned gains may not worsen the untuned gains' max |y - y_d|
#: over the second half on any tuned plant ("no-worse", the default), or may ("free")
SECOND_HALF = ("no-worse", "free")
#: gains ``smcde tune`` may vary (``c`` and ``m`` per component, the others one number)
TUNABLE = ("c", "eta", "k", "m", "boundary_layer", *SUPER_TWISTING_GAINS, *OBSERVER_GAINS)
SCALAR_TUNABLE = tuple(name for name in TUNABLE if name not in ("c", "m"))


@dataclass(frozen=True)
class EstimationSpec:
    """``[estimation]``: identification experiment and optimiser (Section 3.2, Eqs. 5-10)."""

    method: str
    F: float
    CR: float
    population: int
    generations: int
    seed: int
    samples: int
    excitation: str
    amplitude: float
    sample_time: float
    noise: float
    disturbance: bool
    known_disturbance: bool
    tol: float
    repeats: int
    parameters: dict[str, tuple[float, float]] = field(default_factory=dict)
    formulation: str = "auto"
    segment_samples: int = 10


def estimation_section(chk: Checker, raw: dict[str, Any], params: dict[str, float],
                parsed: dict[str, Any]) -> dict[str, Any]:
    """``[estimation]``: the identification experiment and the optimiser (Eqs. 5-10)."""
    e: dict[str, Any] = {}
    method = raw.get("method", "de")
    if method not in METHODS:
        chk.bad("estimation.method", method, " | ".join(METHODS))
    e["method"] = method
    e["F"] = chk.number("estimation.F", raw.get("F", 0.7), lambda v: 0 < v <= 2,
                        "a scale factor in (0, 2]")
    e["CR"] = chk.number("estimation.CR", raw.get("CR", 0.6), lambda v: 0 <= v <= 1,
                         "a crossover probability in [0, 1]")
    e["population"] = chk.integer("estimation.population", raw.get("population", 50), 5, 100000)
    e["generations"] = chk.integer("estimation.generations", raw.get("generations", 200), 1,
                                   1000000)
    e["seed"] = chk.integer("estimation.seed", raw.get("seed", 1), 0, 2**63 - 1)
    e["samples"] = chk.integer("estimation.samples", raw.get("samples", 200), 1, 10_000_000)
    exc = raw.get("excitation", "multisine")
    if not isinstance(exc, str):
        chk.bad("estimation.excitation", exc, "multisine, prbs, or an expression of t")
    elif exc not in EXCITATIONS:
        try:
            parsed["estimation.excitation"] = parse_expression(
                exc, key="estimation.excitation", allow_state=False)
        except ExpressionError as err:
            chk.problems.extend(err.problems)
    e["excitation"] = exc
    e["amplitude"] = chk.number("estimation.amplitude", raw.get("amplitude", 0.8),
                                lambda v: 0 < v <= 1,
                                "a fraction of the input range in (0, 1] (of min(u_max, "
                                "-u_min) around 0 when the limits hold 0, else of half the "
                                "range around its midpoint)")
    e["sample_time"] = chk.number("estimation.sample_time", raw.get("sample_time", 0.01),
                                  lambda v: v > 0, "a positive number of seconds")
    e["noise"] = chk.number("estimation.noise", raw.get("noise", 0.0), lambda v: v >= 0,
                            "a standard deviation >= 0")
    e["disturbance"] = chk.boolean("estimation.disturbance", raw.get("disturbance", False))
    e["known_disturbance"] = chk.boolean("estimation.known_disturbance",
                                         raw.get("known_disturbance", False))
    e["tol"] = chk.number("estimation.tol", raw.get("tol", 0.0), lambda v: v >= 0,
                          "a number >= 0 (0: run all generations)")
    e["repeats"] = chk.integer("estimation.repeats", raw.get("repeats", 30), 1, 100000)
    e["parameters"] = _bounds(chk, raw.get("parameters", {}), params)
    formulation = raw.get("formulation", "auto")
    if formulation not in FORMULATIONS:
        chk.bad("estimation.formulation", formulation, " | ".join(FORMULATIONS))
    e["formulation"] = formulation
    e["segment_samples"] = chk.integer("estimation.segment_samples",
                                       raw.get("segment_samples", 10), 1, 10_000_000)
    return e


def _bounds(chk: Checker, raw: Any, params: dict[str, float]) -> dict[str, tuple[float, float]]:
    if not isinstance(raw, dict):
        chk.bad("estimation.parameters", raw, "a table of name = [lower, upper]")
        return {}
    known = ["b", *params]
    out = {}
    for name, value in raw.items():
        key = f"estimation.parameters.{name}"
        if not isinstance(name, str) or name not in known:
            chk.problems.append(Finding(key, "unknown parameter" + suggest_then(
                str(name), known, f"estimable: {', '.join(known)} (b, or a name declared in "
                "[plant.params])")))
            continue
        pair = chk.vector(key, value, 2, expected="finite numbers [lower, upper]")
        if pair is None:
            continue
        lo, hi = pair
        if not lo < hi:
            chk.bad(key, value, "lower < upper")
        elif name == "b" and lo <= 0 <= hi:
            chk.bad(key, value, "bounds that exclude 0 (b != 0), e.g. [1.0, 50.0]")
        else:
            out[name] = (lo, hi)
    return out


def _bound_pair(chk: Checker, key: str, name: str, value: Any) -> tuple[float, float] | None:
    pair = chk.vector(key, value, 2, expected="finite numbers [lower, upper]")
    if pair is None:
        return None
    if not pair[0] < pair[1]:
        chk.bad(key, value, "lower < upper")
    elif name in ("c", "m", "boundary_layer", *OBSERVER_GAINS) and pair[0] <= 0:
        chk.bad(key, value, "a positive lower bound")
    elif pair[0] < 0:
        chk.bad(key, value, "a lower bound >= 0")
    else:
        return pair
    return None


def tune_section(chk: Checker, raw: dict[str, Any], order: int) -> dict[str, Any]:
    """``[tune]``: DE over controller gains (``smcde tune``)."""
    t: dict[str, Any] = {}
    t["population"] = chk.integer("tune.population", raw.get("population", 50), 5, 100000)
    t["generations"] = chk.integer("tune.generations", raw.get("generations", 200), 1, 100000)
    t["F"] = chk.number("tune.F", raw.get("F", 0.7), lambda v: 0 < v <= 2,
                        "a scale factor in (0, 2]")
    t["CR"] = chk.number("tune.CR", raw.get("CR", 0.6), lambda v: 0 <= v <= 1,
                         "a crossover probability in [0, 1]")
    t["seed"] = chk.integer("tune.seed", raw.get("seed", 1), 0, 2**63 - 1)
    # the cost's terms follow the plant's scale unless the user weighs them: with neither
    # weight written, J = w_ise ISE / ISE_0 + w_tv TV / TV_0 (the untuned gains' ISE and
    # TV, or tune.ise_scale / tune.tv_scale), w = 1 and 1, so neither term dominates;
    # weights written keep their meaning, w_ise ISE + w_tv TV (defaults 1 and 1e-4)
    weighed = "weight_ise" in raw or "weight_tv" in raw
    t["normalise"] = chk.boolean("tune.normalise", raw.get("normalise", not weighed))
    normalise = t["normalise"] is not False
    t["weight_ise"] = chk.number("tune.weight_ise", raw.get("weight_ise", 1.0),
                                 lambda v: v >= 0, "a weight >= 0")
    t["weight_tv"] = chk.number("tune.weight_tv", raw.get("weight_tv",
                                                          1.0 if normalise else 1e-4),
                                lambda v: v >= 0, "a weight >= 0")
    for key in ("ise_scale", "tv_scale"):
        t[key] = None
        if key in raw:
            t[key] = chk.number(f"tune.{key}", raw[key], lambda v: 0 < v < float("inf"),
                                "a positive finite number (the untuned gains' "
                                + ("ISE" if key == "ise_scale" else "TV(u)") + ")")
            if t["normalise"] is False:
                chk.problems.append(Finding(
                    f"tune.{key}", f"= {raw[key]!r} needs tune.normalise = true (it is false, "
                    "or a weight is written, which makes it false): the scale divides a "
                    "term of the normalised cost only"))
    t["plants"] = chk.integer("tune.plants", raw.get("plants", 0), 0, 100000)
    second_half = raw.get("second_half", "no-worse")
    if second_half in SECOND_HALF:
        t["second_half"] = second_half
    else:
        chk.bad("tune.second_half", second_half, " | ".join(f'"{c}"' for c in SECOND_HALF)
                + ": whether the tuned gains may worsen the untuned max |y - y_d| over the "
                "second half")
        t["second_half"] = None
    # common random numbers: every candidate runs on noise streams sensor.stream + s,
    # s = 0 .. noise_seeds - 1 (the same for every candidate and plant), so DE compares
    # gains, not noise; the cost per plant is the mean over the streams, or their
    # noise_quantile (a candidate that diverges on any stream costs +inf either way)
    t["noise_seeds"] = chk.integer("tune.noise_seeds", raw.get("noise_seeds", 1), 1, 10000)
    quantile = raw.get("noise_quantile")
    t["noise_quantile"] = None
    if quantile is not None:
        t["noise_quantile"] = chk.number(
            "tune.noise_quantile", quantile, lambda v: 0 <= v <= 1,
            "a quantile in [0, 1] of the cost over the noise seeds (absent: their mean)")
        seeds = t["noise_seeds"]
        if isinstance(seeds, int) and seeds < 2 and t["noise_quantile"] is not None:
            chk.problems.append(Finding(
                "tune.noise_quantile", f"= {quantile!r} needs tune.noise_seeds >= 2 (it is "
                f"{seeds}): a quantile of one cost is that cost; set tune.noise_seeds, e.g. 8"))
    bounds = raw.get("bounds", {})
    t["bounds"] = {}
    if not isinstance(bounds, dict):
        chk.bad("tune.bounds", bounds, "a table of gain = [lower, upper]")
        bounds = {}
    for name, value in bounds.items():
        key = f"tune.bounds.{name}"
        if name not in TUNABLE:
            chk.problems.append(Finding(key, "not a tunable gain" + suggest_then(
                name, TUNABLE, f"tunable: {', '.join(TUNABLE)}")))
            continue
        if name in ("c", "m") and isinstance(value, list) and value and \
                all(isinstance(v, list) for v in value):
            count = (order - 1 if name == "c" else order) if order else len(value)
            if len(value) != count:
                chk.bad(key, value, f"one [lower, upper] pair for every {name} (shared), or "
                        f"{count} pairs, one per {'c_1..c_{n-1}' if name == 'c' else 'm_i'}")
                continue
            pairs = [_bound_pair(chk, f"{key}[{i}]", name, v) for i, v in enumerate(value)]
            if all(p is not None for p in pairs):
                t["bounds"][name] = tuple(pairs)
            continue
        pair = _bound_pair(chk, key, name, value)
        if pair is not None:
            t["bounds"][name] = pair
    vary = raw.get("vary", {})
    if not isinstance(vary, dict) or not all(isinstance(v, str) for v in vary.values()):
        chk.bad("tune.vary", vary, 'a table of key = "uniform(lo, hi)" strings')
        vary = {}
    t["vary"] = dict(vary)
    if t["vary"] and not t["plants"]:
        chk.problems.append(Finding("tune.plants", "is 0 but [tune.vary] is given: set the "
                                    "number of sampled plants to average over"))
    return t
