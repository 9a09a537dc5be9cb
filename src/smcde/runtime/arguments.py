"""The one check of a public function's arguments.

Each public function (those :mod:`smcde` and its subpackages export) checks what it
is given here, once, at its boundary: the type, and for numbers the range. A wrong
argument is an :class:`~smcde.errors.ArgumentError`, one line naming the argument,
its value and what was expected, never a raw ``AttributeError`` from deep inside:

>>> from smcde.runtime.arguments import integer
>>> integer("samples", -5, minimum=1)
Traceback (most recent call last):
    ...
smcde.errors.ArgumentError: samples = -5: expected an integer >= 1

Booleans are not integers here (``samples=True`` is refused), complex numbers are
not real numbers, and a string is not a sequence of names. This is the one place
that turns a caller's object into a number or a path: whatever a user-defined
``__float__``, ``__index__``, ``__lt__``, ``__fspath__`` or ``__array__`` raises
becomes the same one-line error naming the argument (never the caller's exception
from deep inside).
"""

from __future__ import annotations

import math
import numbers
import operator
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ArgumentError

#: how the common arguments are named in messages
SCENARIO = "a Scenario (smcde.load_scenario)"
SCENARIO_OR_PROBLEM = SCENARIO + " or a Problem (smcde.resolve)"
ESTIMATION = "an EstimationResult (smcde.estimate)"

__all__ = ["SCENARIO", "SCENARIO_OR_PROBLEM", "ESTIMATION", "instance", "integer", "number",
           "text", "path", "mapping", "sequence", "function", "seed", "flag", "real_array",
           "options", "MAX_COUNT"]


def instance(name: str, value: Any, *types: type, what: str, none: bool = False) -> Any:
    """``value`` if it is one of ``types`` (or None when ``none``); ``what`` names them."""
    if (none and value is None) or isinstance(value, types):
        return value
    raise ArgumentError(name, value, what + (" or None" if none else ""))


def _coerced(name: str, value: Any, expected: str, convert: Callable[[Any], Any]) -> Any:
    """``convert(value)``; any exception of the caller's object (its ``__index__``,
    ``__float__``, ``__fspath__``, ...) is the one-line ArgumentError instead."""
    try:
        return convert(value)
    except ArgumentError:
        raise
    except Exception:  # noqa: BLE001 - whatever a user's method raises, one line
        raise ArgumentError(name, value, expected) from None


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None,
            none: bool = False) -> int | None:
    """``value`` as an int (not a bool, not 2.7) within [minimum, maximum]."""
    if none and value is None:
        return None
    bounds = (f" >= {minimum}" if maximum is None else f" in [{minimum}, {maximum}]") \
        if minimum is not None else (f" <= {maximum}" if maximum is not None else "")
    expected = f"an integer{bounds}" + (" or None" if none else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ArgumentError(name, value, expected)
    out = _coerced(name, value, expected, lambda v: int(operator.index(v)))
    if (minimum is not None and out < minimum) or \
            (maximum is not None and out > maximum):
        raise ArgumentError(name, value, expected)
    return out


def number(name: str, value: Any, *, minimum: float | None = None, positive: bool = False,
           none: bool = False) -> float | None:
    """``value`` as a finite real float (ints accepted; bools, complex and NaN not)."""
    if none and value is None:
        return None
    expected = "a finite real number" + (" > 0" if positive else "") + \
        (f" >= {minimum:g}" if minimum is not None else "") + (" or None" if none else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ArgumentError(name, value, expected)
    out = _coerced(name, value, expected, lambda v: float.__float__(float(v)))  # Overflow..
    if not math.isfinite(out) or (positive and out <= 0) or \
            (minimum is not None and out < minimum):
        raise ArgumentError(name, value, expected)
    return out


def text(name: str, value: Any, *, none: bool = False) -> str | None:
    """``value`` if it is a str."""
    return instance(name, value, str, what="a string", none=none)


def path(name: str, value: Any, *, none: bool = False) -> str | None:
    """``value`` (a str or a path, ``os.PathLike``, without NUL characters) as a str."""
    what = "a path (str or pathlib.Path)"
    instance(name, value, str, os.PathLike, what=what, none=none)
    if value is None:
        return None
    text = _coerced(name, value, what, os.fspath)
    if not isinstance(text, str):
        raise ArgumentError(name, value, what + " naming a str path, not bytes")
    if "\x00" in text:
        raise ArgumentError(name, value, "a path without NUL characters")
    return text  # the caller's object is not asked again


def mapping(name: str, value: Any, *, what: str = "a mapping of str keys") -> Mapping:
    """``value`` if it is a mapping whose keys are all strings."""
    if not isinstance(value, Mapping):
        raise ArgumentError(name, value, what)
    bad = next((k for k in value if not isinstance(k, str)), None)
    if bad is not None:
        raise ArgumentError(f"a key of {name}", bad, "a str")
    return value


def sequence(name: str, value: Any, *types: type, what: str, none: bool = False
             ) -> tuple | None:
    """``value`` as a tuple of items of ``types`` (a list or tuple; a str is refused)."""
    if none and value is None:
        return None
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
        raise ArgumentError(name, value, f"a list of {what}")
    for i, item in enumerate(value):
        instance(f"{name}[{i}]", item, *types, what=what)
    return tuple(value)


def function(name: str, value: Any, *, none: bool = True) -> Callable | None:
    """``value`` if it can be called (or None)."""
    if (none and value is None) or callable(value):
        return value
    raise ArgumentError(name, value, "a callable" + (" or None" if none else ""))


def seed(name: str, value: Any, *, generator: bool = True) -> Any:
    """A seed for :func:`numpy.random.default_rng`: None, an integer >= 0, or (when
    ``generator``) a ``numpy.random.Generator``."""
    if generator and (value is None or isinstance(value, np.random.Generator)):
        return value
    what = "an integer >= 0" + (", a numpy.random.Generator or None" if generator else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ArgumentError(name, value, what)
    out = _coerced(name, value, what, lambda v: int(operator.index(v)))
    if out < 0:
        raise ArgumentError(name, value, what)
    return out


def flag(name: str, value: Any) -> bool:
    """``value`` if it is a bool."""
    return instance(name, value, bool, np.bool_, what="True or False")


def real_array(name: str, value: Any, *, finite: bool = False) -> np.ndarray:
    """``value`` as a float array: real numbers only (no complex, bool, text or None;
    with ``finite``, no NaN or inf either)."""
    if isinstance(value, (str, bytes, Mapping)):
        raise ArgumentError(name, value, "real numbers")
    raw = _coerced(name, value, "real numbers (a regular array)", np.asarray)  # ragged, ...
    if raw.dtype.kind not in "iuf":
        kind = {"c": "complex numbers", "b": "booleans"}.get(raw.dtype.kind)
        raise ArgumentError(name, value, "real numbers" + (f", not {kind}" if kind else ""))
    out = _coerced(name, value, "real numbers within the float range",
                   lambda v: raw.astype(float))
    if finite and not np.isfinite(out).all():
        raise ArgumentError(name, value, "finite real numbers (no NaN or inf)")
    return out


#: The largest count (samples, repeats, workers, chunk size) an argument may hold: far
#: beyond any run (each is checked against the memory and time limits too), and exact as
#: a float, so the predictions never overflow.
MAX_COUNT = 10**12

#: The options several public functions share, each checked one way wherever it appears.
_OPTIONS: dict[str, Callable[[str, Any], Any]] = {
    "workers": lambda name, v: integer(name, v, minimum=1, maximum=MAX_COUNT, none=True),
    "chunk_size": lambda name, v: integer(name, v, minimum=1, maximum=MAX_COUNT),
    "samples": lambda name, v: integer(name, v, minimum=1, maximum=MAX_COUNT),
    "repeats": lambda name, v: integer(name, v, minimum=1, maximum=MAX_COUNT, none=True),
    "progress": function,
    "resume": flag,
    "checkpoint_dir": lambda name, v: path(name, v, none=True),
    "rng": seed,
}


def options(**values: Any) -> None:
    """Check the shared options by name: ``options(workers=workers, progress=progress)``.

    ``rng`` is any seed of :func:`numpy.random.default_rng` (None, an integer >= 0, a
    Generator); a study that records its seed checks ``seed(name, rng, generator=False)``.
    """
    for name, value in values.items():
        _OPTIONS[name](name, value)
