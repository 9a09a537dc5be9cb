"""The one argument check (smcde.runtime.arguments): what each kind accepts and refuses."""

from __future__ import annotations

import functools
import math
import numbers
import os
import pathlib

import numpy as np
import pytest

from smcde.errors import ArgumentError, ScenarioError
from smcde.runtime import arguments as a

SAMPLES = functools.partial(a.integer, "samples", minimum=1)


@pytest.mark.parametrize(("check", "value", "message"), [
    (SAMPLES, True, r"samples = True: expected an integer >= 1"),
    (SAMPLES, 2.7, r"samples = 2.7: "),
    (SAMPLES, -5, r"samples = -5: "),
    (SAMPLES, "3", r"samples = '3': "),
    (lambda v: a.integer("k", v, minimum=0, maximum=3), 4,
     r"k = 4: expected an integer in \[0, 3\]"),
    (lambda v: a.number("u_max", v), 10**400, r"u_max = 1000000.*\.\.\.: expected a finite real"),
    (lambda v: a.number("u_max", v), math.nan, r"u_max = nan: "),
    (lambda v: a.number("u_max", v), 1j, r"u_max = 1j: "),
    (lambda v: a.number("u_max", v, positive=True), 0,
     r"u_max = 0: expected a finite real number > 0"),
    (lambda v: a.seed("rng", v), -1,
     r"rng = -1: expected an integer >= 0, a numpy.random.Generator"),
    (lambda v: a.seed("rng", v, generator=False), np.random.default_rng(0),
     r"rng = Generator\(PCG64\).* \(Generator\): expected an integer >= 0$"),
    (lambda v: a.flag("resume", v), 1, r"resume = 1: expected True or False"),
    (lambda v: a.path("out", v), 3, r"out = 3: expected a path"),
    (lambda v: a.path("out", v), "a\x00b", r"out = 'a\\x00b': expected a path without NUL"),
    (lambda v: a.mapping("values", v), {1: 2}, r"a key of values = 1: expected a str"),
    (lambda v: a.sequence("laws", v, str, what="law names"), "smc",
     r"laws = 'smc': expected a list"),
    (lambda v: a.sequence("laws", v, str, what="law names"), ["smc", 2],
     r"laws\[1\] = 2: "),
    (lambda v: a.function("progress", v), 5, r"progress = 5: expected a callable or None"),
    (lambda v: a.real_array("variants['plant.b']", v), np.array([1 + 1j]),
     r"expected real numbers, not complex numbers"),
    (lambda v: a.real_array("x", v), [True, False], r"x = \[True, False\]: expected real numbers, "
                                                    r"not booleans"),
    (lambda v: a.real_array("x", v), [1, "a"], r"x = \[1, 'a'\]: expected real numbers$"),
    (lambda v: a.real_array("x", v), [[1], [1, 2]], r"expected real numbers \(a regular array\)"),
    (lambda v: a.real_array("x", v, finite=True), [1, math.inf], r"finite real numbers"),
], ids=lambda x: x if isinstance(x, str) else None)
def test_a_wrong_argument_is_one_line_naming_it(check, value, message):
    with pytest.raises(ArgumentError, match=message) as caught:
        check(value)
    assert "\n" not in str(caught.value)
    # an input error like a bad scenario key (exit status 2), and a TypeError for a caller
    assert isinstance(caught.value, ScenarioError) and isinstance(caught.value, TypeError)


def test_what_is_right_passes_unchanged():
    assert a.integer("n", np.int64(3), minimum=1) == 3 and type(a.integer("n", 3)) is int
    assert a.integer("n", None, none=True) is None
    assert a.number("x", 2) == 2.0 and a.number("x", np.float32(0.5)) == 0.5
    assert a.seed("rng", None) is None and a.seed("rng", 7) == 7
    gen = np.random.default_rng(1)
    assert a.seed("rng", gen) is gen
    assert a.path("p", pathlib.Path("x")) == "x"  # the str: the caller's object is asked once
    assert a.sequence("s", ["a", "b"], str, what="names") == ("a", "b")
    assert a.real_array("x", [1, 2.5]).dtype == np.float64
    a.options(workers=None, chunk_size=1, progress=print, resume=False, checkpoint_dir=None,
              rng=None, samples=1, repeats=None)


def test_a_repr_that_fails_or_runs_long_still_gives_one_line():
    class Odd:
        def __repr__(self):
            raise RuntimeError("no")

    assert str(ArgumentError("x", Odd(), "a number")) == "x = ? (Odd): expected a number"
    long = ArgumentError("x", "y" * 500, "short text")
    assert len(str(long)) < 120 and "..." in str(long)


# -- whatever a caller's object raises is the one-line error (issue 31, point 4) --

class _Boom(Exception):
    """The caller's own exception: it must never come through."""


class _BadReal(float):
    """A real number whose conversion raises (``float`` subclass: passes isinstance)."""

    def __float__(self):
        raise _Boom("__float__")


class _BadIndex(numbers.Integral):
    """An integer (registered as one) whose every conversion and comparison raises."""

    def __init__(self, shown):
        self.shown = shown

    def __repr__(self):
        return str(self.shown)

    def _raise(self, *args):
        raise _Boom("an integer's method")

    __index__ = __int__ = __float__ = __lt__ = __le__ = __gt__ = __ge__ = __eq__ = _raise
    __abs__ = __add__ = __and__ = __ceil__ = __floor__ = __floordiv__ = __invert__ = _raise
    __lshift__ = __mod__ = __mul__ = __neg__ = __or__ = __pos__ = __pow__ = _raise
    __radd__ = __rand__ = __rfloordiv__ = __rlshift__ = __rmod__ = __rmul__ = _raise
    __ror__ = __round__ = __rpow__ = __rrshift__ = __rshift__ = __rtruediv__ = _raise
    __rxor__ = __truediv__ = __trunc__ = __xor__ = _raise
    __hash__ = object.__hash__


class _BadPath(os.PathLike):
    def __fspath__(self):
        raise _Boom("__fspath__")


class _BytesPath(os.PathLike):
    def __fspath__(self):
        return b"/tmp/x"


class _BadArray:
    def __array__(self, *args, **kwargs):
        raise _Boom("__array__")

    def __len__(self):
        raise _Boom("__len__")


class _BadRepr(_BadIndex):
    def __repr__(self):  # noqa: D105
        raise _Boom("__repr__")


@pytest.mark.parametrize(("check", "value", "message"), [
    (SAMPLES, _BadIndex(3), r"samples = 3 \(_BadIndex\): expected an integer >= 1"),
    (SAMPLES, _BadRepr(3), r"samples = \? \(_BadRepr\): expected an integer >= 1"),
    (functools.partial(a.number, "x"), _BadReal(1.0), r"x = 1.0 \(_BadReal\): expected a "
                                                      "finite real number"),
    (functools.partial(a.path, "out_dir"), _BadPath(), r"out_dir = .*: expected a path"),
    (functools.partial(a.path, "out_dir"), _BytesPath(), r"a str path, not bytes"),
    (functools.partial(a.seed, "rng"), _BadIndex(1), r"rng = 1 \(_BadIndex\): expected an "
                                                     "integer >= 0"),
    (functools.partial(a.real_array, "x"), _BadArray(), r"x = .*: expected real numbers"),
    (functools.partial(a.real_array, "x"), [10**400], r"x = \[1000.*: expected real numbers"),
    (lambda v: a.options(samples=v), 10**400,
     r"samples = 1000.*: expected an integer in \[1, 1000000000000\]"),
    (functools.partial(a.integer, "repeats", minimum=1, maximum=a.MAX_COUNT), np.int64(2**62),
     r"repeats = .*4611686018427387904.*: expected an integer in \[1, 1000000000000\]"),
], ids=lambda x: type(x).__name__ if not isinstance(x, str) else "")
def test_an_exception_of_the_callers_object_is_one_line_naming_the_argument(check, value,
                                                                             message):
    with pytest.raises(ArgumentError, match=message) as caught:
        check(value)
    assert "\n" not in str(caught.value) and caught.value.__cause__ is None
    assert caught.value.__suppress_context__ or caught.value.__context__ is None  # no chain


def _api_calls():
    """Every public slot that took a number, an index, a path or an array from a caller
    and let the caller's exception through (found by trying each slot)."""
    import smcde

    sc = smcde.load_scenario("paper-motor").with_values({"simulation.t_final": 0.01})
    dist = [smcde.parse_vary("b=uniform(15,30)")]
    return [
        ("log", lambda v: smcde.DiscreteController(sc, log=v), _BadPath()),
        ("samples", lambda v: smcde.compare_compensation(sc, samples=v), _BadIndex(1)),
        ("rng", lambda v: smcde.compare_compensation(sc, rng=v), _BadIndex(1)),
        ("workers", lambda v: smcde.compare_compensation(sc, workers=v), _BadIndex(1)),
        ("repeats", lambda v: smcde.compare_optimizers(sc, repeats=v), _BadIndex(1)),
        ("rng", lambda v: smcde.estimate(sc, rng=v), _BadIndex(1)),
        ("out_dir", lambda v: smcde.export_c(sc, v), _BadPath()),
        ("path_or_name", smcde.load_scenario, _BadPath()),
        ("samples", lambda v: smcde.montecarlo(sc, dist, v), _BadIndex(2)),
        ("chunk_size", lambda v: smcde.montecarlo(sc, dist, 2, chunk_size=v), _BadIndex(2)),
        ("checkpoint_dir", lambda v: smcde.montecarlo(sc, dist, 2, checkpoint_dir=v),
         _BadPath()),
        ("workers", lambda v: smcde.simulate_batch(sc, {"plant.b": [20.0]}, workers=v),
         _BadIndex(1)),
        ("order", smcde.trajectory_columns, _BadIndex(2)),
        ("workers", lambda v: smcde.tune(sc, workers=v), _BadIndex(1)),
        ("checkpoint_dir", lambda v: smcde.tune(sc, checkpoint_dir=v), _BadPath()),
        ("out_dir", lambda v: smcde.write_fmu(sc, v, compiler=False), _BadPath()),
        ("t", lambda v: smcde.DiscreteController(sc).step(v, [0.0, 0.0]), _BadReal(0.0)),
    ]


def test_no_public_slot_lets_the_callers_exception_through(tmp_path):
    for name, call, value in _api_calls():
        with pytest.raises(ArgumentError) as caught:
            call(value)
        assert str(caught.value).startswith(f"{name} = "), (name, str(caught.value))
        assert "\n" not in str(caught.value)


def test_a_measurement_that_raises_is_the_steps_one_line_error():
    import smcde

    c = smcde.DiscreteController(smcde.load_scenario("paper-motor"))
    with pytest.raises(ScenarioError, match=r"measurement = <.*_BadArray object.*> must be "
                                            r"2 numbers \(x_1, x_2\)"):
        c.step(0.0, _BadArray())
