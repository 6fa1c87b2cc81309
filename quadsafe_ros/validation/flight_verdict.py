"""What a flown mission achieved, from its recorded arrays: the reach-avoid verdict.

The software-in-the-loop run (``quadsafe sil``) and the report (``quadsafe report``)
both end here: the CLI reads the rosbag2 bag and hands plain arrays over
(:class:`FlightLog`), with the task (:class:`Mission`: target X_t, unsafe set X_u,
domain X_o, trajectory duration T and the certified bounds L_p, L_v). Nothing here
knows about ROS, DDS or bags.

The verdict checks the two halves of the reach-avoid specification (thesis 1.3,
3.1.1) and the guarantee that connects them (Corollary 3, (4.58)-(4.59)):

- **reach**: the vehicle ends in the target box X_t (the real one, not the one shrunk
  by p_safe the planner aimed into), at rest;
- **avoid**: the minimum Euclidean distance from the flown positions to every box of
  X_u stays positive (never inside an obstacle) and the vehicle never leaves X_o;
- **bounds**: while tracking (trajectory time >= 0, from the certified initial state
  the arming gate (4.62) admitted), ||e_p|| <= L_p and ||e_v|| <= L_v at every sample,
  and the monitor reported no VIOLATION (it also checks the time-varying
  norm_p L(V1(0), V2(0), t) of (4.48));
- the controller never went to FAILSAFE before the run was stopped (its final
  "shutdown" stop command is not a failure).

The errors are the monitor's (``tracking_status``: computed by the core from the
simulator's ground truth against the same p_d as the controller); positions are the
ground truth itself (``odom``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.values import Array

__all__ = [
    "FlightLog",
    "Mission",
    "MissionSummary",
    "box_distances",
    "format_summary",
    "summarize",
]

REST_SPEED = 0.05
"""[m/s] below this speed at the end of the record the vehicle counts as resting."""


def _array(name: str, value: ArrayLike, shape_tail: tuple[int, ...], dtype: type = float) -> NDArray[np.generic]:
    a: NDArray[np.generic] = np.asarray(value, dtype=dtype)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        want = "(N" + "".join(f", {d}" for d in shape_tail) + ")"
        raise ParameterError(name, f"must have shape {want}, got {a.shape}")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ParameterError(name, "holds a NaN or an infinite value")
    return a


@dataclass(frozen=True)
class FlightLog:
    """A recorded flight as plain arrays (times in seconds on the graph's clock, sim time in SIL).

    - ``odom_*``: the vehicle's true state (sim_node's Odometry): time (N,), position (N, 3)
      in the world frame, speed (N,) (the norm of the twist, frame-independent);
    - ``monitor_*``: the monitor's TrackingStatus: time (M,), state (FlightMode values),
      ||e_p||, ||e_v||, the uniform bounds L_p, L_v, the time-varying bound
      norm_p L(t) (``bound``) and the trajectory time (-1 before tracking);
    - ``controller_*``: the controller's TrackingStatus: time, state, trajectory time and
      the detail text (the failsafe reason);
    - ``pwm_*``: the MotorPwm commands: time (P,), the four PWM values (P, 4), the
      saturation flag (P,);
    - ``counts``: messages per topic; ``wall_duration``: wall seconds the record spans
      (None if unknown).
    """

    odom_t: Array
    position: Array
    speed: Array
    monitor_t: Array
    monitor_state: NDArray[np.int64]
    e_p: Array
    e_v: Array
    l_p: Array
    l_v: Array
    bound: Array
    monitor_tt: Array
    controller_t: Array
    controller_state: NDArray[np.int64]
    controller_tt: Array
    controller_detail: tuple[str, ...]
    pwm_t: Array
    pwm: NDArray[np.int64]
    pwm_saturated: NDArray[np.bool_]
    counts: Mapping[str, int] = field(default_factory=dict)
    wall_duration: float | None = None

    def __post_init__(self) -> None:
        checks: list[tuple[str, tuple[int, ...], type]] = [
            ("odom_t", (), float),
            ("position", (3,), float),
            ("speed", (), float),
            ("monitor_t", (), float),
            ("monitor_state", (), np.int64),
            ("e_p", (), float),
            ("e_v", (), float),
            ("l_p", (), float),
            ("l_v", (), float),
            ("bound", (), float),
            ("monitor_tt", (), float),
            ("controller_t", (), float),
            ("controller_state", (), np.int64),
            ("controller_tt", (), float),
            ("pwm_t", (), float),
            ("pwm", (4,), np.int64),
            ("pwm_saturated", (), bool),
        ]
        for name, tail, dtype in checks:
            object.__setattr__(self, name, _array(f"flight_log.{name}", getattr(self, name), tail, dtype))
        for group, names in (
            ("odom", ("odom_t", "position", "speed")),
            ("monitor", ("monitor_t", "monitor_state", "e_p", "e_v", "l_p", "l_v", "bound", "monitor_tt")),
            ("controller", ("controller_t", "controller_state", "controller_tt")),
            ("pwm", ("pwm_t", "pwm", "pwm_saturated")),
        ):
            lengths = {n: len(getattr(self, n)) for n in names}
            if len(set(lengths.values())) > 1:
                raise ParameterError(f"flight_log.{group}", f"arrays of different lengths {lengths}")
        if len(self.controller_detail) != len(self.controller_t):
            raise ParameterError(
                "flight_log.controller_detail",
                f"has {len(self.controller_detail)} entries for {len(self.controller_t)} samples",
            )
        object.__setattr__(self, "controller_detail", tuple(str(d) for d in self.controller_detail))
        if self.wall_duration is not None and not (np.isfinite(self.wall_duration) and self.wall_duration >= 0.0):
            raise ParameterError("flight_log.wall_duration", f"must be finite and >= 0, got {self.wall_duration!r}")


@dataclass(frozen=True)
class Mission:
    """The reach-avoid task the flight is judged against (thesis 3.1.1) and its certified bounds.

    ``duration`` is the trajectory's T; ``L_p``, ``L_v`` the uniform bounds (4.58)-(4.59) the
    trajectory was planned and certified for; ``margin`` the p_safe the obstacles were
    inflated by (for the figures; None if unknown).
    """

    target: Box
    obstacles: tuple[Box, ...]
    duration: float
    L_p: float
    L_v: float
    domain: Box | None = None
    margin: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        for name in ("duration", "L_p", "L_v"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0.0):
                raise ParameterError(f"mission.{name}", f"must be a finite number > 0, got {v!r}")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))


def box_distances(points: ArrayLike, boxes: Sequence[Box]) -> Array:
    """Euclidean distance from each point (N, 3) to each closed box (K boxes): (N, K), 0 inside."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if not boxes:
        return np.zeros((p.shape[0], 0))
    lo = np.array([b.lo for b in boxes])  # (K, 3)
    hi = np.array([b.hi for b in boxes])
    gap = np.maximum(np.maximum(lo[None] - p[:, None], p[:, None] - hi[None]), 0.0)  # (N, K, 3)
    # Scaled by the largest component so that a tiny gap does not underflow to 0 (inside).
    scale = gap.max(axis=2)
    safe = np.where(scale > 0.0, scale, 1.0)
    return np.asarray(scale * np.linalg.norm(gap / safe[..., None], axis=2))


@dataclass(frozen=True)
class MissionSummary:
    """The verdict of :func:`summarize`; ``problems`` lists why ``ok`` is False."""

    mission_name: str
    reached: bool
    final_position: Array | None
    final_speed: float | None
    entered_target_at: float | None  # trajectory time the vehicle first entered X_t (None: never)
    tracked: bool
    completed: bool  # the controller's trajectory time reached T
    tracked_samples: int
    max_e_p: float
    max_e_p_at: float | None  # trajectory time of the worst ||e_p||
    max_e_v: float
    L_p: float
    L_v: float
    monitor_violations: int
    failsafe: str | None
    min_obstacle_distance: float | None
    min_obstacle_at: Array | None
    collided: bool
    left_domain: bool
    pwm_min: NDArray[np.int64] | None
    pwm_max: NDArray[np.int64] | None
    pwm_commands: int  # commands of the flight (the final stop at shutdown excluded)
    pwm_saturated: int
    counts: Mapping[str, int]
    odom_samples: int
    odom_period: float | None  # median interval between true-state samples [s]
    odom_max_gap: float | None  # the largest interval: a lost sample shows here
    sim_duration: float
    wall_duration: float | None
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def ratio_p(self) -> float:
        """max ||e_p|| / L_p (<= 1 when the bound (4.58) held)."""
        return self.max_e_p / self.L_p

    @property
    def ratio_v(self) -> float:
        return self.max_e_v / self.L_v

    @property
    def speedup(self) -> float | None:
        """Sim seconds per wall second of the record."""
        if self.wall_duration is None or self.wall_duration <= 0.0:
            return None
        return self.sim_duration / self.wall_duration


def _final_failsafe_is_shutdown(log: FlightLog) -> bool:
    return bool(len(log.controller_state)) and log.controller_detail[-1].startswith("shutdown")


def summarize(log: FlightLog, mission: Mission) -> MissionSummary:
    """The reach-avoid verdict of a recorded flight (see the module docstring)."""
    problems: list[str] = []

    # Reach: the last true state in X_t, at rest.
    final_p = log.position[-1] if len(log.odom_t) else None
    final_speed = float(log.speed[-1]) if len(log.odom_t) else None
    inside = np.asarray(mission.target.contains(log.position)) if len(log.odom_t) else np.zeros(0, dtype=bool)
    reached = bool(final_p is not None and inside[-1] and final_speed is not None and final_speed <= REST_SPEED)
    if final_p is None:
        problems.append("no odometry recorded")
    elif not reached:
        where = "outside" if not inside[-1] else f"moving at {final_speed:.3f} m/s in"
        problems.append(f"target not reached: the vehicle ended {where} the target at {np.round(final_p, 3).tolist()}")

    # Trajectory time of the odom samples, from the monitor's (stamp, trajectory_time) pairs.
    tracking_rows = log.monitor_tt >= 0.0
    t0 = float(log.monitor_t[tracking_rows][0] - log.monitor_tt[tracking_rows][0]) if tracking_rows.any() else None
    entered = None
    if t0 is not None and inside.any():
        after = inside & (log.odom_t >= t0)
        if after.any():
            entered = float(log.odom_t[int(np.argmax(after))] - t0)

    # Bounds while tracking (Corollary 3): the monitor's errors on the ground truth.
    tracked = bool(tracking_rows.any())
    ep, ev = log.e_p[tracking_rows], log.e_v[tracking_rows]
    max_ep = float(ep.max()) if tracked else 0.0
    max_ep_at = float(log.monitor_tt[tracking_rows][int(np.argmax(ep))]) if tracked else None
    max_ev = float(ev.max()) if tracked else 0.0
    if not tracked:
        problems.append("never tracked: the arming gate (4.62) did not admit the start, or no monitor status")
    if max_ep > mission.L_p:
        problems.append(f"||e_p|| reached {max_ep:.4f} m > L_p = {mission.L_p:.4f} m (4.58)")
    if max_ev > mission.L_v:
        problems.append(f"||e_v|| reached {max_ev:.4f} m/s > L_v = {mission.L_v:.4f} m/s (4.59)")
    violations = int(np.count_nonzero(log.monitor_state == FlightMode.VIOLATION))
    if violations:
        problems.append(f"the monitor reported {violations} violating samples")
    completed = bool(len(log.controller_tt) and np.any(log.controller_tt >= mission.duration - 1e-9))
    if tracked and not completed:
        problems.append(f"the trajectory did not complete (T = {mission.duration:.2f} s)")

    # Failsafe: any FAILSAFE but the controller's own final stop at shutdown.
    fs = np.flatnonzero(log.controller_state == FlightMode.FAILSAFE)
    if _final_failsafe_is_shutdown(log):
        fs = fs[fs != len(log.controller_state) - 1]
    failsafe = log.controller_detail[int(fs[0])] if fs.size else None
    if failsafe is not None:
        problems.append(f"failsafe: {failsafe}")

    # Avoid: distance to the real (non-inflated) obstacles, and the domain.
    min_d = min_at = None
    collided = left = False
    if len(log.odom_t) and mission.obstacles:
        d = box_distances(log.position, mission.obstacles).min(axis=1)
        k = int(np.argmin(d))
        min_d, min_at = float(d[k]), log.position[k].copy()
        collided = bool(min_d <= 0.0)
        if collided:
            problems.append(f"collision: inside an obstacle at {np.round(min_at, 3).tolist()}")
    if len(log.odom_t) and mission.domain is not None:
        outside = ~np.asarray(mission.domain.contains(log.position, tol=1e-9))
        left = bool(outside.any())
        if left:
            problems.append(f"left the domain at {np.round(log.position[int(np.argmax(outside))], 3).tolist()}")

    # PWM range of the flight: the controller's own stop at shutdown (all motors 0) is not flying.
    pwm = log.pwm
    if len(pwm) and _final_failsafe_is_shutdown(log) and not pwm[-1].any():
        pwm = pwm[:-1]
    n_pwm = len(pwm)
    return MissionSummary(
        mission_name=mission.name,
        reached=reached,
        final_position=None if final_p is None else final_p.copy(),
        final_speed=final_speed,
        entered_target_at=entered,
        tracked=tracked,
        completed=completed,
        tracked_samples=int(np.count_nonzero(tracking_rows)),
        max_e_p=max_ep,
        max_e_p_at=max_ep_at,
        max_e_v=max_ev,
        L_p=mission.L_p,
        L_v=mission.L_v,
        monitor_violations=violations,
        failsafe=failsafe,
        min_obstacle_distance=min_d,
        min_obstacle_at=min_at,
        collided=collided,
        left_domain=left,
        pwm_min=pwm.min(axis=0) if n_pwm else None,
        pwm_max=pwm.max(axis=0) if n_pwm else None,
        pwm_commands=n_pwm,
        pwm_saturated=int(np.count_nonzero(log.pwm_saturated[:n_pwm])),
        counts=dict(log.counts),
        odom_samples=len(log.odom_t),
        odom_period=float(np.median(np.diff(log.odom_t))) if len(log.odom_t) > 1 else None,
        odom_max_gap=float(np.max(np.diff(log.odom_t))) if len(log.odom_t) > 1 else None,
        sim_duration=float(log.odom_t[-1] - log.odom_t[0]) if len(log.odom_t) > 1 else 0.0,
        wall_duration=log.wall_duration,
        problems=tuple(problems),
    )


def format_summary(s: MissionSummary) -> str:
    """The summary as printed by ``quadsafe sil`` and ``quadsafe report``."""
    yes = {True: "yes", False: "NO"}
    lines = [f"mission {s.mission_name}: {'OK' if s.ok else 'FAILED'}"]
    if s.final_position is not None:
        entered = "" if s.entered_target_at is None else f", entered at trajectory time {s.entered_target_at:.2f} s"
        lines.append(
            f"  reached target      {yes[s.reached]} (final position {np.round(s.final_position, 3).tolist()}, "
            f"speed {s.final_speed:.3f} m/s{entered})"
        )
    lines.append(
        f"  tracking            {yes[s.tracked]}, {s.tracked_samples} samples; trajectory complete: {yes[s.completed]}"
    )
    if s.tracked:
        at = "" if s.max_e_p_at is None else f" at t = {s.max_e_p_at:.2f} s"
        lines.append(f"  max ||e_p||         {s.max_e_p:.4f} m of L_p = {s.L_p:.4f} m (ratio {s.ratio_p:.3f}){at}")
        lines.append(f"  max ||e_v||         {s.max_e_v:.4f} m/s of L_v = {s.L_v:.4f} m/s (ratio {s.ratio_v:.3f})")
    lines.append(f"  monitor violations  {s.monitor_violations}")
    lines.append(f"  failsafe            {s.failsafe or 'none'}")
    if s.min_obstacle_distance is not None and s.min_obstacle_at is not None:
        lines.append(
            f"  min obstacle dist.  {s.min_obstacle_distance:.4f} m (at {np.round(s.min_obstacle_at, 3).tolist()})"
            + (", COLLISION" if s.collided else "")
        )
    if s.left_domain:
        lines.append("  domain              LEFT")
    if s.pwm_min is not None and s.pwm_max is not None:
        motors = ", ".join(
            f"M{i + 1} {int(lo)}..{int(hi)}" for i, (lo, hi) in enumerate(zip(s.pwm_min, s.pwm_max, strict=True))
        )
        lines.append(f"  PWM                 {motors}; saturated {s.pwm_saturated} of {s.pwm_commands} commands")
    if s.odom_period is not None and s.odom_max_gap is not None and s.odom_period > 0:
        lines.append(
            f"  state samples       {s.odom_samples} at {1.0 / s.odom_period:.0f} Hz, largest gap {s.odom_max_gap:.3f} s"
        )
    speed = "" if s.speedup is None else f", {s.speedup:.2f}x real time"
    wall = "unknown" if s.wall_duration is None else f"{s.wall_duration:.2f} s"
    lines.append(f"  duration            sim {s.sim_duration:.2f} s, wall {wall}{speed}")
    if s.counts:
        lines.append("  messages per topic")
        width = max(len(t) for t in s.counts)
        lines += [f"    {t:<{width}}  {s.counts[t]}" for t in sorted(s.counts)]
    if s.problems:
        lines.append("  problems")
        lines += [f"    - {p}" for p in s.problems]
    return "\n".join(lines)
