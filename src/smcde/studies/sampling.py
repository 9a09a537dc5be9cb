"""Distributions for robustness studies: ``b=uniform(15,30)``, ``u_max=normal(0.43,0.02)``.

Used by ``smcde montecarlo --vary`` and by the sampled plants of ``[tune.vary]``.
Short names map to batch keys (``b`` -> ``plant.b``, ``eta`` -> ``controller.eta``);
dotted keys are accepted as they are. Vector keys (``m``, ``x0``) draw every
component independently from the same distribution.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..engine.variants import VARIABLE_KEYS
from ..errors import ScenarioError
from ..runtime.arguments import SCENARIO, instance
from ..runtime.arguments import text as text_arg
from ..scenario.rules import suggest_then
from ..scenario.spec import Scenario

__all__ = ["Distribution", "parse_vary", "SHORT_NAMES", "sample_variants", "check_distinct"]

#: ``--vary`` short names: the last part of every batch key but ``controller.c``, which is
#: not drawn at all (independent draws of its components would rarely stay Hurwitz)
SHORT_NAMES = {key.rsplit(".", 1)[1]: key for key in VARIABLE_KEYS if key != "controller.c"}
_KINDS = {"uniform": 2, "normal": 2, "loguniform": 2}
_PATTERN = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*=\s*([a-z]+)\s*\(([^()]*)\)\s*$")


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
    match = _PATTERN.match(text)
    if not match:
        raise ScenarioError(f"{source} {text!r}: expected KEY=uniform(lo, hi), "
                            "KEY=normal(mean, std) or KEY=loguniform(lo, hi)")
    name, kind, raw_args = match.groups()
    params = sorted(scenario.plant.params) if scenario is not None else []
    if name in params and name not in SHORT_NAMES:
        key = f"plant.params.{name}"
    else:
        key = SHORT_NAMES.get(name, name)
    model = key.startswith(("plant.params.", "controller.params."))
    if model and scenario is not None and key.split(".", 2)[2] not in params:
        raise ScenarioError(f"{source} {text!r}: {key.split('.', 2)[2]!r} is not a parameter "
                            f"of plant.f" + suggest_then(key.split(".", 2)[2], params,
                                                         "parameters: " + ", ".join(params)))
    if not model and (key not in VARIABLE_KEYS or key == "controller.c"):
        known = sorted(SHORT_NAMES) + params
        raise ScenarioError(f"{source} {text!r}: {name!r} cannot be varied"
                            f"{suggest_then(name, known, 'keys: ' + ', '.join(known))}")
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


def check_distinct(distributions: list[Distribution], source: str = "distributions") -> None:
    """Refuse a key given more than once (``source`` names where they came from)."""
    keys = [d.key for d in distributions]
    dupes = {k for k in keys if keys.count(k) > 1}
    if dupes:
        raise ScenarioError(f"{source}: {', '.join(sorted(dupes))} given more than once")


def sample_variants(distributions: list[Distribution], size: int, order: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Draw ``size`` variants, one distribution after the other from one generator."""
    check_distinct(distributions)
    return {d.key: d.sample(rng, size, order) for d in distributions}
