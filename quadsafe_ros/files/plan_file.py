"""PLAN.json: a self-contained mission plan (safe tube, Bezier trajectory, bound inputs).

A plan records everything needed to fly the mission and to re-check its claims
without the planner (:func:`~quadsafe_ros.planning.verifier.verify_plan`)::

    {"format": "quadsafe-plan", "version": 1,
     "scenario": {"source": "seed_5m.yaml", "name": "seed_5m", "sha256": "...",   # the file it is for
                  "content": {...the scenario as a mapping...}},
     "margin": 0.2121,                      # p_safe of (3.1)-(3.4), normally L_p
     "tube": [{"center": [x, y, z], "radius": [rx, ry, rz]}, ...],        # (3.7)
     "trajectory": {"durations": [...], "control_points": [[[x, y, z], ...], ...],
                    "psi": 0.0, "final_rest_order": 3, "well_defined_eps": 1e-4},   # (3.11)
     "duration": 33.4,                      # T of the trajectory above
     "time_search": {"T_growth": 100.0, "T_scale": 54.2, "T_search": 33.4,
                     "growth_steps": 0, "allocation": "...", "log": [[stage, T], ...]},
     "derivative_bounds": {"v_bound": [...], "a_lower": [...], "a_upper": [...],
                           "jerk_bound": [...], "snap_bound": [...]},   # the last two when set
     "gains": {...the GAINS.json document: gains, gamma1, gamma2, a_max, initial set,
               c1, c2, V2_bar, ..., L_p, L_v, L_f, method, seed...},
     "timing": {"tune_s": 0.2, "tube_s": 0.03, "trajectory_s": 0.7, ...},
     "planner": {"solver": "CLARABEL", "lp_solves": 67, "vertices_explored": 123}}

The scenario is stored as content (not only its path) so the plan stays meaningful
when the file changes or moves, with the SHA-256 of that content (``sha256``, absent from plans of
older versions, which stay readable); what a plan is checked against is the *file* it names
(:func:`~quadsafe_ros.files.plan_scenario.plan_scenario`), never the copy alone; the gains are the same document ``quadsafe tune``
writes, so the bounds are recomputed from them, never trusted. Loading checks the
structure (types, shapes, finiteness, consistent lengths, at most MAX_CONTROL_POINTS per
segment and MAX_DURATION_S in total) within the bounded reader's limits
(:mod:`~quadsafe_ros.files.bounded`) and names the key of any problem; whether the claims
hold is :func:`verify_plan`'s job.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadsafe_ros.errors import FileError, ParameterError
from quadsafe_ros.files.atomic import write_json_atomic
from quadsafe_ros.files.bounded import load_json
from quadsafe_ros.files.gains_file import GainsFile, gains_from_document
from quadsafe_ros.files.scenario import Scenario, scenario_from_mapping
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import MAX_CONTROL_POINTS, MAX_DURATION_S
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.values import Array, finite_array, finite_number, vec3

__all__ = ["FORMAT", "VERSION", "Plan", "PlanError", "load_plan", "save_plan", "scenario_digest"]

FORMAT = "quadsafe-plan"
VERSION = 1


class PlanError(ParameterError):
    """A malformed plan; ``field`` is the JSON key (dotted path) at fault."""


def _mapping(value: Any, key: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise PlanError(key, f"must be a JSON object, got {type(value).__name__}")
    return value


@dataclass
class Plan:
    """A mission plan; see the module docstring for the JSON layout.

    ``tube_centers`` / ``tube_radii`` are the waypoints p_i and radii r_i (N_s + 1, 3) of (3.7);
    ``control_points`` (S, Np, 3) and ``durations`` (S,) define the curve (3.11);
    ``gains`` is the GAINS.json document the margin and derivative bounds were derived from.
    """

    scenario_source: str
    scenario: dict[str, Any]
    margin: float
    tube_centers: Array
    tube_radii: Array
    control_points: Array
    durations: Array
    gains: dict[str, Any]
    psi: float = 0.0
    final_rest_order: int = 3
    well_defined_eps: float = 1e-4
    T_growth: float | None = None
    T_scale: float | None = None
    T_search: float | None = None
    growth_steps: int | None = None
    allocation: str = ""
    search_log: list[tuple[str, float]] = field(default_factory=list)
    derivative_bounds: dict[str, list[float]] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    planner: dict[str, Any] = field(default_factory=dict)
    version: int = VERSION
    scenario_sha256: str | None = None  # as read from the file (None: an older plan); to_json writes the digest

    def __post_init__(self) -> None:
        self._validate()

    # -- derived views ------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Total time T = sum of the segment durations (s)."""
        return float(np.sum(self.durations))

    @property
    def trajectory(self) -> PiecewiseBezier:
        """The desired trajectory p_d (3.11) for the controller."""
        return PiecewiseBezier(self.control_points, self.durations, psi=self.psi)

    @property
    def n_segments(self) -> int:
        return int(self.control_points.shape[0])

    @property
    def n_boxes(self) -> int:
        return int(self.tube_centers.shape[0])

    def tube_bounds(self) -> tuple[Array, Array]:
        """Lower and upper corners p_i -+ r_i of the tube boxes, (N_s + 1, 3) each."""
        return self.tube_centers - self.tube_radii, self.tube_centers + self.tube_radii

    def load_scenario(self) -> Scenario:
        """The embedded scenario, validated again."""
        return scenario_from_mapping(self.scenario, f"{self.scenario_source} (embedded in the plan)")

    def gains_file(self, vehicle: VehicleParams | None = None) -> GainsFile:
        """The embedded gains document re-verified (bounds recomputed); raises if the figures disagree."""
        return gains_from_document(self.gains, vehicle)

    # -- validation ---------------------------------------------------------------------
    def _validate(self) -> None:
        if not isinstance(self.scenario_source, str):
            raise PlanError("scenario.source", f"must be a string, got {self.scenario_source!r}")
        _mapping(self.scenario, "scenario.content")
        self.margin = finite_number("margin", self.margin, error=PlanError, nonneg=True)
        self.tube_centers = finite_array("tube[].center", self.tube_centers, (None, 3), error=PlanError)
        self.tube_radii = finite_array("tube[].radius", self.tube_radii, (None, 3), error=PlanError)
        if self.tube_centers.shape[1:] != (3,) or self.tube_centers.shape[0] < 1:
            raise PlanError("tube", f"needs at least one box with 3-vector centers, got {self.tube_centers.shape}")
        if self.tube_radii.shape != self.tube_centers.shape:
            raise PlanError("tube[].radius", f"shape {self.tube_radii.shape} != centers {self.tube_centers.shape}")
        if np.any(self.tube_radii < 0):
            raise PlanError(
                "tube[].radius", f"negative radius in box {int(np.argmax(np.any(self.tube_radii < 0, axis=1)))}"
            )
        self.control_points = finite_array(
            "trajectory.control_points", self.control_points, (None, None, 3), error=PlanError
        )
        S, Np, three = self.control_points.shape
        if three != 3 or S < 1 or Np < 2:
            raise PlanError(
                "trajectory.control_points",
                f"must be shaped (segments >= 1, points >= 2, 3), got {self.control_points.shape}",
            )
        self.durations = finite_array("trajectory.durations", self.durations, (None,), error=PlanError)
        if self.durations.shape != (S,):
            raise PlanError("trajectory.durations", f"has {self.durations.shape[0]} entries for {S} segments")
        if np.any(self.durations <= 0):
            raise PlanError(
                "trajectory.durations", f"segment {int(np.argmax(self.durations <= 0))} has a duration <= 0"
            )
        if Np > MAX_CONTROL_POINTS:
            raise PlanError(
                "trajectory.control_points", f"{Np} control points per segment, more than {MAX_CONTROL_POINTS}"
            )
        total = float(np.sum(self.durations))
        if total > MAX_DURATION_S:
            raise PlanError(
                "trajectory.durations",
                f"last {total:g} s in total, more than the limit of {MAX_DURATION_S:g} s (no quadrotor flies that long)",
            )
        boxes = self.tube_centers.shape[0]
        if boxes not in (S + 1, 1) or (boxes == 1 and S != 1):
            raise PlanError("tube", f"has {boxes} boxes for {S} segments (expected segments + 1)")
        self.psi = finite_number("trajectory.psi", self.psi, error=PlanError)
        if self.final_rest_order not in (1, 2, 3):
            raise PlanError("trajectory.final_rest_order", f"must be 1, 2 or 3, got {self.final_rest_order!r}")
        self.well_defined_eps = finite_number(
            "trajectory.well_defined_eps", self.well_defined_eps, error=PlanError, nonneg=True
        )
        _mapping(self.gains, "gains")
        for name in ("T_growth", "T_scale", "T_search"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, finite_number(f"time_search.{name}", v, error=PlanError, positive=True))
        for key, value in self.timing.items():
            finite_number(f"timing.{key}", value, error=PlanError, nonneg=True)

    # -- JSON -----------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The JSON document (plain lists and numbers)."""
        return {
            "format": FORMAT,
            "version": self.version,
            "scenario": {
                "source": self.scenario_source,
                "name": self.scenario.get("name"),
                "sha256": scenario_digest(self.scenario),
                "content": self.scenario,
            },
            "margin": self.margin,
            "tube": [
                {"center": [float(x) for x in c], "radius": [float(x) for x in r]}
                for c, r in zip(self.tube_centers, self.tube_radii, strict=True)
            ],
            "trajectory": {
                "durations": [float(x) for x in self.durations],
                "control_points": self.control_points.tolist(),
                "psi": self.psi,
                "final_rest_order": self.final_rest_order,
                "well_defined_eps": self.well_defined_eps,
            },
            "duration": self.duration,
            "time_search": {
                "T_growth": self.T_growth,
                "T_scale": self.T_scale,
                "T_search": self.T_search,
                "growth_steps": self.growth_steps,
                "allocation": self.allocation,
                "log": [[stage, float(T)] for stage, T in self.search_log],
            },
            "derivative_bounds": self.derivative_bounds,
            "gains": self.gains,
            "timing": dict(self.timing),
            "planner": dict(self.planner),
        }

    @classmethod
    def from_json(cls, doc: Any) -> Plan:
        """Parse and structurally validate a plan document; errors name the key."""
        d = _mapping(doc, "(document)")
        if d.get("format") != FORMAT:
            raise PlanError("format", f"must be {FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != VERSION:
            raise PlanError("version", f"unsupported version {d.get('version')!r} (this build reads {VERSION})")
        for key in ("scenario", "margin", "tube", "trajectory", "gains"):
            if key not in d:
                raise PlanError(key, "missing")
        sc = _mapping(d["scenario"], "scenario")
        if "content" not in sc:
            raise PlanError("scenario.content", "missing")
        tube = d["tube"]
        if not isinstance(tube, list) or not tube:
            raise PlanError("tube", "must be a non-empty list of {center, radius}")
        centers, radii = [], []
        for i, row in enumerate(tube):
            r = _mapping(row, f"tube[{i}]")
            for k in ("center", "radius"):
                if k not in r:
                    raise PlanError(f"tube[{i}].{k}", "missing")
            centers.append(vec3(f"tube[{i}].center", r["center"], error=PlanError))
            radii.append(vec3(f"tube[{i}].radius", r["radius"], error=PlanError))
        traj = _mapping(d["trajectory"], "trajectory")
        for k in ("durations", "control_points"):
            if k not in traj:
                raise PlanError(f"trajectory.{k}", "missing")
        ts = d.get("time_search") or {}
        _mapping(ts, "time_search")
        log_raw = ts.get("log") or []
        if not isinstance(log_raw, list) or not all(isinstance(e, list) and len(e) == 2 for e in log_raw):
            raise PlanError("time_search.log", "must be a list of [stage, T] pairs")
        search_log = [
            (str(e[0]), finite_number(f"time_search.log[{i}]", e[1], error=PlanError)) for i, e in enumerate(log_raw)
        ]
        timing = dict(_mapping(d.get("timing") or {}, "timing"))
        planner = dict(_mapping(d.get("planner") or {}, "planner"))
        bounds = dict(_mapping(d.get("derivative_bounds") or {}, "derivative_bounds"))
        fro = traj.get("final_rest_order", 3)
        if isinstance(fro, bool) or not isinstance(fro, int):
            raise PlanError("trajectory.final_rest_order", f"must be an integer, got {fro!r}")
        gs = ts.get("growth_steps")
        if gs is not None and (isinstance(gs, bool) or not isinstance(gs, int)):
            raise PlanError("time_search.growth_steps", f"must be an integer, got {gs!r}")
        digest = sc.get("sha256")
        if digest is not None and not (isinstance(digest, str) and len(digest) == 64):
            raise PlanError("scenario.sha256", f"must be a 64-digit hex string, got {digest!r}")
        source = sc.get("source", "(unknown)")
        plan = cls(
            scenario_sha256=digest,
            scenario_source=source,
            scenario=dict(_mapping(sc["content"], "scenario.content")),
            margin=d["margin"],
            tube_centers=np.asarray(centers),
            tube_radii=np.asarray(radii),
            control_points=traj["control_points"],
            durations=traj["durations"],
            gains=dict(_mapping(d["gains"], "gains")),
            psi=traj.get("psi", 0.0),
            final_rest_order=fro,
            well_defined_eps=traj.get("well_defined_eps", 1e-4),
            T_growth=ts.get("T_growth"),
            T_scale=ts.get("T_scale"),
            T_search=ts.get("T_search"),
            growth_steps=gs,
            allocation=str(ts.get("allocation", "")),
            search_log=search_log,
            derivative_bounds=bounds,
            timing=timing,
            planner=planner,
        )
        if "duration" in d:
            T = finite_number("duration", d["duration"], error=PlanError, positive=True)
            if not math.isclose(T, plan.duration, rel_tol=1e-9, abs_tol=1e-12):
                raise PlanError("duration", f"{T} is not the sum of trajectory.durations ({plan.duration})")
        return plan


def scenario_digest(content: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a scenario mapping in canonical JSON (sorted keys, no spaces): ``scenario.sha256``."""
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def save_plan(path: str | os.PathLike[str], plan: Plan) -> Path:
    """Write ``plan`` as JSON to ``path`` atomically (temporary file, then rename)."""
    return write_json_atomic(path, plan.to_json(), indent=1)


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read and structurally validate a PLAN.json; errors start with the file name and name the key."""
    p = Path(path)
    try:
        return Plan.from_json(load_json(p, what="the plan"))
    except FileError as exc:  # the file itself (size, encoding, JSON, nesting)
        raise PlanError(f"{p}: {exc.key}", exc.problem) from None
    except PlanError as exc:
        raise PlanError(f"{p}: {exc.field}", exc.problem) from None
