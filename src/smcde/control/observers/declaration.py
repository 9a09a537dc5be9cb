"""What an observer declares about itself, and what it is given to do so.

Every observer module (:mod:`.finite_difference`, :mod:`.levant`, :mod:`.high_gain`,
:mod:`.extended_kalman`) holds one :class:`ObserverDeclaration` named ``DECLARATION``:
its code, the ``controller.observer_*`` gains it uses and their defaults, its state
size, what the analysis can say about it and the C text of its step. Its compiled step
lives beside the declaration; :mod:`.registry` lists the declarations and dispatches
the compiled steps on the code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...scenario.codes import Observer

__all__ = ["ObserverDeclaration", "GainContext", "CContext"]


@dataclass(frozen=True)
class GainContext:
    """What an observer's gain defaults are computed from (:mod:`smcde.control.sensing`).

    Attributes
    ----------
    scenario : Scenario
        The scenario being resolved.
    observer : Observer
        The observer that runs (a default of an observer that does not run is still
        recorded, at no cost where it would need a search: ``runs`` says which).
    sigma : ndarray, shape (m,)
        sqrt(noise_std^2 + quantization^2 / 12) per measured channel.
    channel_noise : ndarray, shape (m,)
        The Kalman filter's measurement noise std per channel (given or defaulted).
    f_hat_max : callable
        max |f_hat| along the reference (a search: call it only when needed).
    b_hat, disturbance_bound, rate, rate2 : float
        b_hat, D, max |d'| and max |d''|.
    disturbance_order : int
        The Kalman filter's disturbance order r.
    """

    scenario: Any
    observer: Observer
    sigma: np.ndarray
    channel_noise: np.ndarray
    f_hat_max: Callable[[], float]
    b_hat: float
    disturbance_bound: float
    rate: float
    rate2: float
    disturbance_order: int

    def runs(self, code: Observer) -> bool:
        """Whether the observer of ``code`` is the one that runs."""
        return self.observer == code


@dataclass(frozen=True)
class CContext:
    """What an observer's C text is printed from (:mod:`smcde.export.c_observer`).

    Attributes
    ----------
    p : str
        The prefix of every C name (``P`` its upper case, the macros').
    n, m, order : int
        Plant order, measured channels, the Kalman filter's disturbance order r.
    substeps : int
        RK4 steps per sample of the model's prediction.
    row : ControllerRow
        The controller's numbers (``obs_gain``, ``obs_lipschitz``, ``obs_q``, ``obs_r``,
        ``obs_p0``).
    array : callable
        A 1-D array as a C initializer of exact double literals (``{a, b}``).
    gradient : callable
        The C function ``{p}_gradient`` of f-hat's gradient (the export prints it).
    """

    p: str
    n: int
    m: int
    order: int
    substeps: int
    row: Any
    array: Callable[[Any], str]
    gradient: Callable[[], str]

    @property
    def P(self) -> str:  # noqa: N802 - the macros' prefix, as the C text writes it
        """The prefix in upper case."""
        return self.p.upper()

    def scalar(self, value: float) -> str:
        """One exact double literal."""
        return self.array([value])[1:-1]


@dataclass(frozen=True)
class ObserverDeclaration:
    """Everything that is one observer's, except its compiled step.

    Attributes
    ----------
    code : Observer
        ``controller.observer``'s code.
    gains : tuple of str
        The ``controller.observer_*`` gains it uses (the scenario spells the keys:
        :data:`smcde.scenario.codes.OBSERVER_GAINS`); a gain of another observer has no
        effect on it.
    put_defaults : callable
        ``put_defaults(context, put)`` records the default of each of its gains with
        ``put(name, value, rule)`` (:class:`GainContext`; :func:`smcde.control.laws.gain_table`).
    state_size : callable
        ``state_size(n, m, order)``: entries of the controller state it keeps (after
        u_{k-1} and the samples seen).
    linear : bool
        x_hat is a linear function of the last measurements, so the feasibility report
        bounds its error from the sensor alone (:mod:`smcde.analysis.feasibility_sensing`).
    estimates_disturbance : bool
        It estimates d (d_hat for the law's feed-forward, the disturbance order r and the
        widened boundary layer of :mod:`smcde.control.noise_layer` are its).
    uses_gradient : bool
        Its step needs f-hat's gradient (the stack programs of df/dx_i, and in C
        ``{p}_gradient``).
    gain_vector : callable or None
        ``gain_vector(n, sample_time, epsilon)``: its gain vector K of the controller row
        (None: zeros).
    c_text : callable
        ``c_text(context)``: the C lines of its constants and ``{p}_observe``
        (:class:`CContext`).
    """

    code: Observer
    gains: tuple[str, ...]
    put_defaults: Callable[[GainContext, Callable[[str, float, str], None]], None]
    state_size: Callable[[int, int, int], int]
    c_text: Callable[[CContext], list[str]]
    linear: bool = False
    estimates_disturbance: bool = False
    uses_gradient: bool = False
    gain_vector: Callable[[int, float, float], np.ndarray] | None = None

    @property
    def key(self) -> str:
        """The scenario value of ``controller.observer``."""
        return self.code.key
