"""Files: the scenario a user writes and the documents the pipeline hands from step to step.

Scenario (:mod:`~quadsafe_ros.files.scenario`)
    load_scenario, scenario_from_mapping, shipped_scenarios, Scenario, ScenarioError
    check_margin                the margin p_safe against the domain, target and start (3.1)-(3.4)
Roster (:mod:`~quadsafe_ros.files.roster`): several vehicles in one room
    load_roster, Roster, RosterVehicle, RosterError
    roster_reference            ``ROSTER#NAME``, the scenario reference load_scenario reads for a vehicle
GAINS.json (:mod:`~quadsafe_ros.files.gains_file`)
    load_gains, save_gains, gains_document, gains_from_document, GainsFile
PLAN.json (:mod:`~quadsafe_ros.files.plan_file`)
    load_plan, save_plan, Plan, PlanError, scenario_digest
The scenario a plan is checked against (:mod:`~quadsafe_ros.files.plan_scenario`)
    plan_scenario               the file the plan names (its embedded copy must equal it) or --scenario
    scenario_differences        the dotted keys where two scenario mappings differ
Writing (:mod:`~quadsafe_ros.files.atomic`)
    write_json_atomic           the one atomic JSON writer (temporary file, then rename)
Reading with bounded resources (:mod:`~quadsafe_ros.files.bounded`)
    read_text, load_json, load_yaml, compose_yaml, BoundedLoader
                                size, UTF-8, nesting, YAML alias expansion (counted before building)
A command's outputs (:mod:`~quadsafe_ros.files.outputs`)
    RunOutputs                  checked before the work, staged, renamed into place only on success
    check_output_file, check_output_folder, OutputPathError

Every loader refuses bad input with an error that names the file, the key and the problem.
"""

from quadsafe_ros.files.atomic import write_json_atomic
from quadsafe_ros.files.bounded import BoundedLoader, compose_yaml, load_json, load_yaml, read_text
from quadsafe_ros.files.gains_file import GainsFile, gains_document, gains_from_document, load_gains, save_gains
from quadsafe_ros.files.outputs import OutputPathError, RunOutputs, check_output_file, check_output_folder
from quadsafe_ros.files.plan_file import Plan, PlanError, load_plan, save_plan, scenario_digest
from quadsafe_ros.files.plan_scenario import plan_scenario, scenario_differences
from quadsafe_ros.files.roster import Roster, RosterError, RosterVehicle, load_roster, roster_reference
from quadsafe_ros.files.scenario import (
    Scenario,
    ScenarioError,
    check_margin,
    load_scenario,
    scenario_from_mapping,
    shipped_scenarios,
)

__all__ = [
    "BoundedLoader",
    "GainsFile",
    "OutputPathError",
    "Plan",
    "PlanError",
    "Roster",
    "RosterError",
    "RosterVehicle",
    "RunOutputs",
    "Scenario",
    "ScenarioError",
    "check_margin",
    "check_output_file",
    "check_output_folder",
    "compose_yaml",
    "gains_document",
    "gains_from_document",
    "load_gains",
    "load_json",
    "load_plan",
    "load_roster",
    "load_scenario",
    "load_yaml",
    "plan_scenario",
    "read_text",
    "roster_reference",
    "save_gains",
    "save_plan",
    "scenario_differences",
    "scenario_digest",
    "scenario_from_mapping",
    "shipped_scenarios",
    "write_json_atomic",
]
