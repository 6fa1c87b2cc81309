"""Scenario files for the CLI tests: a small open room, changed per test."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def write_open_room(path: Path, **changes: Any) -> Path:
    """A 4 m room with no obstacles, start (0.6, 0.6, 1), target the far corner; top-level keys replaced by ``changes``."""
    doc: dict[str, Any] = {
        "domain": {"lower": [0, 0, 0], "upper": [4, 4, 4]},
        "start": [0.6, 0.6, 1.0],
        "target": {"lower": [3, 3, 3], "upper": [4, 4, 4]},
        "obstacles": [],
        "planner": {"max_vertices": 150},
    }
    doc.update(changes)
    path.write_text(yaml.safe_dump(doc))
    return path
