"""Helpers of the command line: range-checked integer options, ``--max-memory``, the
memory check before a run, default output folders, and the one-line message of an error
that is not an :class:`~smcde.errors.SmcdeError`."""

from __future__ import annotations

import argparse
import csv
import math
import re
from collections.abc import Callable
from pathlib import Path

from ..runtime.resources import MemoryEstimate, check_memory, estimation_bytes, parse_size

__all__ = ["DEFAULT_ROOT", "OneLineParser", "at_least", "add_max_memory", "seconds",
           "check_run_memory", "default_out", "folder_name", "memory_size", "unexpected"]

#: Where the default output folders go; nothing derived from a scenario leaves it.
DEFAULT_ROOT = Path("smcde-out")

_MAX_NAME = 80
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line usage error: ``smcde simulate: error: ...`` and exit 2.

    The usage text (several lines for the larger commands) is left to ``--help``.
    """

    def error(self, message: str):
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def at_least(minimum: int, maximum: Callable[[], int] | None = None,
             why: str = "") -> Callable[[str], int]:
    """An argparse ``type=``: an integer >= ``minimum`` (and <= ``maximum()``, with the
    reason ``why``), else argparse's usage error (exit 2).

    argparse prefixes the message with the flag: ``argument --repeats: expected an
    integer >= 1, got '0'``.
    """
    def parse(text: str) -> int:
        top = None if maximum is None else maximum()
        expected = f"an integer >= {minimum}" if top is None else \
            f"an integer from {minimum} to {top}{why}"
        try:
            value = int(text) if len(text) <= 30 else None
        except ValueError:
            value = None
        if value is None or value < minimum or (top is not None and value > top):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text[:40]!r}")
        return value
    parse.__name__ = f"integer >= {minimum}"
    return parse


def memory_size(text: str) -> int:
    """An argparse ``type=``: a size such as ``4G``, ``512M`` or bytes (powers of 1024)."""
    try:
        return parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_max_memory(parser: argparse.ArgumentParser) -> None:
    """The ``--max-memory`` and ``--max-time`` options of a command that runs simulations."""
    parser.add_argument("--max-memory", type=memory_size, default=None, metavar="SIZE",
                        help="refuse a run predicted to need more memory, e.g. 4G or 512M "
                             "(default: half the physical memory)")
    parser.add_argument("--max-time", type=seconds, default=None, metavar="SECONDS",
                        help="refuse a run predicted (from a short calibration run) to take "
                             "longer; a run predicted over a minute is stated before it "
                             "starts either way")


def seconds(text: str) -> float:
    """An argparse ``type=``: a positive, finite number of seconds."""
    try:
        value = float(text) if len(text) <= 40 else math.nan
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got "
                                         f"{text[:40]!r}")
    return value


def check_run_memory(scenario, stage: MemoryEstimate | None = None) -> None:
    """Refuse a command whose largest stage is predicted above the memory limit.

    ``stage`` is the run itself; with ``controller.b_hat = "estimate"`` the estimation that
    comes first is a stage too. Called before anything proportional to the run is allocated.
    """
    stages = [] if stage is None else [stage]
    if scenario.controller.b_hat == "estimate":
        stages.append(estimation_bytes(scenario))
    check_memory(*stages)


def folder_name(name: str) -> str:
    """A single safe path component derived from a scenario name.

    Keeps ``[A-Za-z0-9._-]`` and replaces every other character (separators, NUL,
    newlines, spaces, non-ASCII) by ``_``; strips leading dots (no ``..``, no hidden
    folder); caps the length at 80; an empty result becomes ``"unnamed"``.

    Examples
    --------
    >>> folder_name("../../../trav")
    '_.._.._trav'
    >>> folder_name("..")
    'unnamed'
    """
    safe = _UNSAFE.sub("_", str(name)).lstrip(".")[:_MAX_NAME]
    return safe or "unnamed"


def default_out(scenario_name: str, suffix: str = "") -> Path:
    """``smcde-out/<safe name>[-suffix]``: always one folder directly inside ``smcde-out``."""
    return DEFAULT_ROOT / (folder_name(scenario_name) + (f"-{suffix}" if suffix else ""))


#: Errors that bad input can still cause below smcde's own checks (exit 2); anything
#: else in :data:`UNEXPECTED` is a failed run (exit 1).
_INPUT_LIKE = (OSError, UnicodeError, csv.Error, RecursionError, ValueError, OverflowError)
UNEXPECTED = (*_INPUT_LIKE, MemoryError)


def unexpected(exc: BaseException) -> tuple[str, int]:
    """One line ``<class>: <message>`` and the exit status of an error smcde did not name."""
    text = " ".join(str(exc).split())  # one line, whatever the message holds
    if len(text) > 300:
        text = text[:297] + "..."
    kind = type(exc)
    module = kind.__module__.lstrip("_")  # _csv.Error -> csv.Error
    name = kind.__name__ if module == "builtins" else f"{module}.{kind.__name__}"
    status = 2 if isinstance(exc, _INPUT_LIKE) else 1
    return (f"{name}: {text}" if text else name), status
