"""Scenario files: a task and its closed-loop settings, read and validated (the application
layer above ``uamkit.tasks`` and ``uamkit.sim``)."""

from uamkit.scenario.parse import (
    Scenario,
    builtin_models,
    load_scenario,
    parse_scenario,
    scenario_path,
    shipped_scenarios,
)

__all__ = [
    "Scenario",
    "builtin_models",
    "load_scenario",
    "parse_scenario",
    "scenario_path",
    "shipped_scenarios",
]
