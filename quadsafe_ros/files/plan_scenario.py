"""The scenario a plan is checked against: the file it names, never only the copy it embeds.

A PLAN.json embeds its scenario (``scenario.content``) so that it stays readable when the file
moves, but a copy inside the file under test proves nothing: a plan for ``lab`` with the pillar
deleted from its embedded copy passed every claim (issue 12, finding 2). ``quadsafe verify`` and
``quadsafe certify`` therefore take the scenario from :func:`plan_scenario`:

- with ``--scenario FILE``: that file wins (the embedded copy is not used; a difference is noted);
- otherwise the file the plan names (``scenario.source``, as given to ``quadsafe plan``; a
  relative path is also looked up next to the plan), which must exist and whose content must
  equal the embedded copy key by key: the refusal names the first differing keys
  (e.g. ``obstacles``: the file has 1 entry, the plan's copy 0);
- a plan that names no file is refused (give ``--scenario``).

Plans record ``scenario.sha256`` (:func:`scenario_digest` of the content, written by
:meth:`Plan.to_json`); an embedded copy that does not match its recorded digest was edited
after planning and is refused by name. Plans written before the digest existed are still read:
they are checked against the file by content, with a note saying so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadsafe_ros.files.plan_file import Plan, PlanError, scenario_digest
from quadsafe_ros.files.scenario import Scenario, ScenarioError, load_scenario, scenario_from_mapping

__all__ = ["NO_SOURCE", "plan_scenario", "scenario_differences", "scenario_digest"]

NO_SOURCE = ("", "(unknown)")
"""``scenario.source`` values that name no file."""


def _same_number(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


def scenario_differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two scenario mappings differ (``a`` the file's, ``b`` the plan's), with what differs."""
    out: list[str] = []
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for k in sorted(set(a) | set(b), key=str):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in b:
                out.append(f"{key} (only in the file)")
            elif k not in a:
                out.append(f"{key} (only in the plan's copy)")
            else:
                out.extend(scenario_differences(a[k], b[k], key))
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{prefix} (the file has {len(a)} entries, the plan's copy {len(b)})")
        else:
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                out.extend(scenario_differences(x, y, f"{prefix}[{i}]"))
    elif not _same_number(a, b):
        out.append(f"{prefix} (file {a!r}, plan's copy {b!r})")
    return out


def _find_file(source: str, plan_path: str | None) -> str:
    """The scenario file a plan names: the path as recorded, else next to the plan, else a shipped name."""
    candidates = [Path(source)]
    if plan_path is not None and not Path(source).is_absolute():
        candidates.append(Path(plan_path).parent / source)
    for c in candidates:
        if c.is_file():
            return str(c)
    p = Path(source)
    if p.parent.name == "scenarios" and p.parent.parent.name == "quadsafe_ros" and p.name.endswith(".yaml"):
        # a shipped scenario recorded by its install path on another machine (plans written before
        # portable_source): the shipped file of that name; its content is still checked key by key
        return p.name[: -len(".yaml")]
    return source  # load_scenario resolves a shipped name ("lab") or says what is missing


def plan_scenario(plan: Plan, override: str | None = None, plan_path: str | None = None) -> tuple[Scenario, list[str]]:
    """The scenario to check ``plan`` against, and notes for the user (module docstring); PlanError if none.

    ``override`` is ``--scenario``; ``plan_path`` the plan file (for relative sources and messages).
    """
    where = plan_path or "the plan"
    notes: list[str] = []
    recorded = plan.scenario_sha256
    if recorded is not None and recorded != scenario_digest(plan.scenario):
        if override is None:
            raise PlanError(
                f"{where}: scenario.sha256",
                "does not match scenario.content: the embedded scenario was edited after planning",
            )
        notes.append("the plan's embedded scenario does not match its recorded sha256 (edited after planning)")
    if override is not None:
        scenario = load_scenario(override)
        diffs = scenario_differences(scenario.to_dict(), _normalised(plan))
        if diffs:
            notes.append(f"--scenario {override} differs from the plan's embedded copy at " + ", ".join(diffs[:5]))
        return scenario, notes
    source = plan.scenario_source
    if source in NO_SOURCE:
        raise PlanError(
            f"{where}: scenario.source",
            "names no scenario file: give --scenario FILE (the embedded copy alone proves nothing)",
        )
    try:
        scenario = load_scenario(_find_file(source, plan_path))
    except ScenarioError as exc:
        raise PlanError(
            f"{where}: scenario.source",
            f"names {source!r}, which cannot be read here ({exc.key}: {exc.problem}); give --scenario FILE",
        ) from None
    diffs = scenario_differences(scenario.to_dict(), _normalised(plan))
    if diffs:
        shown = ", ".join(diffs[:5]) + (f" and {len(diffs) - 5} more" if len(diffs) > 5 else "")
        raise PlanError(
            f"{where}: scenario.content",
            f"differs from the scenario file {source} at {shown}: the plan is not for that file "
            "(re-plan, or give --scenario FILE to check it against another one)",
        )
    if recorded is None:
        notes.append(
            "the plan records no scenario.sha256 (written by an older quadsafe): "
            f"its embedded scenario was checked against {source} key by key"
        )
    return scenario, notes


def _normalised(plan: Plan) -> dict[str, Any]:
    """The embedded copy as a scenario mapping after validation (defaults filled in, as the file's is)."""
    try:
        return scenario_from_mapping(plan.scenario, f"{plan.scenario_source} (embedded in the plan)").to_dict()
    except ScenarioError as exc:
        raise PlanError(f"scenario.content.{exc.key}", exc.problem) from None
