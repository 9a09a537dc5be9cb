"""The ``[sensor]`` as a python-control system, for :func:`smcde.to_control`.

A discrete-time ``control.NonlinearIOSystem`` (dt = Ts) from the plant's states
x_1..x_n to the measured channels ``meas_1..meas_m``: each sample calls
:func:`smcde.control.sensor.sensor_sample`, the compiled sensor model of the closed loop,
with the run's noise stream (``sensor.seed``, ``sensor.stream``), so the measurement
is the one ``smcde.simulate`` logs. Its states are the delay line: ``(delay + 1) m``
values, zero at t = 0.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ..control.sensor import noise_keys, sensor_model, sensor_sample
from ..errors import ScenarioError
from ..model.problem import Problem

__all__ = ["sensor_system", "measurement_names", "sample_index", "per_sample"]


def per_sample(compute, ts: float, system: str):
    """``compute(k, *arrays)`` called through ``f(t, *arrays)``, each distinct input once.

    python-control's interconnect calls a discrete system's output several times per
    sample (its first pass with the inputs it starts from) and its update once more;
    the last few results are kept, keyed by the sample index and the arrays' bytes.
    """
    recent: OrderedDict = OrderedDict()

    def call(t, *arrays):
        k = sample_index(t, ts, system)
        arrays = tuple(np.array(a, dtype=float).reshape(-1) for a in arrays)
        key = (k, *(a.tobytes() for a in arrays))
        if key not in recent:
            recent[key] = compute(k, *arrays)
            if len(recent) > 4:
                recent.popitem(last=False)
        return recent[key]
    return call


def measurement_names(problem: Problem) -> tuple[str, ...]:
    """``meas_1..meas_m``, the channels of ``sensor.measured`` in order."""
    return tuple(f"meas_{c + 1}" for c in range(len(problem.scenario.sensor.measured)))


def sample_index(t: float, ts: float, system: str) -> int:
    """k of t = k Ts; a time off the sample grid is an error naming ``system``."""
    k = round(float(t) / ts)
    if k < 0 or abs(float(t) - k * ts) > 1e-6 * ts:
        raise ScenarioError(f"{system}: t = {float(t)!r} is not a sample time t_k = k Ts "
                            f"(Ts = {ts:g} s, k >= 0); simulate on a grid of multiples of Ts "
                            "starting at 0, such as ControlModels.problem.t")
    return k


def sensor_system(control, problem: Problem, x_names: tuple[str, ...]):
    """The sensor of ``problem`` as a python-control system (module docstring)."""
    sensor, ts = problem.scenario.sensor, problem.sample_time
    m, delay = len(sensor.measured), int(sensor.delay)
    measured = np.array([i - 1 for i in sensor.measured], dtype=np.int64)
    key = noise_keys(sensor.seed, 1, sensor.stream)[0]
    noise_std, quantization, bias = (np.array(getattr(sensor, name), dtype=float)
                                     for name in ("noise_std", "quantization", "bias"))
    model = sensor_model(sensor) or (0.0, 0.0)  # (an exact sensor runs the model too)

    def compute(k, ring, x):
        meas = np.empty(m)
        sensor_sample(model, x, measured, k, key, noise_std, quantization, bias, delay, ring,
                      meas)
        return ring, meas

    sample = per_sample(compute, ts, "smcde sensor")

    states = [f"delay_{slot}_{c + 1}" for slot in range(delay + 1) for c in range(m)]
    return control.NonlinearIOSystem(
        lambda t, ring, x, params: sample(t, ring, x)[0].copy(),
        lambda t, ring, x, params: sample(t, ring, x)[1].copy(),
        inputs=list(x_names), outputs=list(measurement_names(problem)), states=states,
        dt=ts, name="smcde_sensor")
