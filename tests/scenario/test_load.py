"""Reading scenarios (smcde.scenario.load): built-ins, files, and the parsed expressions."""

from __future__ import annotations

import pathlib
import time
import tomllib

import pytest
import sympy as sp

import smcde
from smcde.errors import ScenarioError
from smcde.scenario.expressions import Expression
from smcde.scenario.load import (
    builtin_scenarios,
    builtin_text,
    check_toml_bounds,
    load_scenario,
)

from ..conftest import MINIMAL

BUILTINS = ["liu-motor", "paper-motor", "paper-motor-feasible", "third-order"]
T = sp.Symbol("t", real=True)



def test_builtin_scenarios_lists_the_four_builtins_with_descriptions():
    names = builtin_scenarios()
    assert sorted(names) == BUILTINS
    assert all(isinstance(d, str) and d for d in names.values())


@pytest.mark.parametrize("name", BUILTINS, ids=BUILTINS)
def test_builtin_text_is_toml_of_that_scenario(name):
    data = tomllib.loads(builtin_text(name))
    assert data["name"] == name
    assert data["description"] == builtin_scenarios()[name]
    scenario = load_scenario(name)
    assert scenario.source == f"built-in:{name}"
    assert scenario == smcde.scenario_from_dict(data, source=f"built-in:{name}")


@pytest.mark.parametrize(
    ("name", "close"),
    [("paper-moter", "paper-motor"), ("third_order", "third-order"), ("liu-motr", "liu-motor")],
    ids=["paper-moter", "third_order", "liu-motr"],
)
def test_missing_name_suggests_a_close_builtin(name, close):
    with pytest.raises(ScenarioError, match=rf"{name!r} is neither a file nor a built-in "
                       rf"scenario \(.*\); did you mean {close!r}\?"):
        load_scenario(name)


def test_missing_name_far_from_every_builtin_lists_them_without_a_guess():
    with pytest.raises(ScenarioError, match=r"neither a file nor a built-in scenario "
                       r"\(liu-motor, .*third-order\)$"):
        load_scenario("zzzz")


def test_missing_file_is_named(tmp_path):
    missing = tmp_path / "nowhere.toml"
    with pytest.raises(ScenarioError, match="nowhere.toml' is neither a file"):
        load_scenario(missing)


def test_not_toml_file_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[plant\norder = 2\n")
    with pytest.raises(ScenarioError, match=r"broken.toml: not valid TOML: ") as info:
        load_scenario(path)
    assert info.value.source == str(path)


def test_file_that_is_not_utf8_cannot_be_read(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(MINIMAL.encode() + b'description = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match=r"latin1.toml: cannot read the file: .*utf-8"):
        load_scenario(path)


def test_unreadable_file_is_explained(tmp_path, monkeypatch):
    path = tmp_path / "locked.toml"
    path.write_text(MINIMAL)

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self))

    # chmod 000 does not stop root, so make reading fail the way it would.
    monkeypatch.setattr(pathlib.Path, "open", refuse)
    with pytest.raises(ScenarioError, match=r"locked.toml: cannot read the file: .*Permission "
                       r"denied"):
        load_scenario(path)


def test_a_file_and_its_name_as_string_load_alike(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(MINIMAL)
    assert load_scenario(path) == load_scenario(str(path))


@pytest.mark.parametrize("name", BUILTINS, ids=BUILTINS)
def test_parsed_holds_each_expression_once_and_n_plus_1_derivatives(name):
    scenario = load_scenario(name)
    parsed = scenario.parsed
    n = scenario.plant.order
    assert set(parsed) == {"plant.f", "plant.disturbance", "reference.y_d",
                           "reference.derivatives"}  # built-ins use a named excitation
    for key, text in (("plant.f", scenario.plant.f),
                      ("plant.disturbance", scenario.plant.disturbance),
                      ("reference.y_d", scenario.reference.y_d)):
        assert isinstance(parsed[key], Expression)
        assert (parsed[key].key, parsed[key].text) == (key, text)
    derivs = parsed["reference.derivatives"]
    assert len(derivs) == n + 1
    assert derivs[0] == parsed["reference.y_d"].expr
    for i in range(1, n + 1):  # each is the time derivative of the one before (SymPy)
        assert sp.simplify(derivs[i] - sp.diff(derivs[i - 1], T)) == 0


def test_parsed_derivatives_of_sin_t_are_analytic():
    derivs = load_scenario("third-order").parsed["reference.derivatives"]
    assert derivs == (sp.sin(T), sp.cos(T), -sp.sin(T), -sp.cos(T))


def test_parsed_holds_an_expression_excitation(tmp_path):
    path = tmp_path / "excited.toml"
    path.write_text(MINIMAL + '[estimation]\nexcitation = "0.5*sin(3*t)"\n')
    parsed = load_scenario(path).parsed
    excitation = parsed["estimation.excitation"]
    assert isinstance(excitation, Expression)
    assert excitation.key == "estimation.excitation"
    assert sp.simplify(excitation.expr - sp.Rational(1, 2) * sp.sin(3 * T)) == 0


@pytest.mark.parametrize("excitation", ["multisine", "prbs"], ids=["multisine", "prbs"])
def test_named_excitation_is_not_parsed(tmp_path, excitation):
    path = tmp_path / "named.toml"
    path.write_text(MINIMAL + f'[estimation]\nexcitation = "{excitation}"\n')
    assert "estimation.excitation" not in load_scenario(path).parsed


def test_bad_expression_excitation_is_reported_with_its_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(MINIMAL + '[estimation]\nexcitation = "x1 + t"\n')
    with pytest.raises(ScenarioError, match=r"estimation.excitation: state 'x1' is not "
                       r"allowed here"):
        load_scenario(path)


# Bounds before the TOML parser (issue 13 point 5): size, nesting, dotted keys.

def test_file_above_the_size_limit_is_refused_without_reading_it(tmp_path):
    path = tmp_path / "huge.toml"
    with path.open("wb") as handle:  # sparse: 4 GiB on paper, nothing on disk
        handle.truncate(4 * 2**30)
    with pytest.raises(ScenarioError, match=r"huge.toml: the file is larger than 1024 KiB, "
                                            r"the limit for a scenario file"):
        load_scenario(path)


def test_long_dotted_header_is_refused_at_once(tmp_path):
    """A 200 KB dotted header took the parser 22 s."""
    path = tmp_path / "dotted.toml"
    path.write_text(MINIMAL + "[" + ".".join(["a"] * 100_000) + "]\nx = 1\n")
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=rf"line {MINIMAL.count(chr(10)) + 1}: a dotted "
                                            r"key of more than 8 parts"):
        load_scenario(path)
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize("value", ["[" * 50_000 + "]" * 50_000,
                                   "{a = " * 50_000 + "1" + "}" * 50_000,
                                   "[{a = [" * 20 + "]}]" * 20],
                         ids=["arrays-50k", "inline-tables-50k", "mixed"])
def test_deep_nesting_is_refused(tmp_path, value):
    """50 000 nested arrays made the parser raise RecursionError."""
    path = tmp_path / "deep.toml"
    path.write_text(f"deep = {value}\n" + MINIMAL)
    with pytest.raises(ScenarioError, match=r"deep.toml: line 1: arrays or inline tables "
                                            r"nested deeper than 32 levels"):
        load_scenario(path)


@pytest.mark.parametrize("key", ["a.b.c.d.e.f.g.h.i = 1", "[a.b.c.d.e.f.g.h.i]",
                                 "x = {a.b.c.d.e.f.g.h.i = 1}", '"a".b.c.d.e.f.g.h.\'i\' = 1'],
                         ids=["key", "header", "inline", "quoted-parts"])
def test_nine_dotted_parts_are_refused(key):
    with pytest.raises(ScenarioError, match="a dotted key of more than 8 parts"):
        check_toml_bounds(key)


@pytest.mark.parametrize("text", [
    'description = "' + "[{." * 200 + '"',
    "description = '" + "[{." * 200 + "'",
    'description = """\n' + "[\n{." * 200 + '\\"""x"""',
    "description = \'\'\'" + "[[[\n" * 100 + "\'\'\'",
    "# " + "[{." * 200,
    "x = [1.5, 2.5e-3, 1979-05-27T07:32:00.999, {a.b = 1.25, c = [[1.0]]}]\n[a.b.c.d.e.f.g.h]",
    'x = "a\\"[[[["\ny = 1',
], ids=["basic", "literal", "multi-basic", "multi-literal", "comment", "values", "escape"])
def test_brackets_and_dots_in_strings_comments_and_values_do_not_count(text):
    check_toml_bounds(text)
    tomllib.loads(text)  # the texts are valid TOML


@pytest.mark.parametrize("name", BUILTINS, ids=BUILTINS)
def test_builtin_scenarios_are_within_the_bounds(name):
    check_toml_bounds(builtin_text(name))
