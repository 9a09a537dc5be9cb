"""The reference filter: a command r given at run time turned into y_d, y_d', ..., y_d^(n).

With ``reference.source = "command"`` the controller does not read y_d^(0..n) from a
table fixed at resolution: it takes a command r_k at every sample (what an operator, a
planner or a higher loop sends) and runs this filter inside the controller sample
(:func:`smcde.control.controller.controller_sample`), so the kernel, the stepping
controller, the C code and the FMU share it.

The linear part has order n + 1 and every pole at -w (w = ``reference.filter_bandwidth``,
rad/s)::

    (d/dt + w)^(n+1) y_d = w^(n+1) p,

that is, with the state y = (y_d, y_d', ..., y_d^(n))::

    y_i'  = y_(i+1)                                        (i = 0 .. n-1)
    y_n'  = -sum_{i=0}^{n} a_i y_i + w^(n+1) p,    a_i = C(n+1, i) w^(n+1-i).

Its DC gain is 1 and its impulse response w^(n+1) t^n e^(-w t) / n! is positive, so a
step of p is followed without overshoot and |y_d'| <= max |p'|, |y_d''| <= max |p''|
for a smooth p. It is discretised exactly for an input held over the sample
(zero-order hold, computed once at resolution, as Eq. 11's lambda chain)::

    y_(k+1) = Phi y_k + Gamma p_k,    Phi = exp(F Ts),  Gamma = int_0^Ts exp(F s) ds e_n w^(n+1).

The law at t_k uses y_k (the state before the sample advances it).

The input p_k of the linear part is the command itself, or the command shaped by a
limiter (``reference.rate_limit`` R, ``reference.accel_limit`` A, each > 0) with its
own states p (the limited command) and q (its rate):

* rate only: p_k = p_(k-1) + clamp(r_k - p_(k-1), -R Ts, R Ts);
* acceleration (and rate, R = inf when not given): with e = r_k - p_(k-1), the rate
  target q* = sign(e) min(R, A Ts m), m the largest number with a braking distance
  Ts^2 A sum_(j >= 0) max(m - j, 0) <= |e| (the discrete braking curve of a double
  integrator slowed by A Ts a sample: m = x / (M + 1) + M / 2, M = floor((sqrt(1 + 8 x)
  - 1) / 2), x = |e| / (A Ts^2)), q_k = q_(k-1) + clamp(q* - q_(k-1), -A Ts, A Ts),
  p_k = p_(k-1) + Ts q_k. On that curve p stops at r without passing it (a continuous
  sqrt(2 A |e|) overshoots by up to A Ts^2 per approach).

So p moves by at most R Ts per sample and its rate by at most A Ts; through the linear
part |y_d'| <= R (1 + Ts max h) and |y_d''| <= A (1 + Ts max h) approximately (h the
impulse response, max h = w n^n e^(-n) / n!): the filter's output stays within the
command's range [min r, max r] and its rates (the report's assumption).

A command that is NaN, infinite or outside [``reference.command_min``,
``reference.command_max``] (default +-``simulation.state_limit``, the bound of a good
reading) is a fault, like a bad reading: the last good command is held and the fault
counted (in the controller's state). Before any good command the held value is 0
clamped into the range.

The filter starts at rest at the first command: y_d(0) = r_0 (the held value when r_0
is a fault), every derivative 0, p = r_0, q = 0. The state lives at the end of the
controller state z, from ``offset``::

    z[offset : offset + n + 1]   y_d^(0..n) at the next sample
    z[offset + n + 1]            the last good command
    z[offset + n + 2]            commands that were faults
    z[offset + n + 3]            1 once the first sample has run (0 before)
    z[offset + n + 4], [.. + 5]  the limiter's p and q
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.extending import overload
from numpy.typing import NDArray
from scipy.linalg import expm

from ..scenario.codes import CommandLimiter

__all__ = ["ReferenceFilter", "filter_coefficients", "filter_matrix", "filter_discretization",
           "reference_filter", "filter_state_size", "filter_input", "filter_advance",
           "scalar_advance", "filtered_reference", "advance_reference", "run_filter",
           "EXTRA_STATES", "SCALAR_SIZE"]

#: The filter's numbers: ``phi`` (n+1, n+1) and ``gamma`` (n+1,) its ZOH step; ``limiter``
#: the :class:`~smcde.scenario.codes.CommandLimiter` code; ``rate``, ``accel`` R and A
#: (inf when not given); ``low``, ``high`` the range of a good command; ``ts`` Ts;
#: ``offset`` where its state starts in the controller state z; ``steps`` for
#: n + 1 <= 4 the same Phi (row by row) and Gamma as a tuple of floats, which a compiled
#: loop holds as values (an array's entries it reloads after every store to z), else ().
ReferenceFilter = namedtuple("ReferenceFilter", ["phi", "gamma", "limiter", "rate", "accel",
                                                 "low", "high", "ts", "offset", "steps"])

#: States after y_d^(0..n): the held command, the fault count, started, p and q.
EXTRA_STATES = 5

#: The largest n + 1 whose step is written on scalars (:func:`filter_advance`).
SCALAR_SIZE = 4


def filter_state_size(n: int) -> int:
    """Length of the filter's block of the controller state: y_d^(0..n) and five more."""
    return n + 1 + EXTRA_STATES


def filter_coefficients(n: int, bandwidth: float) -> NDArray[np.float64]:
    """a_0 .. a_n of (s + w)^(n+1) = s^(n+1) + sum_i a_i s^i, a_i = C(n+1, i) w^(n+1-i).

    Examples
    --------
    >>> filter_coefficients(1, 2.0)   # (s + 2)^2 = s^2 + 4 s + 4
    array([4., 4.])
    """
    return np.array([math.comb(n + 1, i) * bandwidth ** (n + 1 - i) for i in range(n + 1)],
                    dtype=float)


def filter_matrix(n: int, bandwidth: float) -> tuple[NDArray, NDArray]:
    """F (n+1, n+1), the companion matrix of the linear part, and its input column g.

    Examples
    --------
    >>> F, g = filter_matrix(1, 2.0)
    >>> F
    array([[ 0.,  1.],
           [-4., -4.]])
    >>> g
    array([0., 4.])
    """
    size = n + 1
    big_f = np.diag(np.ones(n), 1)
    big_f[n, :] = -filter_coefficients(n, bandwidth)
    g = np.zeros(size)
    g[n] = bandwidth ** size
    return big_f, g


def filter_discretization(n: int, bandwidth: float, sample_time: float
                          ) -> tuple[NDArray, NDArray]:
    """Phi = exp(F Ts) and Gamma = int_0^Ts exp(F s) ds g: the exact ZOH step.

    One matrix exponential of the augmented matrix [[F, g], [0, 0]] Ts.
    """
    big_f, g = filter_matrix(n, bandwidth)
    size = n + 1
    aug = np.zeros((size + 1, size + 1))
    aug[:size, :size] = big_f * sample_time
    aug[:size, size] = g * sample_time
    big = expm(aug)
    return np.ascontiguousarray(big[:size, :size]), np.ascontiguousarray(big[:size, size])


def reference_filter(n: int, bandwidth: float, sample_time: float, *, rate_limit=None,
                     accel_limit=None, low: float = -math.inf, high: float = math.inf,
                     offset: int = 0) -> ReferenceFilter:
    """The :class:`ReferenceFilter` of a plant of order n (module docstring).

    Examples
    --------
    >>> filt = reference_filter(2, 10.0, 0.001)
    >>> filt.phi.shape, int(filt.limiter)
    ((3, 3), 0)
    """
    phi, gamma = filter_discretization(n, bandwidth, sample_time)
    if accel_limit is not None:
        limiter = CommandLimiter.ACCEL
    elif rate_limit is not None:
        limiter = CommandLimiter.RATE
    else:
        limiter = CommandLimiter.NONE
    steps = tuple(float(v) for v in np.concatenate([phi.ravel(), gamma])) \
        if n + 1 <= SCALAR_SIZE else ()
    return ReferenceFilter(phi=phi, gamma=gamma, limiter=int(limiter), steps=steps,
                           rate=math.inf if rate_limit is None else float(rate_limit),
                           accel=math.inf if accel_limit is None else float(accel_limit),
                           low=float(low), high=float(high), ts=float(sample_time),
                           offset=int(offset))


@njit(cache=True, error_model="numpy", inline="always")
def filter_input(filt, r, z):
    """p_k, the linear part's input over the sample, from the command r_k (module
    docstring): the fault check and hold, the start at rest, the limiter. Updates the
    held command, the fault count, started, p and q in z; y_d^(0..n) are not advanced."""
    n1 = filt.gamma.shape[0]
    at = filt.offset
    held = at + n1
    if r >= filt.low and r <= filt.high:  # NaN and inf outside the range fail it
        z[held] = r
    else:
        z[held + 1] += 1.0
        if z[held + 2] == 0.0:  # no good command yet: 0 clamped into the range
            z[held] = filt.high if 0.0 > filt.high else (filt.low if 0.0 < filt.low else 0.0)
        r = z[held]
    if z[held + 2] == 0.0:  # the first sample: at rest at the command
        z[at] = r
        for i in range(1, n1):
            z[at + i] = 0.0
        z[held + 3] = r
        z[held + 4] = 0.0
        z[held + 2] = 1.0
    if filt.limiter == CommandLimiter.NONE:
        return r
    p = z[held + 3]
    if filt.limiter == CommandLimiter.RATE:
        most = filt.rate * filt.ts
        d = r - p
        d = most if d > most else (-most if d < -most else d)
        p = p + d
        z[held + 3] = p
        return p
    q = z[held + 4]
    e = r - p
    most = filt.accel * filt.ts
    # the discrete braking curve: the largest rate A Ts m from which slowing by A Ts a
    # sample stops within |e|: Ts^2 A sum_j max(m - j, 0) <= |e|, m(m+1)/2 at whole m
    x = abs(e) / (most * filt.ts)
    whole = np.floor((math.sqrt(1.0 + 8.0 * x) - 1.0) / 2.0)
    m = x / (whole + 1.0) + whole / 2.0
    target = min(filt.rate, most * m)
    target = target if e > 0 else (-target if e < 0 else 0.0)
    dq = target - q
    dq = most if dq > most else (-most if dq < -most else dq)
    q = q + dq
    p = p + filt.ts * q
    z[held + 3] = p
    z[held + 4] = q
    return p


@njit(cache=True, error_model="numpy", inline="always")
def filter_advance(filt, p, z, temp):
    """y_(k+1) = Phi y_k + Gamma p_k in z.

    Orders n + 1 <= 4 on scalars (:func:`scalar_advance`), the products summed in pairs
    (n + 1 = 3: (Phi_r0 y_0 + Phi_r1 y_1) + (Phi_r2 y_2 + Gamma_r p)), Phi and Gamma read
    from the tuple :attr:`ReferenceFilter.steps`: the state's slices alias, so a loop
    reloads after every store, and a sum in column order is a chain of n + 1 additions
    per sample (measured on the benchmark loop: 1.35x the table's run time in column
    order, 1.13-1.38x in pairs with Phi and Gamma read from their arrays, whose entries
    LLVM reloads after every store to z, which may alias them; 1.06-1.08x from the
    tuple, whose numbers are values of the compiled loop). Above, each row summed from 0.0 in
    column order, then Gamma_r p added, through ``temp`` (n + 1,). The C template
    prints the same sums.
    """
    if len(filt.steps) != 0:
        scalar_advance(filt.steps, z, filt.offset, p)
        return
    n1 = filt.gamma.shape[0]
    at = filt.offset
    phi, gamma = filt.phi, filt.gamma
    for i in range(n1):
        temp[i] = z[at + i]
    for r in range(n1):
        total = 0.0
        for j in range(n1):
            total += phi[r, j] * temp[j]
        z[at + r] = total + gamma[r] * p


def scalar_advance(steps, z, at, p):
    """y_(k+1) = Phi y_k + Gamma p_k for n + 1 <= 4 from ``steps`` (the
    :attr:`ReferenceFilter.steps` tuple), the products summed in pairs; the sums are
    chosen by the tuple's length when a loop is compiled (an empty tuple: nothing)."""
    raise NotImplementedError("compiled only (smcde.control.reference_filter.filter_advance)")


@overload(scalar_advance, inline="always")
def _scalar_advance(steps, z, at, p):
    size = len(steps)
    if size == 6:
        def two(steps, z, at, p):
            a, b = z[at], z[at + 1]
            z[at] = (steps[0] * a + steps[1] * b) + steps[4] * p
            z[at + 1] = (steps[2] * a + steps[3] * b) + steps[5] * p
        return two
    if size == 12:
        def three(steps, z, at, p):
            a, b, c = z[at], z[at + 1], z[at + 2]
            z[at] = (steps[0] * a + steps[1] * b) + (steps[2] * c + steps[9] * p)
            z[at + 1] = (steps[3] * a + steps[4] * b) + (steps[5] * c + steps[10] * p)
            z[at + 2] = (steps[6] * a + steps[7] * b) + (steps[8] * c + steps[11] * p)
        return three
    if size == 20:
        def four(steps, z, at, p):
            a, b, c, d = z[at], z[at + 1], z[at + 2], z[at + 3]
            z[at] = ((steps[0] * a + steps[1] * b) + (steps[2] * c + steps[3] * d)
                     + steps[16] * p)
            z[at + 1] = ((steps[4] * a + steps[5] * b) + (steps[6] * c + steps[7] * d)
                         + steps[17] * p)
            z[at + 2] = ((steps[8] * a + steps[9] * b) + (steps[10] * c + steps[11] * d)
                         + steps[18] * p)
            z[at + 3] = ((steps[12] * a + steps[13] * b) + (steps[14] * c + steps[15] * d)
                         + steps[19] * p)
        return four

    def empty(steps, z, at, p):
        return None
    return empty


def filtered_reference(filt, table, sample, z):
    """(the y_d^(0..n) table the law reads, its row, the filter's input p_k): ``table``
    and ``sample`` as they are without a filter (``filt`` None); with one, the command
    r_k = ``table[sample, 0]`` goes through :func:`filter_input` and the table is a
    (1, n + 1) view of the filter's state y_k in z, which :func:`advance_reference`
    advances after the law. Chosen by the type of ``filt`` when a loop is compiled (a
    loop without a filter compiles none of it)."""
    raise NotImplementedError("compiled only (smcde.control.controller.controller_sample)")


@overload(filtered_reference, inline="always")
def _filtered_reference(filt, table, sample, z):
    if isinstance(filt, (types.NoneType, types.Omitted)):
        def unfiltered(filt, table, sample, z):
            return table, sample, 0.0
        return unfiltered

    def filtered(filt, table, sample, z):
        n1 = filt.gamma.shape[0]
        p = filter_input(filt, table[sample, 0], z)
        # a view with a leading axis of 1 (reshape calls a C helper: 80 ns per sample)
        return z[filt.offset:filt.offset + n1][None, :], 0, p
    return filtered


def advance_reference(filt, p, z, scratch):
    """The filter's state advanced by :func:`filter_advance` (nothing without a filter);
    the last n + 1 entries of ``scratch`` are its work space."""
    raise NotImplementedError("compiled only (smcde.control.controller.controller_sample)")


@overload(advance_reference, inline="always")
def _advance_reference(filt, p, z, scratch):
    if isinstance(filt, (types.NoneType, types.Omitted)):
        def unfiltered(filt, p, z, scratch):
            return None
        return unfiltered

    def filtered(filt, p, z, scratch):
        n1 = filt.gamma.shape[0]
        filter_advance(filt, p, z, scratch[scratch.shape[0] - n1:])
        return None
    return filtered


@njit(cache=True, error_model="numpy")
def _run(filt, commands, out, block, scratch):
    for k in range(commands.shape[0]):
        table, row, p = filtered_reference(filt, commands, k, block)
        for i in range(out.shape[1]):
            out[k, i] = table[row, i]
        advance_reference(filt, p, block, scratch)


def run_filter(filt: ReferenceFilter, commands: NDArray) -> tuple[NDArray, int]:
    """y_d^(0..n) at every sample of a command sequence, and the count of faults.

    The controller sample's own filter arithmetic (:func:`filtered_reference`), run on
    the commands alone: the table the kernel's metrics and the reports use is what the
    controller computes inside the loop, bit for bit.

    Parameters
    ----------
    filt : ReferenceFilter
    commands : ndarray, shape (N,) or (N, 1)

    Returns
    -------
    table : ndarray, shape (N, n + 1)
    faults : int
        Commands that were NaN, infinite or outside [low, high].

    Examples
    --------
    >>> filt = reference_filter(1, 5.0, 0.01)
    >>> table, faults = run_filter(filt, np.ones(3))
    >>> table[0].tolist(), faults
    ([1.0, 0.0], 0)
    """
    commands = np.ascontiguousarray(np.asarray(commands, dtype=float).reshape(-1, 1))
    n1 = filt.gamma.shape[0]
    filt = filt._replace(offset=0)
    block = np.zeros(n1 + EXTRA_STATES)
    out = np.empty((commands.shape[0], n1))
    _run(filt, commands, out, block, np.empty(n1))
    return out, int(block[n1 + 1])

