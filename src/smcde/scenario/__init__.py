"""Scenarios: the TOML schema and its rules, safe expressions, the built-in scenarios.

The first layer: text in, a validated frozen :class:`Scenario` out, with every
expression parsed once (kept in ``Scenario.parsed``).
"""

from .load import builtin_scenarios, builtin_text, load_scenario
from .spec import Scenario, scenario_from_dict

__all__ = ["Scenario", "builtin_scenarios", "builtin_text", "load_scenario",
           "scenario_from_dict"]
