"""Reading scenarios: TOML files and the built-in scenarios of ``scenario/builtin``.

A scenario file is bounded before the TOML parser sees it: at most :data:`MAX_BYTES`
(1 MiB; a scenario is a few KiB), arrays and inline tables nested at most
:data:`MAX_DEPTH` deep (50 000 levels made the parser recurse until RecursionError), and
keys of at most :data:`MAX_KEY_PARTS` dotted parts (a 200 KB dotted header took the
parser 22 s). :func:`check_toml_bounds` is one linear pass over the text that knows
strings and comments, so brackets and dots inside them do not count.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from ..errors import ArgumentError, ScenarioError
from ..runtime.arguments import path
from .channels import ChannelsScenario, many_inputs
from .rules import suggest
from .spec import Scenario, scenario_from_dict

__all__ = ["load_scenario", "many_inputs_outputs", "builtin_scenarios", "builtin_text",
           "check_toml_bounds", "MAX_BYTES", "MAX_DEPTH", "MAX_KEY_PARTS"]

#: Largest scenario file read (bytes).
MAX_BYTES = 1024 * 1024
#: Deepest nesting of arrays and inline tables in a scenario file.
MAX_DEPTH = 32
#: Most parts of a dotted key (``a.b.c`` has 3), in a table header or before ``=``.
MAX_KEY_PARTS = 8


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    known = builtin_scenarios()
    if name not in known:  # also a name with a path in it, and a non-string
        raise ArgumentError("name", name, f"a built-in scenario: {', '.join(known)}")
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


def load_scenario(path_or_name: str | Path) -> Scenario | ChannelsScenario:
    """Load and validate a scenario from a TOML file or a built-in name.

    Parameters
    ----------
    path_or_name : str or Path
        A path to a ``.toml`` file, or a built-in name (see :func:`builtin_scenarios`).

    Returns
    -------
    Scenario or ChannelsScenario
        A :class:`~smcde.scenario.channels.ChannelsScenario` for a multi-input file
        (:mod:`smcde.scenario.channels`).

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
    path_or_name = path("path_or_name", path_or_name)
    text, source = _read_source(path_or_name)
    check_toml_bounds(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    return scenario_from_dict(data, source=source)


def many_inputs_outputs(path_or_name: str | Path) -> int:
    """m when the file or built-in name holds a multi-input scenario, else 0.

    Reads the TOML only (no validation): for a command that takes single-input
    scenarios to refuse a multi-input one by name before it loads it. A file that
    cannot be read or parsed gives 0 (loading it reports why).
    """
    try:
        text, _ = _read_source(path("path_or_name", path_or_name))
        check_toml_bounds(text)
        data = tomllib.loads(text)
    except (ScenarioError, ArgumentError, tomllib.TOMLDecodeError):
        return 0
    if not many_inputs(data):
        return 0
    outputs = data["plant"].get("outputs")
    return outputs if isinstance(outputs, int) and not isinstance(outputs, bool) else 1


def _read_source(path_or_name: str | Path) -> tuple[str, str]:
    path = Path(path_or_name)
    if path.is_file():
        try:
            with path.open("rb") as handle:
                raw = handle.read(MAX_BYTES + 1)  # never more, whatever the file's size
            if len(raw) > MAX_BYTES:
                raise ScenarioError(f"the file is larger than {MAX_BYTES // 1024} KiB, the limit "
                                    "for a scenario file (a scenario is a few KiB)",
                                    source=str(path))
            return raw.decode("utf-8"), str(path)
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


def check_toml_bounds(text: str, source: str | None = None) -> None:
    """Refuse TOML text above the size, nesting or dotted-key bounds, before parsing it.

    One pass over the characters: strings (basic, literal, multi-line) and comments are
    skipped, arrays and inline tables counted on a stack, and the dots of the key before
    ``=`` (or of a table header) counted. Malformed text that passes is left to the parser.

    Raises
    ------
    ScenarioError
        Above :data:`MAX_BYTES` characters, :data:`MAX_DEPTH` levels of nesting or
        :data:`MAX_KEY_PARTS` parts of a dotted key; the message gives the line.

    Examples
    --------
    >>> check_toml_bounds('a.b = [[1, 2], {c = "[[[["}]  # brackets in strings do not count')
    >>> check_toml_bounds("x = " + "[" * 40 + "]" * 40)
    Traceback (most recent call last):
    ...
    smcde.errors.ScenarioError: line 1: arrays or inline tables nested deeper than 32 levels
    """
    if len(text) > MAX_BYTES:
        raise ScenarioError(f"the text is larger than {MAX_BYTES // 1024} KiB, the limit for a "
                            "scenario file", source=source)
    stack: list[str] = []  # open "[" and "{" of values
    key, header, parts, line = True, False, 1, 1
    i, size = 0, len(text)
    while i < size:
        ch = text[i]
        if ch in "\"'":
            i, line = _skip_string(text, i, line)
            continue
        if ch == "#":
            end = text.find("\n", i)
            i = size if end < 0 else end
            continue
        if ch == "\n":
            line += 1
            if not stack:
                key, header, parts = True, False, 1
        elif key:
            if ch == ".":
                parts += 1
                if parts > MAX_KEY_PARTS:
                    raise ScenarioError(f"line {line}: a dotted key of more than "
                                        f"{MAX_KEY_PARTS} parts", source=source)
            elif ch == "=":
                key = False
            elif ch == "[" and not stack:
                header = True  # [table] or [[array of tables]]
            elif ch == "]" and header:
                key, header = False, False
            elif ch == "}" and stack:  # an empty inline table {}
                stack.pop()
                key = False
        elif ch in "[{":
            stack.append(ch)
            if len(stack) > MAX_DEPTH:
                raise ScenarioError(f"line {line}: arrays or inline tables nested deeper than "
                                    f"{MAX_DEPTH} levels", source=source)
            if ch == "{":
                key, parts = True, 1
        elif ch in "]}":
            if stack:
                stack.pop()
        elif ch == "," and stack and stack[-1] == "{":
            key, parts = True, 1
        i += 1


def _skip_string(text: str, i: int, line: int) -> tuple[int, int]:
    """Index after the string starting at ``i`` and the line number there."""
    quote = text[i]
    triple = text.startswith(quote * 3, i)
    if triple:
        end = text.find(quote * 3, i + 3)
        while quote == '"' and end > 0 and _escaped(text, end):
            end = text.find(quote * 3, end + 1)
        end = len(text) if end < 0 else end + 3
        while end < len(text) and text[end] == quote:  # up to two quotes end the content
            end += 1
        return end, line + text.count("\n", i, end)
    j = i + 1
    while j < len(text) and text[j] != quote and text[j] != "\n":
        j += 2 if quote == '"' and text[j] == "\\" else 1
    return min(j + 1, len(text)) if j < len(text) and text[j] == quote else j, line


def _escaped(text: str, index: int) -> bool:
    """Whether the character at ``index`` follows an odd number of backslashes."""
    count = 0
    while index - count - 1 >= 0 and text[index - count - 1] == "\\":
        count += 1
    return count % 2 == 1
