"""The error types: messages name the key, the place and what was expected."""

from __future__ import annotations

import pytest

from smcde.errors import (
    DataError,
    EstimationError,
    ExpressionError,
    Problem,
    ResumeError,
    ScenarioError,
    SimulationError,
    SmcdeError,
)


def test_one_problem_is_one_line_with_the_source():
    err = ScenarioError(Problem("plant.b", "= 0 is invalid"), source="a.toml")
    assert str(err) == "a.toml: plant.b: = 0 is invalid"


def test_several_problems_are_listed_under_the_source():
    err = ScenarioError([Problem("plant.b", "x"), Problem("plant.u_max", "y")], source="a.toml")
    assert str(err) == "invalid scenario a.toml:\n  plant.b: x\n  plant.u_max: y"


def test_expression_error_shows_the_position_and_a_short_text():
    err = ExpressionError("plant.f", "x" * 100, "unknown name", 3)
    assert str(err).startswith("plant.f: unknown name at position 3 in expression 'xxx")
    assert "..." in str(err)


def test_data_error_names_file_line_and_column():
    assert str(DataError("run.csv", "nan is not finite", line=3, column="u")) == \
        "run.csv, line 3, column 'u': nan is not finite"


@pytest.mark.parametrize("cls", [ScenarioError, DataError, ExpressionError, SimulationError,
                                 ResumeError, EstimationError], ids=lambda c: c.__name__)
def test_every_error_is_an_smcde_error(cls):
    assert issubclass(cls, SmcdeError)
