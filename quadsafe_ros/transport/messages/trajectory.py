"""quadsafe_msgs/BezierTrajectory <-> PiecewiseBezier and its certificate, and nav_msgs/Path of it.

A BezierTrajectory carries a :class:`~quadsafe_ros.trajectories.bezier.PiecewiseBezier`
plus the gains and the bounds (Theorem 4.3.1, (4.58)-(4.61)) it was planned for. A
received trajectory is only accepted when the bounds recomputed here, from its gains
and gammas with the receiver's vehicle, a_max and initial-set parameters, equal the
ones it carries: the controller then flies exactly the certificate the planner
planned for, and a planner/controller mismatch (another vehicle, another a_max) is
refused instead of silently voiding the guarantee.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import InitialSetParams
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.transport.messages.common import (
    PATH,
    TRAJECTORY,
    MessageFactory,
    check_frame,
    set_header,
    stamp_seconds,
)
from quadsafe_ros.transport.messages.poses import pose_stamped_msg

__all__ = ["BOUND_RTOL", "TrajectoryCommand", "path_msg", "trajectory_from_msg", "trajectory_msg"]

BOUND_RTOL = 1e-6
"""Relative agreement required between a trajectory's bounds and their recomputation
(the same tolerance gains_file uses: JSON/CDR keep every digit, so only LAPACK differs)."""


@dataclass(frozen=True)
class TrajectoryCommand:
    """A validated BezierTrajectory: the curve, the bounds it is certified by, and its start time.

    ``start_time`` (ROS time, s) is the earliest time tracking may start; 0 means as soon
    as the arming gate holds. ``stamp`` is when the planner published it.
    """

    trajectory: PiecewiseBezier
    bounds: UniformBounds
    start_time: float
    stamp: float
    frame_id: str

    @property
    def gains(self) -> ControlGains:
        return self.bounds.gains

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def trajectory_msg(
    node: MessageFactory,
    trajectory: PiecewiseBezier,
    bounds: UniformBounds,
    *,
    stamp: float,
    start_time: float,
    frame_id: str,
) -> Any:
    """BezierTrajectory for ``trajectory`` (dimension 3, constant yaw stored as a 4th row when nonzero)."""
    msg = node.message(TRAJECTORY)()
    set_header(node, msg, stamp, frame_id)
    msg.start_time = node.time_msg(start_time)
    c = np.asarray(trajectory.control_points, dtype=float)
    S, Np, _ = c.shape
    if trajectory.psi != 0.0:
        c = np.concatenate([c, np.full((S, Np, 1), trajectory.psi)], axis=2)
    msg.durations = [float(x) for x in trajectory.durations]
    msg.num_segments = int(S)
    msg.points_per_segment = int(Np)
    msg.dimension = int(c.shape[2])
    msg.control_points = [float(x) for x in c.reshape(-1)]
    g = bounds.gains
    msg.kp, msg.kv, msg.kr, msg.kw = g.kp, g.kv, g.kR, g.kw
    msg.gamma1, msg.gamma2 = bounds.gamma1, bounds.gamma2
    msg.l_p, msg.l_v, msg.l_f = bounds.L_p, bounds.L_v, bounds.L_f
    msg.v1_bar, msg.v2_bar, msg.beta = bounds.V1_bar, bounds.V2_bar, bounds.beta
    return msg


def trajectory_from_msg(
    msg: Any,
    vehicle: VehicleParams,
    a_max: ArrayLike,
    cert: InitialSetParams,
    *,
    expected_frame: str | None = None,
    where: str = "trajectory",
) -> TrajectoryCommand:
    """Validate a BezierTrajectory and rebuild its curve and bounds (see the module docstring).

    Refused (ParameterError naming the field): a frame other than ``expected_frame``; lengths
    that disagree with num_segments x points_per_segment x dimension; a dimension other than 3
    or 4; a time-varying yaw row (PiecewiseBezier flies a constant yaw); a non-positive
    duration; gains or gammas the bounds cannot be computed for; carried bounds that differ
    from the recomputed ones (another vehicle, a_max or initial set than this node's).
    """
    check_frame(where, msg.header.frame_id, expected_frame)
    S, Np, D = int(msg.num_segments), int(msg.points_per_segment), int(msg.dimension)
    if S < 1:
        raise ParameterError(f"{where}.num_segments", f"must be >= 1, got {S}")
    if Np < 2:
        raise ParameterError(f"{where}.points_per_segment", f"must be >= 2, got {Np}")
    if D not in (3, 4):
        raise ParameterError(f"{where}.dimension", f"must be 3 (x, y, z) or 4 (x, y, z, yaw), got {D}")
    durations = np.asarray(list(msg.durations), dtype=float)
    if durations.shape != (S,):
        raise ParameterError(f"{where}.durations", f"has {durations.size} entries, num_segments is {S}")
    flat = np.asarray(list(msg.control_points), dtype=float)
    if flat.size != S * Np * D:
        raise ParameterError(
            f"{where}.control_points", f"has {flat.size} values, expected {S} x {Np} x {D} = {S * Np * D}"
        )
    c = flat.reshape(S, Np, D)
    psi = 0.0
    if D == 4:
        yaw = c[:, :, 3]
        if not np.all(yaw == yaw.flat[0]):
            raise ParameterError(f"{where}.control_points", "the yaw row varies; only a constant yaw is supported")
        psi = float(yaw.flat[0])
        c = c[:, :, :3]
    curve = PiecewiseBezier(c, durations, psi=psi)  # validates finiteness and durations > 0
    try:
        gains = ControlGains(float(msg.kp), float(msg.kv), float(msg.kr), float(msg.kw))
        bounds = uniform_bounds(vehicle, gains, float(msg.gamma1), float(msg.gamma2), a_max, cert)
    except ParameterError as exc:
        raise ParameterError(f"{where}.{exc.field}", exc.problem) from None
    for field, mine in (
        ("l_p", bounds.L_p),
        ("l_v", bounds.L_v),
        ("l_f", bounds.L_f),
        ("v1_bar", bounds.V1_bar),
        ("v2_bar", bounds.V2_bar),
        ("beta", bounds.beta),
    ):
        theirs = float(getattr(msg, field))
        if not math.isclose(theirs, mine, rel_tol=BOUND_RTOL, abs_tol=0.0):
            raise ParameterError(
                f"{where}.{field}",
                f"is {theirs:.9g} but the gains give {mine:.9g} with this node's vehicle (m = {vehicle.mass} kg), "
                f"a_max {list(np.asarray(a_max, dtype=float))} and certificate {cert}: "
                "the planner and this node disagree on the problem the bounds certify",
            )
    return TrajectoryCommand(
        curve, bounds, stamp_seconds(msg.start_time), stamp_seconds(msg.header.stamp), msg.header.frame_id
    )


def path_msg(
    node: MessageFactory,
    trajectory: PiecewiseBezier,
    *,
    stamp: float,
    start_time: float,
    frame_id: str,
    per_segment: int = 20,
) -> Any:
    """nav_msgs/Path: the trajectory sampled ``per_segment`` times per segment (pose i stamped start + t_i)."""
    t, p = trajectory.sample(per_segment)
    msg = node.message(PATH)()
    set_header(node, msg, stamp, frame_id)
    R = np.eye(3)
    poses = []
    for ti, pi in zip(t, p, strict=True):
        poses.append(pose_stamped_msg(node, start_time + float(ti), pi, R, frame_id))
    msg.poses = poses
    return msg
