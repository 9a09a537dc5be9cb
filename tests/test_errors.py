"""The error types: messages name the key, the place and what was expected."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import smcde
from smcde import errors
from smcde.errors import (
    DataError,
    EstimationError,
    ExpressionError,
    Finding,
    FolderError,
    OutputDirError,
    ResumeError,
    ScenarioError,
    SimulationError,
)


def test_one_problem_is_one_line_with_the_source():
    err = ScenarioError(Finding("plant.b", "= 0 is invalid"), source="a.toml")
    assert str(err) == "a.toml: plant.b: = 0 is invalid"


def test_several_problems_are_listed_under_the_source():
    err = ScenarioError([Finding("plant.b", "x"), Finding("plant.u_max", "y")], source="a.toml")
    assert str(err) == "invalid scenario a.toml:\n  plant.b: x\n  plant.u_max: y"


def test_expression_error_shows_the_position_and_a_short_text():
    err = ExpressionError("plant.f", "x" * 100, "unknown name", 3)
    assert str(err).startswith("plant.f: unknown name at position 3 in expression 'xxx")
    assert "..." in str(err)


def test_data_error_names_file_line_and_column():
    assert str(DataError("run.csv", "nan is not finite", line=3, column="u")) == \
        "run.csv, line 3, column 'u': nan is not finite"


def _exception_classes() -> dict[str, type]:
    """Every exception class defined in a module of the package, by qualified name."""
    found = {}
    for info in pkgutil.walk_packages(smcde.__path__, "smcde."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) \
                    and obj.__module__ == info.name:
                found[f"{info.name}.{name}"] = obj
    return found


def test_every_error_class_is_defined_in_errors_and_is_an_smcde_error():
    classes = _exception_classes()
    assert classes, "the walk found no exception class at all"
    elsewhere = [name for name in classes if not name.startswith("smcde.errors.")]
    assert elsewhere == [], f"error classes outside smcde.errors: {elsewhere}"
    exported = {name for name in errors.__all__ if issubclass(getattr(errors, name), Exception)}
    assert {cls.__name__ for cls in classes.values()} == exported
    for cls in classes.values():
        assert issubclass(cls, errors.SmcdeError), cls


@pytest.mark.parametrize(("error", "status"), [
    (ScenarioError("plant.b: = 0 is invalid"), 2), (DataError("a.csv", "empty"), 2),
    (OutputDirError("out", "not empty"), 2), (FolderError("cp", "is a symbolic link"), 2),
    (ResumeError("cannot resume: no partial results"), 2),
    (SimulationError("the run diverged"), 1), (EstimationError("J is not finite"), 1)],
    ids=lambda v: type(v).__name__ if isinstance(v, Exception) else str(v))
def test_the_exit_status_follows_the_kind_of_error(error, status):
    from smcde.cli.main import _explain

    assert _explain(error)[1] == status
