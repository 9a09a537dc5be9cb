"""The ``smcde`` command line (see :func:`smcde.cli.main.main`)."""

from .main import main

__all__ = ["main"]
