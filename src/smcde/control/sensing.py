"""The observer a scenario runs and its gains: ``controller.observer`` resolved, defaults.

``controller.observer = "auto"`` (the default) is resolved here by one rule: every
state measured exactly ([sensor] absent, or ``measured = "state"`` without noise,
quantisation, bias or delay) gives ``"none"`` (the measurement is the state);
anything else gives the registry's ``NOT_EXACT_DEFAULT``, the extended Kalman filter on the model
with the disturbance as an extra state, which tracked best in the measurements of the
sensors issue (a second-order arm with a 2048-count encoder and 5 mrad noise: 3.0 mm
against 4.2 mm for a Kalman filter without the disturbance state, 4.5 mm for a
high-gain observer, 7 mm for finite differences, 10-14 mm for Levant's differentiator;
the benchmark ``benchmarks/sensing`` measures it on smcde's own loop).

Defaults of the gains (each a ``controller.<name>`` key; the source of each is kept):
each observer's module declares its own (:mod:`smcde.control.observers.registry`):
``observer_epsilon`` in :mod:`~smcde.control.observers.high_gain`,
``observer_lipschitz`` in :mod:`~smcde.control.observers.levant`, the extended Kalman
filter's in :mod:`~smcde.control.observers.extended_kalman`; the measured reasons of the
Kalman filter's are kept here:

``observer_measurement_noise`` (extended Kalman, the std of the measurement noise,
    one number for every channel or a list of one per channel): sqrt(noise_std^2 +
    quantization^2 / 12) per channel (the variance of the noise plus that of a uniform
    quantisation error), at least 1e-9 x (1 + the
    channel's largest reference value) so that the filter's innovation covariance
    stays invertible with an exact sensor.
``observer_disturbance_order`` (extended Kalman, r): 2, the disturbance and its rate
    as states (d'' a random walk), or 1, d alone (d' a random walk). Measured on
    ``benchmarks/sensing``'s arm at 5 mrad: r = 2 tracks a smooth d with less lag at the
    same noise (1.9x the true-state error and TV(u) 28x, against 3.6x and 44x with r = 1,
    at phi = 0.05 without d_hat in the law).
``observer_process_noise`` (extended Kalman, L_d: the last disturbance state's random
    walk has the variance (L_d Ts)^2 per sample): for r = 1, 10 max(max |d'|, D); for
    r = 2, 10 max(max |d''|, max |d'|, D) (10 when all are 0).
    A random walk of step L Ts, L the real bound on |d'|, drifts far less than a smooth
    d does over the filter's memory, so the filter lags d; the factor 10 is measured,
    not derived: on ``liu-motor`` and ``paper-motor-feasible`` (y only, a 2048-count
    encoder, 5 mrad noise, 10 s) the second-half error is 3.9x and 5.2x that of the
    true states with 10, against 11.3x and 9.3x with 1 (6.1x and 3.4x with 3, 7.6x and
    17x with 30, each with r = 1); other plants may need another value.
``disturbance_feedforward`` (extended Kalman): true adds the filter's d_hat to f_hat in
    the law, so the disturbance is cancelled by its estimate rather than by the switching
    term alone. Default: true when the rule of :mod:`smcde.control.noise_layer` sets the
    boundary layer (left out, a noisy sensor, sat or tanh), even where its max() keeps
    0.05, else false (always false for the other observers,
    which estimate no disturbance). Measured in ``benchmarks/sensing`` (arm, 5 mrad,
    widened layer: 3.0x the true-state error with d_hat, 6.1x without; with the layers
    the chain and the pendulum give, d_hat measured worse).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import Finding, ScenarioError
from ..scenario.codes import OBSERVER_GAINS, DisturbanceEstimate, Observer
from ..scenario.spec import Scenario
from .laws import gain_table
from .noise_layer import layer_widens
from .observers.declaration import GainContext
from .observers.registry import DECLARATIONS, NOT_EXACT_DEFAULT, declaration

__all__ = ["ObserverValues", "resolve_observer", "measurement_noise",
           "observer_state_size", "used_observer_gains"]


@dataclass(frozen=True)
class ObserverValues:
    """The observer that runs and its gains, each with where it came from.

    Attributes
    ----------
    kind : str
        ``controller.observer`` resolved (never ``"auto"``).
    source : str
        ``"controller.observer"`` or the rule that chose it.
    gains : dict of str to float
        ``observer_epsilon``, ``observer_lipschitz``, ``observer_process_noise`` and
        ``observer_measurement_noise`` (its largest channel value; the channels are in
        :attr:`measurement_noise`).
    gain_sources : dict of str to str
    measurement_noise : ndarray, shape (m,)
        The extended Kalman filter's noise std per measured channel.
    disturbance_order : int
        The Kalman filter's disturbance order r (1 or 2; kept for the other observers).
    feedforward : bool
        Whether the law adds the Kalman filter's d_hat to f_hat.
    initial_variance : ndarray, shape (n + r,)
        The Kalman filter's initial covariance diagonal: (1 + max |y_d^(i-1)|)^2 for
        x_i, its channel's variance for a measured state, max(D, 1)^2 for d and max(max
        |d'|, 1)^2 for d'. Resolved once for the whole run (a problem cut short keeps it).
    """

    kind: str
    source: str
    gains: dict[str, float]
    gain_sources: dict[str, str]
    measurement_noise: np.ndarray
    disturbance_order: int = 1
    feedforward: bool = False
    initial_variance: np.ndarray | None = None

    @property
    def code(self) -> Observer:
        """The observer's code (what the package compares; :attr:`kind` is its key)."""
        return Observer.of(self.kind)


def measurement_noise(scenario: Scenario) -> np.ndarray:
    """sqrt(noise_std^2 + quantization^2 / 12) per measured channel."""
    s = scenario.sensor
    return np.sqrt(np.square(s.noise_std) + np.square(s.quantization) / 12.0)


def _auto(scenario: Scenario) -> tuple[str, str]:
    s, n = scenario.sensor, scenario.plant.order
    if s.measured == tuple(range(1, n + 1)) and s.exact:
        return Observer.NONE.key, "auto: every state measured exactly"
    return (NOT_EXACT_DEFAULT.key, "auto: not every state is measured exactly, so the "
            "extended Kalman filter on the model with the disturbance as a state (the best "
            "measured observer; by default with the disturbance's rate as a state too)")


def resolve_observer(scenario: Scenario, *, yd: np.ndarray, f_hat_max: Callable[[], float],
                     b_hat: float, disturbance_bound: float, rate: float,
                     rate2: float = 0.0) -> ObserverValues:
    """The observer of a scenario and every gain, given or defaulted (module docstring).

    Parameters
    ----------
    yd : ndarray, shape (N, n + 1)
        y_d^(0..n) on the sample grid.
    f_hat_max : callable
        max |f_hat| along the reference (called only when Levant's L is defaulted).
    b_hat, disturbance_bound, rate, rate2 : float
        b_hat, D, max |d'| and max |d''|.
    """
    c, s = scenario.controller, scenario.sensor
    n = scenario.plant.order
    if c.observer in (None, "auto"):
        kind, source = _auto(scenario)
    else:
        kind, source = c.observer, "controller.observer"
    sigma = measurement_noise(scenario)
    scale = 1.0 + np.array([float(np.max(np.abs(yd[:, i - 1]))) for i in s.measured])
    floor = 1e-9 * scale
    given = c.observer_measurement_noise  # a number, or one per channel
    channel_noise = np.maximum(sigma, floor) if given is None else \
        np.array(np.broadcast_to(np.asarray(given, dtype=float), (len(s.measured),)))
    values, sources, put = gain_table(c if given is None else dataclasses.replace(
        c, observer_measurement_noise=float(np.max(channel_noise))), OBSERVER_GAINS)
    order = c.observer_disturbance_order or 2
    context = GainContext(scenario=scenario, observer=Observer.of(kind), sigma=sigma,
                          channel_noise=channel_noise, f_hat_max=f_hat_max, b_hat=b_hat,
                          disturbance_bound=disturbance_bound, rate=rate, rate2=rate2,
                          disturbance_order=order)
    for each in DECLARATIONS:  # every observer's defaults, so that a variant may switch
        each.put_defaults(context, put)
    if c.disturbance_feedforward and not declaration(kind).estimates_disturbance:
        raise ScenarioError(Finding("controller.disturbance_feedforward", f"= true needs the "
                                    f"extended Kalman filter's d_hat, but the observer is "
                                    f"\"{kind}\" ({source}), which estimates no disturbance"))
    feedforward = layer_widens(scenario, kind) if c.disturbance_feedforward is None \
        else c.disturbance_feedforward
    if feedforward and c.disturbance_estimate != DisturbanceEstimate.NONE.key:
        raise ScenarioError(Finding("controller.disturbance_estimate", f"= "
                                    f"\"{c.disturbance_estimate}\" and the extended Kalman "
                                    "filter's d_hat in the law (controller."
                                    "disturbance_feedforward, true here) estimate the same "
                                    "term twice: set disturbance_feedforward = false"))
    p0 = np.square(1.0 + np.max(np.abs(yd[:, :n]), axis=0))
    p0 = np.append(p0, [max(disturbance_bound, 1.0) ** 2, max(rate, 1.0) ** 2][:order])
    for ch, i in enumerate(s.measured):
        p0[i - 1] = channel_noise[ch] ** 2  # a measured state starts as uncertain as its channel
    return ObserverValues(kind=kind, source=source, gains=values, gain_sources=sources,
                          measurement_noise=np.asarray(channel_noise, dtype=float),
                          disturbance_order=order, feedforward=bool(feedforward),
                          initial_variance=p0)


def observer_state_size(kind: str, n: int, m: int, order: int = 1) -> int:
    """Entries of the controller state the observer keeps (after lambda, w, xi, u, k);
    ``order`` is the Kalman filter's disturbance order r (its state is n + r long)."""
    return declaration(kind).state_size(n, m, order)


def used_observer_gains(kind: str) -> tuple[str, ...]:
    """The ``controller.observer_*`` gains an observer uses, in the scenario's order."""
    own = declaration(kind).gains
    return tuple(name for name in OBSERVER_GAINS if name in own)
