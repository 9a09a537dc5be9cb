"""Fuzzing the scenario loader and the CSV reader: only the documented errors, ever.

The budget is fixed by example counts (together well under 60 s here). Any
exception other than ScenarioError (loader) or DataError (reader) fails.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcde
from smcde.errors import DataError, ScenarioError
from smcde.estimation.datafile import read_log
from smcde.scenario.schema import KEYS

FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

_SCALARS = st.one_of(
    st.integers(-10**30, 10**30), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.text(max_size=30),
    st.sampled_from(["sin(t)", "x1*x2", "__import__('os')", "1/0", "exp(exp(1e9))",
                     "sign(t-1)", "estimate", "sat", "tanh", "-a*x2", "9**9**9"]),
)
_VALUES = st.recursive(_SCALARS, lambda c: st.lists(c, max_size=4)
                       | st.dictionaries(st.text(max_size=8), c, max_size=3), max_leaves=6)


def _section(name):
    keys = st.sampled_from(list(KEYS[name]) + ["oops", "params", "parameters", "bounds"])
    return st.dictionaries(keys, _VALUES, max_size=8)


_SCENARIOS = st.fixed_dictionaries(
    {}, optional={"name": _VALUES, "notes": _VALUES, "plant": _section("plant"),
                  "reference": _section("reference"), "controller": _section("controller"),
                  "simulation": _section("simulation"), "estimation": _section("estimation"),
                  "tune": _section("tune"), "bogus": _VALUES})


@FUZZ
@given(_SCENARIOS)
def test_fuzz_scenario_mappings(data):
    try:
        smcde.scenario_from_dict(data)
    except ScenarioError:
        pass


@FUZZ
@given(st.text(max_size=300))
def test_fuzz_scenario_files(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_text(text, encoding="utf-8")
    try:
        smcde.load_scenario(path)
    except ScenarioError:
        pass


_CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.integers(-1000, 1000).map(str), st.text(max_size=5),
                   st.sampled_from(["", " ", "nan", "inf", "1e400", "t", ";", "\t"]))
_HEADERS = st.lists(st.sampled_from(["t", "u", "y", "Y", "x_2", "x_3", "z", ""]), min_size=0,
                    max_size=5)


@FUZZ
@given(_HEADERS, st.lists(st.lists(_CELLS, max_size=6), max_size=8),
       st.sampled_from([",", ";", "\t"]))
def test_fuzz_csv_logs(tmp_path_factory, header, rows, sep):
    text = sep.join(header) + "\n" + "\n".join(sep.join(r) for r in rows)
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    path.write_text(text, encoding="utf-8")
    try:
        data = read_log(path, order=2)
    except DataError:
        return
    assert all(math.isfinite(v) for v in data.t)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_fuzz_csv_bytes(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    path.write_bytes(raw)
    try:
        read_log(path, order=2)
    except DataError:
        pass
