"""Files: the scenario a user writes and the documents the pipeline hands from step to step.

Scenario (:mod:`~quadsafe_ros.files.scenario`)
    load_scenario, scenario_from_mapping, shipped_scenarios, Scenario, ScenarioError
    check_margin                the margin p_safe against the domain, target and start (3.1)-(3.4)
GAINS.json (:mod:`~quadsafe_ros.files.gains_file`)
    load_gains, save_gains, gains_document, gains_from_document, GainsFile
PLAN.json (:mod:`~quadsafe_ros.files.plan_file`)
    load_plan, save_plan, Plan, PlanError
Writing (:mod:`~quadsafe_ros.files.atomic`)
    write_json_atomic           the one atomic JSON writer (temporary file, then rename)

Every loader refuses bad input with an error that names the file, the key and the problem.
"""

from quadsafe_ros.files.atomic import write_json_atomic
from quadsafe_ros.files.gains_file import GainsFile, gains_document, gains_from_document, load_gains, save_gains
from quadsafe_ros.files.plan_file import Plan, PlanError, load_plan, save_plan
from quadsafe_ros.files.scenario import (
    Scenario,
    ScenarioError,
    check_margin,
    load_scenario,
    scenario_from_mapping,
    shipped_scenarios,
)

__all__ = [
    "GainsFile",
    "Plan",
    "PlanError",
    "Scenario",
    "ScenarioError",
    "check_margin",
    "gains_document",
    "gains_from_document",
    "load_gains",
    "load_plan",
    "load_scenario",
    "save_gains",
    "save_plan",
    "scenario_from_mapping",
    "shipped_scenarios",
    "write_json_atomic",
]
