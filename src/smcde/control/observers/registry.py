"""The observers, listed once: their declarations and the compiled dispatch of their steps.

At sample k the controller receives the measurement m_k of the states of
``sensor.measured`` and, for the model-based observers, remembers its previous command
u_{k-1} (0 before the first). :func:`observe` writes x_hat_k and advances the
observer's state, kept in the controller state z from ``base`` on: ``z[base]`` =
u_{k-1}, ``z[base + 1]`` = samples seen, then the observer's own states. At k = 0 every
observer starts from the measured states (0 elsewhere) without a prediction. Each
observer's rules are in its module: :mod:`.finite_difference`, :mod:`.levant`,
:mod:`.high_gain`, :mod:`.extended_kalman`; ``none`` (every state measured and used
as measured) is declared here, and the controller sample compiles no observer for it.

The rest of the package asks :func:`declaration` (keys, defaults, state size, C text,
what the analysis can say) and calls :func:`observe`.

Adding an observer
------------------
1. Its code: a member of :class:`smcde.scenario.codes.Observer` (the scenario's
   spelling of ``controller.observer``), and the names of any new gain keys in
   :data:`smcde.scenario.codes.OBSERVER_GAINS` (the scenario validates its keys at
   load, below this layer).
2. Its module here, ``<name>.py``: the compiled ``step(config, controller, t, meas, z,
   s0, xhat, n, first, u_prev, work, stack)`` and ``DECLARATION``, an
   :class:`~.declaration.ObserverDeclaration` (its gains and their defaults, its state
   size, its C text, ``linear``, ``estimates_disturbance``, ``uses_gradient``,
   ``gain_vector``).
3. Its line in this registry: the module's ``DECLARATION`` in :data:`DECLARATIONS` and
   its branch in :func:`observe` (Numba compiles a branch per code, so the dispatch
   names each step).
"""

from __future__ import annotations

from numba import njit

from ...scenario.codes import Observer
from . import extended_kalman, finite_difference, high_gain, levant
from .declaration import ObserverDeclaration

__all__ = ["DECLARATIONS", "NONE", "declaration", "owner_of_gain", "observe", "work_size",
           "NOT_EXACT_DEFAULT"]


def _no_gains(context, put) -> None:
    """``none`` has no gains."""


#: ``none``: every state measured and used as measured (no state, no C text)
NONE = ObserverDeclaration(code=Observer.NONE, gains=(), put_defaults=_no_gains,
                           state_size=lambda n, m, order: 0, c_text=lambda context: [],
                           linear=True)

#: every observer, in code order
DECLARATIONS = (NONE, finite_difference.DECLARATION, levant.DECLARATION,
                high_gain.DECLARATION, extended_kalman.DECLARATION)

_BY_CODE = {d.code: d for d in DECLARATIONS}

#: ``controller.observer = "auto"`` when not every state is measured exactly: the
#: best measured observer (:mod:`smcde.control.sensing`)
NOT_EXACT_DEFAULT = Observer.EXTENDED_KALMAN


def declaration(observer: Observer | str) -> ObserverDeclaration:
    """The declaration of an observer, by its code or its scenario value.

    Examples
    --------
    >>> declaration("levant").gains
    ('observer_lipschitz',)
    """
    code = Observer.of(observer) if isinstance(observer, str) else Observer(observer)
    return _BY_CODE[code]


def owner_of_gain(name: str) -> ObserverDeclaration:
    """The observer that uses the gain ``controller.<name>`` (a gain of another observer
    has no effect).

    Examples
    --------
    >>> owner_of_gain("observer_epsilon").key
    'high-gain'
    """
    for each in DECLARATIONS:
        if name in each.gains:
            return each
    raise KeyError(f"{name!r} is no observer's gain")


def work_size(n: int, m: int) -> int:
    """Scratch entries :func:`observe` needs for a plant of order n and m channels."""
    big = n + 2  # the largest augmented state: x, d, d'
    return 4 * big * big + m * m + 2 * m * big + m + 6 * big


@njit(cache=True, error_model="numpy")
def observe(config, controller, t, meas, z, base, xhat, work, stack):
    """x_hat at sample time t from the measurement; advances the observer state z[base:].

    ``z[base]`` holds u_{k-1} and ``z[base + 1]`` the samples seen (see the module
    docstring); the caller writes u_k into ``z[base]`` once it is known.
    """
    n = xhat.shape[0]
    first = z[base + 1] == 0.0
    s0 = base + 2
    u_prev = z[base]
    code = config.observer
    if code == Observer.FINITE_DIFFERENCE:
        finite_difference.step(config, controller, t, meas, z, s0, xhat, n, first, u_prev,
                               work, stack)
    elif code == Observer.LEVANT:
        levant.step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack)
    elif code == Observer.HIGH_GAIN:
        high_gain.step(config, controller, t, meas, z, s0, xhat, n, first, u_prev, work, stack)
    else:
        extended_kalman.step(config, controller, t, meas, z, s0, xhat, n, first, u_prev,
                             work, stack)
    z[base + 1] = z[base + 1] + 1.0
