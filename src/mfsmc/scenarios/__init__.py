"""Scenario files (TOML) and the thesis's ten cases shipped as scenarios."""

from mfsmc.scenarios.loader import (
    THESIS_CASES,
    Scenario,
    ScenarioError,
    load_scenario,
    load_scenario_or_case,
    parse_scenario,
    thesis_case,
    thesis_case_ids,
)

__all__ = ["THESIS_CASES", "Scenario", "ScenarioError", "load_scenario", "load_scenario_or_case", "parse_scenario", "thesis_case", "thesis_case_ids"]
