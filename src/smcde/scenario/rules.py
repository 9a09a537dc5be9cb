"""The value rules of the scenario keys, written once and vectorised.

The schema (:mod:`smcde.scenario.schema`) checks one scenario with these rules,
and a batch (:func:`smcde.simulate_batch`) checks every row of its variants with
the same rules, so a value a scenario file refuses is refused in a batch too, with
the same expectation in the message.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MAX_STEPS", "RULES", "suggest", "suggest_then", "default_c", "hurwitz_rows",
           "surface_problem", "follows_u_max", "limits_problem"]


#: Most integration steps (samples x RK4 steps) a run may take, to bound memory.
MAX_STEPS = 20_000_000


def _all_true(a: np.ndarray) -> np.ndarray:
    return np.ones(a.shape[:1], dtype=bool)


def hurwitz_rows(c: ArrayLike) -> NDArray[np.bool_]:
    """Per row of c (B, n): positive, c_n = 1, and c_n s^(n-1) + ... + c_1 Hurwitz (Eq. 2).

    Examples
    --------
    >>> hurwitz_rows([[10.0, 1.0], [-1.0, 1.0]]).tolist()
    [True, False]
    """
    c = np.atleast_2d(np.asarray(c, dtype=float))
    ok = np.all(c > 0, axis=1) & (c[:, -1] == 1.0)
    n = c.shape[1]
    if n > 1:
        companion = np.zeros((len(c), n - 1, n - 1))
        companion[:, 0, :] = -c[:, -2::-1]
        companion[:, np.arange(1, n - 1), np.arange(n - 2)] = 1.0
        ok &= np.all(np.linalg.eigvals(companion).real < 0, axis=1)
    return ok


def surface_problem(c: tuple[float, ...]) -> str | None:
    """Why ``controller.c`` is not a valid surface (Eq. 2), or None.

    The roots are those of c_n s^(n-1) + ... + c_1; c_n must be 1 (the paper sets
    it so to simplify Eq. 13).
    """
    if not c:
        return "= [] is invalid: expected the coefficients c_1..c_n, c_n = 1"
    if c[-1] != 1.0:
        return (f"= {list(c)} is invalid: the last coefficient c_n must be 1 (the paper "
                "sets c_n = 1)")
    if len(c) < 2 or hurwitz_rows([c])[0]:
        return None
    roots = np.roots(c[::-1])
    shown = ", ".join(f"{complex(r):.4g}".strip("()").replace("+0j", "") for r in roots)
    return (f"= {list(c)} is not Hurwitz: roots {shown}; every root of "
            "c_n s^(n-1) + ... + c_1 must have a negative real part")


#: key -> (predicate over an array of values, what a scenario value must be, what the
#: rows of a batch column must be). Vector keys take rows (B, n) and give one verdict
#: per row. The predicate is the rule; the two texts only word it for each place.
RULES: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str, str]] = {
    "plant.b": (lambda a: a != 0, "a finite nonzero number (b != 0)", "nonzero"),
    "controller.b_hat": (lambda a: a != 0, "a finite nonzero number", "nonzero"),
    # any interval u_min < u_max: zero inside it or not (thrust, a heater, a pump); the
    # order of the two is a rule across keys (limits_problem)
    "plant.u_max": (_all_true, "a finite number", "finite"),
    "plant.u_min": (_all_true, "a finite number below plant.u_max", "finite"),
    "controller.eta": (lambda a: a >= 0, "a number >= 0", ">= 0"),
    "controller.k": (lambda a: a >= 0, "a number >= 0", ">= 0"),
    "controller.boundary_layer": (lambda a: a > 0, "a positive number (phi)", "positive"),
    "controller.k1": (lambda a: a >= 0, "a number >= 0", ">= 0"),
    "controller.k2": (lambda a: a >= 0, "a number >= 0", ">= 0"),
    "controller.antiwindup_gain": (lambda a: a >= 0, "a number >= 0 (1/s)", ">= 0"),
    "controller.deadzone": (lambda a: a >= 0, "a number >= 0 (units of u)", ">= 0"),
    "controller.aux_gain": (lambda a: a > 0, "a positive number (1/s)", "positive"),
    "controller.aux_threshold": (lambda a: a > 0, "a positive number (units of s)",
                                 "positive"),
    "plant.disturbance_bound": (lambda a: a >= 0, "a number >= 0", ">= 0"),
    "plant.disturbance_scale": (_all_true, "a finite number", "any number"),
    "controller.m": (lambda a: np.all(a > 0, axis=1), "positive numbers",
                     "positive in every column"),
    "controller.c": (hurwitz_rows, "positive numbers with c_n = 1, Hurwitz",
                     "positive, c_n = 1 and Hurwitz"),
    "plant.x0": (_all_true, "finite numbers", "finite"),
    **{f"controller.{name}": (lambda a: a > 0, "a number > 0", "positive")
       for name in ("observer_epsilon", "observer_lipschitz", "observer_process_noise",
                    "observer_measurement_noise")},
    # channel keys take rows (B, m), one value per measured channel
    "sensor.noise_std": (lambda a: np.all(a >= 0, axis=-1), "numbers >= 0", ">= 0"),
    "sensor.quantization": (lambda a: np.all(a >= 0, axis=-1), "numbers >= 0 (0: none)",
                            ">= 0"),
    "sensor.bias": (_all_true, "finite numbers", "finite"),
}


def limits_problem(u_min: float, u_max: float) -> str | None:
    """Why ``[plant.u_min, plant.u_max]`` is not an actuator interval, or None.

    Any interval with u_min < u_max is one, whether it holds zero or not.

    Examples
    --------
    >>> limits_problem(0.0, 0.6) is None
    True
    >>> limits_problem(0.5, 0.2)
    'plant.u_min = 0.5 is not below plant.u_max = 0.2: expected u_min < u_max'
    """
    if u_min < u_max:
        return None
    return (f"plant.u_min = {u_min:g} is not below plant.u_max = {u_max:g}: "
            "expected u_min < u_max")


def follows_u_max(u_min: float, u_max: float) -> bool:
    """True when a symmetric actuator's u_min should follow a new u_max.

    One rule for :meth:`Scenario.with_values` and for batches: an actuator with
    u_min = -u_max stays symmetric when only u_max changes.
    """
    return u_min == -u_max


def suggest(word: str, choices: Iterable[str]) -> str:
    """A ``"; did you mean 'x'?"`` hint for a misspelt key, or ``""``.

    Examples
    --------
    >>> suggest("uMax", ["u_max", "u_min"])
    "; did you mean 'u_max'?"
    """
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def suggest_then(word: str, choices: Iterable[str], rest: str) -> str:
    """The hint of :func:`suggest`, then a sentence ``rest``, punctuated once.

    Examples
    --------
    >>> "unknown key" + suggest_then("uMax", ["u_max"], "known keys: u_max")
    "unknown key; did you mean 'u_max'? (known keys: u_max)"
    >>> "unknown key" + suggest_then("zzz", ["u_max"], "known keys: u_max")
    'unknown key; known keys: u_max'
    """
    choices = list(choices)
    hint = suggest(word, choices)
    return f"{hint} ({rest})" if hint else f"; {rest}"


def default_c(order: int, pole: float = 10.0) -> tuple[float, ...]:
    """Surface coefficients c_1..c_n of (s + pole)^(n-1), ascending, so c_n = 1 (Eq. 2).

    Examples
    --------
    >>> default_c(3)
    (100.0, 20.0, 1.0)
    """
    coeffs = np.poly(np.full(order - 1, -pole)) if order > 1 else np.ones(1)
    return tuple(float(v) for v in coeffs[::-1])
