"""The error types smcde raises at its public boundary.

Every error that bad input can cause is one of these, so a caller (and the CLI)
can catch :class:`SmcdeError` and show the message without a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "ScaleWarning",
    "Finding",
    "SmcdeError",
    "ScenarioError",
    "ExpressionError",
    "ArgumentError",
    "SimulationError",
    "DataError",
    "OutputError",
    "OutputDirError",
    "FolderError",
    "FolderLockedError",
    "ResumeError",
    "EstimationError",
    "DependencyError",
    "Interrupted",
    "FigureWarning",
]


class SmcdeError(Exception):
    """Base class of every error smcde raises for bad input or a failed run."""


@dataclass(frozen=True)
class Finding:
    """One problem found in a scenario: the key, what is wrong, and what was expected.

    (Not :class:`smcde.Problem`, the resolved problem a scenario becomes.)
    """

    key: str
    message: str

    def __str__(self) -> str:
        return f"{self.key}: {self.message}" if self.key else self.message


class ScenarioError(SmcdeError, ValueError):
    """A scenario (file or mapping) is invalid.

    Parameters
    ----------
    problems : list of Finding or str
        Every problem found; the message lists them one per line.
    source : str, optional
        The file or built-in name the scenario came from.
    """

    def __init__(self, problems: list[Finding] | Finding | str, source: str | None = None):
        if isinstance(problems, (str, Finding)):
            problems = [problems if isinstance(problems, Finding) else Finding("", problems)]
        self.problems: list[Finding] = list(problems)
        self.source = source
        head = f"invalid scenario {source}:\n" if source and len(self.problems) > 1 else ""
        prefix = f"{source}: " if source and len(self.problems) == 1 else ""
        body = "\n".join(f"  {p}" if head else str(p) for p in self.problems)
        super().__init__(head + prefix + body)


class ExpressionError(ScenarioError):
    """An expression (f, d, y_d) is not in the accepted grammar.

    Parameters
    ----------
    key : str
        The scenario key that held the expression, e.g. ``plant.f``.
    text : str
        The expression text.
    reason : str
        What is wrong.
    position : int, optional
        0-based character offset of the offending part, when known.
    """

    def __init__(self, key: str, text: str, reason: str, position: int | None = None):
        self.key = key
        self.text = text
        self.reason = reason
        self.position = position
        where = f" at position {position}" if position is not None else ""
        shown = text if len(text) <= 80 else text[:77] + "..."
        super().__init__(Finding(key, f"{reason}{where} in expression {shown!r}"))


class ArgumentError(ScenarioError, TypeError):
    """An argument of a public function has the wrong type or value (input, like a bad
    scenario key: a ScenarioError, and a TypeError too). Raised by :mod:`smcde.runtime.arguments`.

    Parameters
    ----------
    name : str
        The argument, e.g. ``samples`` or ``variants['plant.b']``.
    value : object
        What was given (shown as a repr of at most 60 characters, with its type unless
        the repr shows it).
    expected : str
        What was expected, e.g. ``an integer >= 1``.
    """

    def __init__(self, name: str, value: object, expected: str):
        self.name, self.value, self.expected = name, value, expected
        try:
            shown = repr(value)
        except Exception:  # a repr that fails says nothing more than the type does
            shown = "?"
        shown = " ".join(shown.split())
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        plain = (type(None), bool, int, float, complex, str, bytes, list, tuple, dict)
        kind = "" if type(value) in plain else f" ({type(value).__name__})"  # what repr hides
        super().__init__(Finding(name, f"= {shown}{kind}: expected {expected}"))
        self.args = (f"{name} {self.problems[0].message}",)

    def __str__(self) -> str:
        return self.args[0]


class SimulationError(SmcdeError, RuntimeError):
    """A closed-loop run failed, e.g. the state became non-finite or ran away."""


class DataError(SmcdeError, ValueError):
    """A data file (CSV log) is missing, malformed or unusable.

    Parameters
    ----------
    path : str
        The file.
    message : str
        What is wrong and what was expected.
    line, column : optional
        1-based line number and the column name, when the problem has a place.
    """

    def __init__(self, path: str, message: str, line: int | None = None,
                 column: str | None = None):
        self.path, self.line, self.column = str(path), line, column
        where = str(path) + (f", line {line}" if line is not None else "") + \
            (f", column {column!r}" if column is not None else "")
        super().__init__(f"{where}: {message}")


class OutputError(SmcdeError):
    """An output or partial-results folder cannot be used as asked (exit status 2)."""


class OutputDirError(OutputError, FileExistsError):
    """The output folder exists and is not empty (and ``force`` was not given), is a file,
    or cannot be created or written to.

    Attributes
    ----------
    path : Path
    reason : str
        ``"not a folder"``, ``"not empty"`` or ``"not writable"``.
    detail : str
        For ``"not writable"``: the operating system's reason (e.g. ``Permission denied``).
    """

    def __init__(self, path: object, reason: str, detail: str = ""):
        from pathlib import Path

        self.path, self.reason, self.detail = Path(path), reason, detail
        what = {"not a folder": "exists and is not a folder",
                "not writable": f"cannot be created or written to ({detail})"}.get(
            reason, "folder is not empty; overwrite its files with force=True, or choose "
                    "another folder")
        super().__init__(f"output folder {path}: {what}")


class FolderError(OutputError):
    """A folder smcde must not write to or remove: e.g. a partial-results folder it did not
    make (no smcde manifest, a file of someone else's in it) or a symbolic link.

    Parameters
    ----------
    path : str or Path
        The folder.
    message : str
        What is wrong and what to do.
    what : str
        How the folder is named in the message.
    """

    def __init__(self, path: object, message: str, what: str = "folder"):
        self.path = path
        super().__init__(f"{what} {path}: {message}")


class FolderLockedError(FolderError):
    """The output folder is in use by another smcde run (it holds the folder's lock).

    Attributes
    ----------
    path : Path
    pid : int or None
        The process id the holder wrote into the lock file (None if unreadable).
    """

    def __init__(self, path: object, pid: int | None):
        self.pid = pid
        holder = f"PID {pid}" if pid is not None else "PID unknown"
        super().__init__(path, f"in use by another smcde run ({holder}); wait until it "
                               "ends or choose another output folder", what="output folder")


class ResumeError(SmcdeError, ValueError):
    """Partial results cannot be resumed (none there, made with other settings, or not
    intact); exit status 2."""


class EstimationError(SmcdeError, RuntimeError):
    """An estimation failed (J not finite, or every candidate failed)."""


class DependencyError(SmcdeError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class Interrupted(SmcdeError):
    """Ctrl-C or SIGTERM during a long run; the message says where the partial results are
    (the command line exits with status 130)."""


class FigureWarning(SmcdeError, UserWarning):
    """A figure could not be drawn or saved (a warning, not raised): the run's data files
    are written all the same (:func:`smcde.reports.plots.drawn`)."""


class ScaleWarning(SmcdeError, UserWarning):
    """A scenario value off the scale of its signal by orders of magnitude, yet below
    what is refused (:func:`smcde.scenario.value_checks.scale_findings`): a sensor
    error large against the signal's range, a ``reference.mu`` above the reference's
    range, a limit far beyond what the reference needs (a unit mistake, e.g. micrometres
    given in metres). The message names the key, its value and the signal's range."""
