"""The sensor of ``[sensor]`` in the compiled loop: what the controller measures.

At sample k the sensor takes the measured states of the true x(t_k), adds its bias and
Gaussian noise, rounds to its quantisation step (``q * floor(value / q + 1/2)``), and
delivers the value ``delay`` samples later (before that, the value taken at k = 0).
With ``outlier_probability`` p > 0, before the rounding a channel's value also gets,
with probability p (a uniform of the counter's channel + 16 below p), a Gaussian error
of ``outlier_std`` (the counter's channel + 32).
With an exact sensor (no noise, bias, quantisation or delay) the measurement is x(t_k)
itself, bit for bit.

The noise is a counter-based stream: the Gaussian of (variant key, sample, channel) is
the Box-Muller transform of two uniforms from SplitMix64 (Steele, Lea & Flood 2014)
of that counter, so every variant of a batch has its own stream, whatever the chunks
and threads, and a run is reproduced from its seed. The variant key is SplitMix64 of
(``sensor.seed``, the stream index: ``sensor.stream`` (0 unless set) plus the variant's
index in its batch, 0 for a single run).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

__all__ = ["gaussian", "uniform", "noise_keys", "measure", "sensor_sample", "splitmix64",
           "sensor_model"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_UNIT = 2.0 ** -53


@njit(cache=True, inline="always")
def splitmix64(z):
    """SplitMix64's output function of a uint64."""
    z = z + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def uniform(key, sample, channel):
    """A uniform number in [0, 1) of the counter (key, sample, channel)."""
    counter = np.uint64(sample) * np.uint64(64) + np.uint64(channel)
    return float(splitmix64(key ^ splitmix64(counter)) >> _S11) * _UNIT


@njit(cache=True, inline="always")
def gaussian(key, sample, channel):
    """A standard normal number of the counter (key, sample, channel)."""
    counter = np.uint64(sample) * np.uint64(64) + np.uint64(channel)
    h1 = splitmix64(key ^ splitmix64(counter))
    h2 = splitmix64(h1)
    u1 = (float(h1 >> _S11) + 1.0) * _UNIT  # in (0, 1]
    u2 = float(h2 >> _S11) * _UNIT
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def noise_keys(seed: int, count: int, start: int = 0) -> np.ndarray:
    """The keys of streams ``start .. start + count - 1`` of ``seed`` (uint64): SplitMix64
    of (seed, stream index); variant i of a batch uses stream ``sensor.stream + i``."""
    seed_hash = int(splitmix64(np.uint64(seed)))
    return np.array([int(splitmix64(np.uint64(seed_hash ^ int(splitmix64(np.uint64(i))))))
                     for i in range(start, start + count)], dtype=np.uint64)


def sensor_model(sensor) -> tuple[float, float] | None:
    """The ``model`` argument of :func:`measure` for a ``SensorSpec``: None when exact."""
    if sensor.exact:
        return None
    return (float(sensor.outlier_probability), float(sensor.outlier_std))


def measure(model, x, measured, k, key, noise_std, quantization, bias, delay, ring, meas):
    """Fill ``meas`` with sample k's measurement (see the module docstring).

    ``model`` is None for an exact sensor (the measurement is x itself: chosen by type
    when the loop is compiled, so a loop without a sensor model compiles none of it),
    else (outlier probability, outlier std). ``ring`` ((delay + 1) m,) keeps the values
    taken in the last delay + 1 samples, row by row.
    """
    raise NotImplementedError("compiled only (smcde.engine.kernel.run)")


@overload(measure, inline="always")
def _measure(model, x, measured, k, key, noise_std, quantization, bias, delay, ring, meas):
    if isinstance(model, (types.NoneType, types.Omitted)):
        def copy(model, x, measured, k, key, noise_std, quantization, bias, delay, ring,
                 meas):
            for c in range(measured.shape[0]):
                meas[c] = x[measured[c]]
        return copy

    def modelled(model, x, measured, k, key, noise_std, quantization, bias, delay, ring,
                 meas):
        sensor_sample(model, x, measured, k, key, noise_std, quantization, bias, delay,
                      ring, meas)
    return modelled


@njit(cache=True)
def sensor_sample(model, x, measured, k, key, noise_std, quantization, bias, delay, ring,
                  meas):
    """Sample k of the sensor model (the module docstring): writes x's measured values
    into ``ring`` and the delivered ones into ``meas`` (the loop's ``measure`` with a
    sensor model, and python-control's sensor system, :mod:`smcde.export.control_sensor`).
    """
    m = measured.shape[0]
    slot = k % (delay + 1)
    for c in range(m):
        value = x[measured[c]] + bias[c]
        if noise_std[c] > 0.0:
            value += noise_std[c] * gaussian(key, k, c)
        if model[0] > 0.0 and uniform(key, k, c + 16) < model[0]:  # an outlier
            value += model[1] * gaussian(key, k, c + 32)
        q = quantization[c]
        if q > 0.0:
            value = q * math.floor(value / q + 0.5)
        ring[slot * m + c] = value
    source = (k - delay) % (delay + 1) if k >= delay else 0
    for c in range(m):
        meas[c] = ring[source * m + c]
