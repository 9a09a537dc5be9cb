"""``[controller]`` keys: the surface, the law (Eq. 14 or super-twisting), the compensation.

The law and the compensation are chosen by name; their gains are scenario keys. A
gain left out is defaulted when the scenario is resolved (it may depend on the
disturbance bound D, :mod:`smcde.control.laws`), so the spec holds ``None`` for it.
Keys of another law or compensation are kept and not used, so one scenario can be
run with every law and compensation (``smcde compensation``).
"""

from __future__ import annotations

from typing import Any

from ..errors import Finding
from .checker import Checker
from .codes import (
    GAIN_KEYS,
    OBSERVER_CHOICES,
    OBSERVER_GAINS,
    Compensation,
    Discretization,
    DisturbanceEstimate,
    Law,
    Observer,
    Switching,
    allowed_compensations,
)
from .rules import default_c, suggest, surface_problem

__all__ = ["CONTROLLER_KEYS", "SWITCHING", "LAWS", "COMPENSATIONS", "DISCRETIZATIONS",
           "controller_section", "observer_rules"]

#: ``controller.switching`` values (:class:`~smcde.scenario.codes.Switching`)
SWITCHING = Switching.keys()
#: ``controller.law``: Eq. 14 of the paper, or Levant's super-twisting algorithm.
LAWS = Law.keys()
#: ``controller.compensation`` allowed for each law
COMPENSATIONS = {law.key: allowed_compensations(law) for law in Law}
#: ``controller.discretization`` values (:class:`~smcde.scenario.codes.Discretization`)
DISCRETIZATIONS = Discretization.keys()
#: ``controller.disturbance_estimate`` values (:class:`~smcde.scenario.codes.DisturbanceEstimate`)
DISTURBANCE_ESTIMATES = DisturbanceEstimate.keys()
#: optional gains: ``None`` in the spec means "default it at resolution"
CONTROLLER_KEYS = ("c", "eta", "k", "m", "switching", "boundary_layer", "b_hat", "law",
                   "compensation", *GAIN_KEYS, "observer", *OBSERVER_GAINS,
                   "observer_disturbance_order", "disturbance_feedforward", "params",
                   "discretization", "disturbance_estimate", "disturbance_estimate_gain")


def _choice(chk: Checker, key: str, value: Any, choices: tuple[str, ...], why: str = ""
            ) -> str | None:
    if value in choices:
        return value
    chk.bad(key, value, " | ".join(f'"{c}"' for c in choices) + why
            + (suggest(value, choices) if isinstance(value, str) else ""))
    return None


def controller_section(chk: Checker, raw: dict[str, Any], n: int | None, b: float | None
                       ) -> dict[str, Any]:
    """The values of ``[controller]`` (``params`` is read elsewhere).

    ``n`` is None when ``plant.order`` is invalid: lengths are then not checked.
    """
    c: dict[str, Any] = {}
    c["c"] = chk.vector("controller.c", raw["c"], n, lambda v: v > 0, "positive numbers") \
        if "c" in raw else default_c(n or 1)
    if c["c"] is not None and surface_problem(c["c"]):
        chk.problems.append(Finding("controller.c", surface_problem(c["c"])))
    if "auxiliary" in raw:
        chk.problems.append(Finding("controller.auxiliary", "was replaced by "
                                    "controller.compensation: write compensation = \"paper\" "
                                    "for auxiliary = true, compensation = \"none\" for false"))
    law = c["law"] = _choice(chk, "controller.law", raw.get("law", "smc"), LAWS)
    # super-twisting's integral w winds up in a saturated transient; clamping stops that
    # and measured no worse than "none" after large initial errors (README, Compensation)
    comp = raw.get("compensation", "clamping" if law == "super-twisting" else "paper")
    allowed = COMPENSATIONS.get(law or "super-twisting", COMPENSATIONS["super-twisting"])
    c["compensation"] = _choice(chk, "controller.compensation", comp, allowed,
                                f' (for law = "{law}")' if law else "")
    if "eta" in raw:
        c["eta"] = chk.ruled("controller.eta", raw["eta"])
    elif law == "smc":
        chk.problems.append(Finding("controller.eta", "is required (the switching gain of "
                                    "Eq. 14, eta >= D; law = \"smc\")"))
        c["eta"] = None
    else:  # not used by super-twisting
        c["eta"] = 0.0
    c["k"] = chk.ruled("controller.k", raw.get("k", 0.0))
    c["m"] = chk.vector("controller.m", raw["m"], n, lambda v: v > 0, "positive numbers") \
        if "m" in raw else tuple(5.0 for _ in range(n or 1))
    c["switching"] = _choice(chk, "controller.switching", raw.get("switching", "sign"),
                             SWITCHING)
    c["discretization"] = _choice(chk, "controller.discretization",
                                  raw.get("discretization", "explicit"), DISCRETIZATIONS)
    if c["discretization"] == Discretization.IMPLICIT.key and law == Law.SMC.key and \
            c["switching"] == Switching.TANH.key:
        # tanh has no closed-form implicit step (docs/implicit-law.md, section 3)
        chk.problems.append(Finding("controller.discretization", "= \"implicit\" needs "
                                    "controller.switching = \"sign\" or \"sat\" (the "
                                    "implicit tanh layer has no closed form); got "
                                    "switching = \"tanh\""))
    c["disturbance_estimate"] = _choice(chk, "controller.disturbance_estimate",
                                        raw.get("disturbance_estimate", "none"),
                                        DISTURBANCE_ESTIMATES)
    c["disturbance_estimate_gain"] = chk.number(
        "controller.disturbance_estimate_gain", raw.get("disturbance_estimate_gain", 1.0),
        lambda v: 0 < v <= 1, "a number in (0, 1] (the estimate's low-pass gain alpha)")
    if c["disturbance_estimate"] not in (None, DisturbanceEstimate.NONE.key) and \
            c["discretization"] == Discretization.EXPLICIT.key:
        # the estimate is the miss of the implicit law's one-step prediction of s
        chk.problems.append(Finding("controller.disturbance_estimate", f"= "
                                    f"\"{c['disturbance_estimate']}\" needs "
                                    "controller.discretization = \"implicit\" (it corrects "
                                    "the implicit law's one-step prediction of s); got "
                                    "discretization = \"explicit\""))
    c["boundary_layer"] = chk.ruled("controller.boundary_layer", raw.get("boundary_layer", 0.05))
    # left out: a noisy sensor with the Kalman filter widens it (control/noise_layer.py)
    c["boundary_layer_default"] = "boundary_layer" not in raw
    if raw.get("b_hat") == "estimate":
        c["b_hat"] = "estimate"
    elif "b_hat" in raw:
        c["b_hat"] = chk.number("controller.b_hat", raw["b_hat"], lambda v: v != 0,
                                "a finite nonzero number, or \"estimate\"")
    else:
        c["b_hat"] = b
    for name in GAIN_KEYS:
        c[name] = chk.ruled(f"controller.{name}", raw[name]) if name in raw else None
    c["observer"] = _choice(chk, "controller.observer", raw["observer"], OBSERVER_CHOICES) \
        if "observer" in raw else None
    for name in OBSERVER_GAINS:
        per_channel = name == "observer_measurement_noise" and isinstance(raw.get(name), list)
        c[name] = chk.ruled(f"controller.{name}", raw[name]) if name in raw and \
            not per_channel else None
    if isinstance(raw.get("observer_measurement_noise"), list):  # one per measured channel
        c["observer_measurement_noise"] = chk.vector(
            "controller.observer_measurement_noise", raw["observer_measurement_noise"], None,
            lambda v: v > 0, "numbers > 0 (one per measured channel)")
    c["observer_disturbance_order"] = chk.integer(
        "controller.observer_disturbance_order", raw["observer_disturbance_order"], 1, 2) \
        if "observer_disturbance_order" in raw else None
    c["disturbance_feedforward"] = chk.boolean("controller.disturbance_feedforward",
                                               raw["disturbance_feedforward"]) \
        if "disturbance_feedforward" in raw else None
    if c["compensation"] == Compensation.BACK_CALCULATION.key and c["antiwindup_gain"] == 0:
        chk.bad("controller.antiwindup_gain", 0, "a positive number for compensation = "
                "\"back-calculation\" (leave it out for the default "
                "k2 / (|b_hat| (u_max - u_min)))")
    return c


def observer_rules(chk: Checker, controller: dict[str, Any], sensor: dict[str, Any],
                   n: int | None) -> None:
    """``controller.observer`` against ``[sensor]``: "none" needs every state measured;
    a list of ``observer_measurement_noise`` has one value per measured channel."""
    measured = sensor.get("measured")
    noise = controller.get("observer_measurement_noise")
    if isinstance(noise, tuple) and measured is not None and len(noise) != len(measured):
        chk.problems.append(Finding("controller.observer_measurement_noise", f"= "
                                    f"{list(noise)} has {len(noise)} values: expected one "
                                    f"number, or one per measured channel ({len(measured)}: "
                                    f"states {list(measured)})"))
    if controller.get("observer") == Observer.NONE.key and measured is not None and \
            n is not None and measured != tuple(range(1, n + 1)):
        chk.problems.append(Finding("controller.observer", f"= \"none\" uses the measurement "
                                    "as the state, so it needs sensor.measured = \"state\" "
                                    f"(measured: states {list(measured)} of {n}); choose "
                                    "another observer or \"auto\""))
