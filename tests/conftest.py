"""Shared helpers: short versions of the built-in scenarios keep the suite fast."""

from __future__ import annotations

import pytest

import smcde

#: The smallest valid scenario file (order 2, defaults elsewhere), for tests of the loader.
MINIMAL = """
[plant]
order = 2
b = 4.0
u_max = 1.0
[reference]
y_d = "sin(t)"
[controller]
eta = 0.5
"""


def short(name: str, t_final: float = 2.0, **values) -> smcde.Scenario:
    """A built-in scenario cut to ``t_final`` seconds, with dotted-key overrides.

    Keyword names use ``__`` for the dot: ``plant__b=20.0`` sets ``plant.b``.
    """
    changes = {"simulation.t_final": t_final}
    changes.update({k.replace("__", "."): v for k, v in values.items()})
    return smcde.load_scenario(name).with_values(changes)


@pytest.fixture
def short_scenario():
    return short
