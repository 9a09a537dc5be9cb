"""The C printer and the stack program compute one expression with the same doubles.

The simulation's y_d^(i) table and f-hat are the stack program's
(smcde.scenario.program); the C export prints the same tree with StackOrderPrinter. Each
expression below is compiled as a C function and run on a grid against
``evaluate_times``: equal bit for bit (the same operations in the same order, the same
constants, the same C library)."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

from smcde.export.c_printer import HELPERS, StackOrderPrinter
from smcde.model.reference import Reference
from smcde.scenario.program import GRID_BLOCK, compile_program, evaluate_times

CC = next((shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-pedantic"]
T = sp.Symbol("t", real=True)

#: y_d-like expressions and derivatives of them (SymPy builds Float coefficients that
#: 15 digits do not hold, e.g. -1.0985000000000003 in the third derivative below).
TEXTS = [
    "-sin(3*t)/2 + t**2", "1 - t + t**3/6 - 2*exp(-t)", "3*t*cos(2*t)/4 - exp(t/5)/3",
    "1/(1 + t**2)", "sqrt(1 + t**2)", "1/sqrt(1 + t**2)", "(t + 1)**2 - (t + 2)**-2",
    "Abs(sin(t)) - sign(t - 1)*t/3", "Min(sin(t), cos(t)) + Max(t, -t/2, 1)",
    "pi*exp(-t**2/2)*sin(E*t) - 0.1*t", "log(1 + t**2)*tanh(t) + cosh(t/4)",
    "atan2(sin(t), 2 + cos(t)) + asin(t/20) - acos(t/30) + tan(t/9)",
    "diff(sin(t)*exp(-t/2), t, 2)", "diff(atan(t)/(1 + t), t, 3)",
    "diff(0.5*sin(1.3*t), t, 3)", "diff(0.5*sin(1.3*t) + 0.3*cos(0.7*t), t, 4)",
    # a C compiler folds calls on constants itself and writes pow(b, 2.0) as b*b
    "exp(2)*t + sqrt(3) + 2**1.5*t - log(7)*cos(t) + sin(t)**2 + (t - 1)**2*atan(5)",
]


def _expr(text):
    return sp.sympify(text, locals={"t": T})


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    if CC is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    folder = tmp_path_factory.mktemp("printer")
    printer = StackOrderPrinter({T: "t"}, "p")
    bodies = [f"double y{i}(double t) {{ return {printer.doprint(_expr(text))}; }}\n"
              for i, text in enumerate(TEXTS)]
    helpers = "".join(HELPERS[name].format(p="p") for name in sorted(printer.used_helpers))
    source = folder / "y.c"
    source.write_text("#include <math.h>\n" + helpers + "".join(bodies))
    lib = folder / "liby.so"
    done = subprocess.run([CC, *FLAGS, "-shared", "-fPIC", "-o", str(lib), str(source), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(lib))


@pytest.mark.parametrize("index", range(len(TEXTS)), ids=TEXTS)
def test_the_printed_c_computes_the_programs_doubles(library, index):
    fn = getattr(library, f"y{index}")
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    grid = np.arange(4001) * 2.5e-3 - 1.0  # -1 .. 9 s, both signs of t
    program = compile_program(_expr(TEXTS[index]), ())
    table = evaluate_times(program.code, program.consts, grid, GRID_BLOCK)
    # one sample at a time (the block of 1) and in blocks: the same doubles
    np.testing.assert_array_equal(table, evaluate_times(program.code, program.consts, grid, 1))
    c_values = np.array([fn(float(t)) for t in grid])
    same = (c_values == table) | (np.isnan(c_values) & np.isnan(table))
    assert same.all(), f"{TEXTS[index]}: {np.sum(~same)} of {grid.size} differ"


def test_the_reference_table_is_the_programs():
    """Reference.evaluate (the simulation's table) runs that program, with the exact
    coefficients SymPy computed (lambdify would print 1.0985, not -1.0985000000000003)."""
    ref = Reference.from_expression(_expr("0.5*sin(1.3*t)"), 4)
    grid = np.arange(2001) * 1e-3
    table = ref.evaluate(grid)
    for i, d in enumerate(ref.derivatives):
        program = compile_program(d, ())
        np.testing.assert_array_equal(table[:, i], evaluate_times(program.code,
                                                                  program.consts, grid, 1))
    assert "(-1.0985000000000003)" in StackOrderPrinter({T: "t"}, "p").doprint(
        ref.derivatives[3])
