"""The one argument check (smcde.runtime.arguments): what each kind accepts and refuses."""

from __future__ import annotations

import functools
import math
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
    assert a.path("p", pathlib.Path("x")) == pathlib.Path("x")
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
