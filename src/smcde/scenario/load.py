"""Reading scenarios: TOML files and the built-in scenarios of ``scenario/builtin``."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from ..errors import ScenarioError
from .rules import suggest
from .spec import Scenario, scenario_from_dict

__all__ = ["load_scenario", "builtin_scenarios", "builtin_text"]


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    return resources.files("smcde.scenario").joinpath("builtin", f"{name}.toml").read_text(
        encoding="utf-8")


def builtin_scenarios() -> dict[str, str]:
    """Names and one-line descriptions of the built-in scenarios."""
    out = {}
    folder = resources.files("smcde.scenario").joinpath("builtin")
    for entry in sorted(folder.iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(data.get("description", ""))
    return out


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load and validate a scenario from a TOML file or a built-in name.

    Parameters
    ----------
    path_or_name : str or Path
        A path to a ``.toml`` file, or a built-in name (see :func:`builtin_scenarios`).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        If the file does not exist, is not TOML, or any key is invalid; all problems
        are listed together.

    Examples
    --------
    >>> load_scenario("paper-motor").plant.b
    23.0
    """
    text, source = _read_source(path_or_name)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    return scenario_from_dict(data, source=source)


def _read_source(path_or_name: str | Path) -> tuple[str, str]:
    path = Path(path_or_name)
    if path.is_file():
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"cannot read the file: {exc}", source=str(path)) from None
    name = str(path_or_name)
    names = builtin_scenarios()
    if name in names:
        return builtin_text(name), f"built-in:{name}"
    hint = suggest(name, names)
    raise ScenarioError(
        f"{name!r} is neither a file nor a built-in scenario ({', '.join(names)}){hint}"
    )
