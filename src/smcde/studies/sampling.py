"""Distributions for robustness studies: ``b=uniform(15,30)``, ``u_max=normal(0.43,0.02)``.

Used by ``smcde montecarlo --vary`` and by the sampled plants of ``[tune.vary]``.
Short names map to batch keys (``b`` -> ``plant.b``, ``eta`` -> ``controller.eta``);
dotted keys are accepted as they are. Vector keys (``m``, ``x0``) draw every
component independently from the same distribution. ``KEY1,KEY2=mvnormal([..], [[..]])``
draws scalar keys together from a joint normal (:mod:`smcde.studies.joint`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..engine.inputs import CHANNEL_KEYS, VECTOR_KEYS
from ..engine.variants import VARIABLE_KEYS
from ..errors import ScenarioError
from ..runtime.arguments import SCENARIO, instance
from ..runtime.arguments import text as text_arg
from ..scenario.compiled import numpy_function
from ..scenario.rules import suggest_then
from ..scenario.spec import Scenario
from .joint import JointNormal, correlation, parse_joint

__all__ = ["Distribution", "JointNormal", "parse_vary", "SHORT_NAMES", "sample_variants",
           "check_distinct", "fingerprint", "correlations", "derived_columns"]

#: ``--vary`` short names: the last part of every batch key but ``controller.c``, which is
#: not drawn at all (independent draws of its components would rarely stay Hurwitz)
SHORT_NAMES = {key.rsplit(".", 1)[1]: key for key in VARIABLE_KEYS if key != "controller.c"}
_KINDS = {"uniform": 2, "normal": 2, "loguniform": 2}
_PATTERN = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*=\s*([a-z]+)\s*\(([^()]*)\)\s*$")
_JOINT = re.compile(r"^\s*([A-Za-z_][\w.]*(?:\s*,\s*[A-Za-z_][\w.]*)*)\s*=\s*mvnormal\s*"
                    r"\(([^()]*)\)\s*$")


@dataclass(frozen=True)
class Distribution:
    """One varied key and its distribution.

    Attributes
    ----------
    key : str
        Batch key (see :data:`smcde.engine.variants.VARIABLE_KEYS`).
    kind : str
        ``uniform(lo, hi)``, ``normal(mean, std)`` or ``loguniform(lo, hi)``.
    args : tuple of float
    """

    key: str
    kind: str
    args: tuple[float, float]

    def __post_init__(self) -> None:
        """A distribution made directly is checked as :func:`parse_vary` checks its text."""
        where = f"Distribution({self.key!r}, {self.kind!r}, {self.args!r})"
        model = isinstance(self.key, str) and \
            self.key.startswith(("plant.params.", "controller.params."))
        if not model and (self.key not in VARIABLE_KEYS or self.key == "controller.c"):
            raise ScenarioError(f"{where}: {self.key!r} is not a key that can be varied")
        if self.kind not in _KINDS:
            raise ScenarioError(f"{where}: expected kind uniform, normal or loguniform")
        if not isinstance(self.args, tuple) or len(self.args) != 2 or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) for v in self.args):
            raise ScenarioError(f"{where}: expected args = (a, b), two numbers")
        reason = _args_problem(self.kind, self.args)
        if reason:
            raise ScenarioError(f"{where}: {reason}")

    def sample(self, rng: np.random.Generator, size: int, order: int) -> np.ndarray:
        """Draw ``size`` rows ((size, order) for vector keys)."""
        shape = (size, order) if self.key in ("controller.m", "plant.x0") else (size,)
        a, b = self.args
        if self.kind == "uniform":
            return rng.uniform(a, b, size=shape)
        if self.kind == "normal":
            return rng.normal(a, b, size=shape)
        return np.exp(rng.uniform(np.log(a), np.log(b), size=shape))

    def __str__(self) -> str:
        return f"{self.key}={self.kind}({self.args[0]:g}, {self.args[1]:g})"


def parse_vary(text: str, *, source: str = "vary", scenario=None) -> Distribution:
    """Parse ``KEY=KIND(a, b)``.

    KEY is a batch key (:data:`smcde.engine.variants.VARIABLE_KEYS`), a short name of
    one (``b``, ``eta``, ...), ``plant.params.NAME`` / ``controller.params.NAME``, or,
    with ``scenario``, the bare name of one of its ``[plant.params]`` (the true plant's
    parameter; the controller's f-hat keeps its value).

    Raises
    ------
    ScenarioError
        Naming the text and what was expected.

    Examples
    --------
    >>> str(parse_vary("b=uniform(15, 30)"))
    'plant.b=uniform(15, 30)'
    >>> str(parse_vary("plant.params.beta=normal(0.5, 0.1)"))
    'plant.params.beta=normal(0.5, 0.1)'
    """
    text_arg("text", text)
    text_arg("source", source)
    instance("scenario", scenario, Scenario, what=SCENARIO, none=True)
    params = sorted(scenario.plant.params) if scenario is not None else None
    joint = _JOINT.match(text)
    if joint:
        joint_normal = parse_joint(text, joint.group(1), joint.group(2), source=source,
                                   key_of=lambda name: _key(name, text, source, params,
                                                            scalar=True))
        if "plant.b" in joint_normal.keys and scenario is not None and \
                scenario.plant.b_expression:
            raise ScenarioError(f"{source} {text!r}: plant.b = "
                                f"{scenario.plant.b_expression!r} follows [plant.params]; "
                                "vary the parameters it depends on")
        return joint_normal
    match = _PATTERN.match(text)
    if not match:
        raise ScenarioError(f"{source} {text!r}: expected KEY=uniform(lo, hi), "
                            "KEY=normal(mean, std), KEY=loguniform(lo, hi) or "
                            "KEY1,KEY2=mvnormal([means], [[covariance rows]])")
    name, kind, raw_args = match.groups()
    key = _key(name, text, source, params)
    if key == "plant.b" and scenario is not None and scenario.plant.b_expression:
        raise ScenarioError(f"{source} {text!r}: plant.b = {scenario.plant.b_expression!r} "
                            "follows [plant.params]; vary the parameters it depends on")
    if kind not in _KINDS:
        raise ScenarioError(f"{source} {text!r}: unknown distribution {kind!r}"
                            + suggest_then(kind, _KINDS, "expected uniform, normal or loguniform"))
    try:
        args = tuple(float(v) for v in raw_args.split(","))
    except ValueError:
        raise ScenarioError(f"{source} {text!r}: the arguments must be numbers") from None
    reason = "" if len(args) == 2 else f"{kind} takes two finite numbers"
    reason = reason or _args_problem(kind, args)
    if reason:
        raise ScenarioError(f"{source} {text!r}: {reason}")
    return Distribution(key=key, kind=kind, args=args)


def _key(name: str, text: str, source: str, params: list[str] | None, *,
         scalar: bool = False) -> str:
    """The batch key a ``--vary`` name stands for (a short name, a parameter, a dotted key);
    ``params`` None: no scenario to check parameter names against."""
    checked, params = params is not None, params or []
    if name in params and name not in SHORT_NAMES:
        key = f"plant.params.{name}"
    else:
        key = SHORT_NAMES.get(name, name)
    model = key.startswith(("plant.params.", "controller.params."))
    if model and checked and key.split(".", 2)[2] not in params:
        raise ScenarioError(f"{source} {text!r}: {key.split('.', 2)[2]!r} is not a parameter "
                            f"of plant.f" + suggest_then(key.split(".", 2)[2], params,
                                                         "parameters: " + ", ".join(params)))
    if not model and (key not in VARIABLE_KEYS or key == "controller.c"):
        known = sorted(SHORT_NAMES) + params
        raise ScenarioError(f"{source} {text!r}: {name!r} cannot be varied"
                            f"{suggest_then(name, known, 'keys: ' + ', '.join(known))}")
    if scalar and key in (*VECTOR_KEYS, *CHANNEL_KEYS):
        raise ScenarioError(f"{source} {text!r}: {key} has one value per component or "
                            "channel; mvnormal draws scalar keys")
    return key


def _args_problem(kind: str, args: tuple[float, float]) -> str:
    """What is wrong with the two arguments of a distribution ("" if nothing)."""
    lo, hi = args
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{kind} takes two finite numbers"
    if kind in ("uniform", "loguniform") and not lo < hi:
        return "expected lo < hi"
    if kind == "loguniform" and lo <= 0:
        return "loguniform needs 0 < lo < hi"
    if kind == "normal" and hi < 0:
        return "the standard deviation must be >= 0"
    return ""


def check_distinct(distributions: list[Distribution | JointNormal],
                   source: str = "distributions") -> None:
    """Refuse a key given more than once (``source`` names where they came from)."""
    keys = [k for d in distributions for k in _keys(d)]
    dupes = {k for k in keys if keys.count(k) > 1}
    if dupes:
        raise ScenarioError(f"{source}: {', '.join(sorted(dupes))} given more than once")


def _keys(d: Distribution | JointNormal) -> tuple[str, ...]:
    return d.keys if isinstance(d, JointNormal) else (d.key,)


def sample_variants(distributions: list[Distribution | JointNormal], size: int, order: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Draw ``size`` variants, one distribution after the other from one generator."""
    check_distinct(distributions)
    out: dict[str, np.ndarray] = {}
    for d in distributions:
        out.update(d.sample(rng, size) if isinstance(d, JointNormal) else
                   {d.key: d.sample(rng, size, order)})
    return out


def fingerprint(distributions: list[Distribution | JointNormal]) -> list:
    """The distributions as JSON, for a checkpoint's fingerprint."""
    return [d.spec() if isinstance(d, JointNormal) else [d.key, d.kind, list(d.args)]
            for d in distributions]


def correlations(distributions: list[Distribution | JointNormal],
                 variants: dict[str, np.ndarray]) -> list[dict]:
    """For each joint normal: its keys, the requested correlation matrix and the sample
    correlation matrix of the drawn values (None where a variance is 0)."""
    out = []
    for d in distributions:
        if isinstance(d, JointNormal):
            drawn = np.column_stack([variants[k] for k in d.keys])
            sample = correlation(np.cov(drawn, rowvar=False)) if len(drawn) > 1 else None
            out.append({"keys": list(d.keys), "requested": d.correlation(),
                        "sample": sample, "samples": int(len(drawn))})
    return out


def derived_columns(scenario: Scenario, variants: dict[str, np.ndarray], size: int
                    ) -> dict[str, np.ndarray]:
    """The ``[montecarlo.derived]`` keys of each sample, from its drawn parameters.

    A name in an expression is ``plant.params.NAME`` of the sample where that key was
    drawn, else the scenario's value.

    Raises
    ------
    ScenarioError
        A derived key that is also drawn, or a sample where an expression is not finite.
    """
    out = {}
    for target, text in scenario.montecarlo.derived.items():
        key = f"montecarlo.derived.{target}"
        if target in variants:
            raise ScenarioError(f"{key}: {target} is also drawn (--vary); draw it or derive "
                                "it, not both")
        expr = scenario.parsed[key].expr
        names = sorted(s.name for s in expr.free_symbols)
        columns = [np.broadcast_to(np.asarray(variants.get(f"plant.params.{n}",
                                                           scenario.plant.params[n]),
                                              dtype=float), (size,)) for n in names]
        with np.errstate(all="ignore"):
            values = np.array(np.broadcast_to(numpy_function(
                expr, tuple(sp.Symbol(n, real=True) for n in names))(*columns), (size,)),
                dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            shown = ", ".join(f"{n} = {c[bad[0]]:g}" for n, c in zip(names, columns))
            raise ScenarioError(f"{key} = {text!r} is {values[bad[0]]} at samples "
                                f"{bad[:5].tolist()} (sample {bad[0]}: {shown}); expected "
                                "finite numbers")
        out[target] = values
    return out
