"""The named choices of ``[controller]`` and their integer codes, written once.

``controller.law``, ``controller.compensation`` and ``controller.switching`` are chosen
by name in a scenario; the compiled controller (:mod:`smcde.control.controller`), the
kernel and the C template branch on the integer code of each name. Both come from
these enumerations: the schema's lists of valid values are their keys, and Numba
compiles a comparison with a member as one with its integer.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Law", "Compensation", "Switching", "Discretization", "DisturbanceEstimate",
           "Observer", "OBSERVER_CHOICES", "ReferenceSource", "CommandLimiter",
           "GAIN_KEYS", "SUPER_TWISTING_GAINS", "OBSERVER_GAINS", "allowed_compensations"]


class _Keyed(IntEnum):
    """An integer code with the scenario's spelling of it (``key``)."""

    @property
    def key(self) -> str:
        """The scenario value, e.g. ``"super-twisting"``."""
        return self.name.lower().replace("_", "-")

    @classmethod
    def of(cls, key: str) -> _Keyed:
        """The member of a scenario value; ValueError naming the valid ones.

        Examples
        --------
        >>> Law.of("super-twisting")
        <Law.SUPER_TWISTING: 1>
        """
        for member in cls:
            if member.key == key:
                return member
        raise ValueError(f"{key!r}: expected one of {', '.join(m.key for m in cls)}")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Every scenario value, in code order."""
        return tuple(m.key for m in cls)


class Law(_Keyed):
    """``controller.law``: Eq. 14 of the paper, or Levant's super-twisting algorithm."""

    SMC = 0
    SUPER_TWISTING = 1


class Compensation(_Keyed):
    """``controller.compensation`` (see :mod:`smcde.control.laws` for the rules)."""

    NONE = 0
    PAPER = 1             #: Eq. 11 driven by b_hat delta_u
    DEADZONE = 2          #: Eq. 11 driven by the deficit beyond a threshold
    CHEN_GE_REN = 3       #: Chen, Ge & Ren (2011), on s
    BACK_CALCULATION = 4  #: super-twisting only
    CLAMPING = 5          #: super-twisting only


class Observer(_Keyed):
    """``controller.observer``: how the controller estimates the states it does not measure
    exactly (:mod:`smcde.control.observers.registry`); ``"auto"`` is resolved to one of these."""

    NONE = 0               #: every state measured and used as measured
    FINITE_DIFFERENCE = 1  #: backward differences of the measured channels
    LEVANT = 2             #: Levant's arbitrary-order robust exact differentiator
    HIGH_GAIN = 3          #: discrete high-gain observer on the model (f-hat, b_hat)
    EXTENDED_KALMAN = 4    #: extended Kalman filter on the model, d as an extra state


#: ``controller.observer`` values: the observers and "auto" (chosen at resolution)
OBSERVER_CHOICES = ("auto", *Observer.keys())


class Switching(_Keyed):
    """``controller.switching``: sign (the paper), sat(s / phi) or tanh(s / phi)."""

    SIGN = 0
    SAT = 1
    TANH = 2


class Discretization(_Keyed):
    """``controller.discretization``: how the sampled law picks its switching term.

    ``explicit`` evaluates Eq. 14 (or super-twisting) at s_k, as the continuous law
    written at the sample; ``implicit`` solves the one-step-ahead inclusion of the
    set-valued law (Acary & Brogliato 2010; Brogliato, Polyakov & Efimov 2020 for
    super-twisting; docs/implicit-law.md), which removes the numerical chattering.
    """

    EXPLICIT = 0
    IMPLICIT = 1


class DisturbanceEstimate(_Keyed):
    """``controller.disturbance_estimate``: what the implicit law adds to its one-step
    prediction of s.

    ``none`` predicts with the model alone; ``one-sample`` adds the model's miss of the
    last sample divided by g, a one-sample-old estimate of the lumped term f - f_hat +
    (b - b_hat) u + d (Acary, Brogliato & Orlov 2012; docs/implicit-law.md, section 6).
    """

    NONE = 0
    ONE_SAMPLE = 1


class ReferenceSource(_Keyed):
    """``reference.source``: where y_d^(0..n) come from (docs/scenarios.md).

    ``expression`` differentiates ``reference.y_d`` symbolically (a table fixed at
    resolution); ``command`` runs the controller's reference filter on a command r
    given at run time (:mod:`smcde.control.reference_filter`).
    """

    EXPRESSION = 0
    COMMAND = 1


class CommandLimiter(_Keyed):
    """How the reference filter shapes the command before its linear part (set by which
    of ``reference.rate_limit`` and ``reference.accel_limit`` are given)."""

    NONE = 0   #: the command drives the linear filter as it is
    RATE = 1   #: a rate limiter on the command
    ACCEL = 2  #: a rate and acceleration limiter (rate unlimited when not given)


#: compensations that act on the super-twisting integral w, so need that law
_INTEGRAL_ONLY = (Compensation.BACK_CALCULATION, Compensation.CLAMPING)

#: the gains of the super-twisting law (``controller.<name>``)
SUPER_TWISTING_GAINS = ("k1", "k2", "antiwindup_gain")
#: the optional gains of the laws and compensators (``controller.<name>``)
GAIN_KEYS = (*SUPER_TWISTING_GAINS, "deadzone", "aux_gain", "aux_threshold")
#: the optional gains of the observers (``controller.<name>``): the scenario's spelling of
#: the keys, validated at load; which observer uses each, and its default, is that
#: observer's declaration (:mod:`smcde.control.observers.registry`)
OBSERVER_GAINS = ("observer_epsilon", "observer_lipschitz", "observer_process_noise",
                  "observer_measurement_noise")


def allowed_compensations(law: Law) -> tuple[str, ...]:
    """The ``controller.compensation`` values a law accepts.

    Examples
    --------
    >>> allowed_compensations(Law.SMC)
    ('none', 'paper', 'deadzone', 'chen-ge-ren')
    """
    return tuple(c.key for c in Compensation
                 if law == Law.SUPER_TWISTING or c not in _INTEGRAL_ONLY)
