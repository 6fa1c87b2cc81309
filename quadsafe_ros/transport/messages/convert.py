"""Message <-> core conversions for the nodes, on any backend's message classes.

Every node converts through this one module, so the conventions live in one place:

- Frames (REP 103/105): the world frame is ENU, metres, ``frame_id`` (default
  ``world``); the body frame is the Crazyflie's FLU frame (x forward, y left, z up),
  ``child_frame_id`` the vehicle's name. Poses carry p (world) and the attitude R
  (body -> world) of (2.5)-(2.7) as a unit quaternion in ROS order (x, y, z, w).
- ``nav_msgs/Odometry``: the pose in ``header.frame_id``, the twist in
  ``child_frame_id`` (the nav_msgs convention): ``twist.linear`` = R^T v (body-frame
  velocity), ``twist.angular`` = omega, the body rates of (2.7).
- ``quadsafe_msgs/BezierTrajectory`` <-> :class:`~quadsafe_ros.trajectories.bezier.PiecewiseBezier`
  plus the gains and the bounds (Theorem 4.3.1, (4.58)-(4.61)) it was planned for. A
  received trajectory is only accepted when the bounds recomputed here, from its gains
  and gammas with the receiver's vehicle, a_max and certificate parameters, equal the
  ones it carries: the controller then flies exactly the certificate the planner
  planned for, and a planner/controller mismatch (another vehicle, another a_max) is
  refused instead of silently voiding the guarantee.
- ``quadsafe_msgs/SafeTube``: box i is ``centers[i] +- half_sizes[i]`` (the tube's
  waypoints p_i and radii r_i of (3.7)).

Messages are built with ``node.message(type_name)()`` (a zero message of the running
backend) and filled attribute by attribute; arrays are read with ``numpy.asarray``,
which accepts rclpy's ``array.array``/numpy fields and the DDS backend's lists alike.

Bad input raises :class:`~quadsafe_ros.errors.ParameterError` naming the field (a
non-unit quaternion, a trajectory whose lengths disagree, bounds that do not match):
the transport logs it with the topic and the node keeps running.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

import msg_defs
from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import quaternion_from_rotation, rotation_from_quaternion
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.parameters import CertificateParams
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.values import Array

__all__ = [
    "BOUND_RTOL",
    "QUATERNION_TOL",
    "MessageFactory",
    "ParameterReader",
    "PoseMeasurement",
    "Y_UP_TO_ENU",
    "default_child_frame",
    "TrajectoryCommand",
    "clock_msg",
    "ensure_message_type",
    "mocap_to_enu",
    "motor_pwm_from_msg",
    "motor_pwm_msg",
    "odometry_from_msg",
    "odometry_msg",
    "path_msg",
    "plan_markers_msg",
    "pose_from_msg",
    "pose_stamped_from_msg",
    "pose_stamped_msg",
    "safe_tube_from_msg",
    "safe_tube_msg",
    "stamp_seconds",
    "thrust_torque_from_msg",
    "thrust_torque_msg",
    "tracking_status_msg",
    "trajectory_from_msg",
    "trajectory_msg",
]

POSE = "geometry_msgs/msg/PoseStamped"
ODOM = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
MARKER = "visualization_msgs/msg/Marker"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
POINT = "geometry_msgs/msg/Point"
CLOCK = "rosgraph_msgs/msg/Clock"
THRUST_TORQUE = "quadsafe_msgs/msg/ThrustTorque"
MOTOR_PWM = "quadsafe_msgs/msg/MotorPwm"
SAFE_TUBE = "quadsafe_msgs/msg/SafeTube"
TRAJECTORY = "quadsafe_msgs/msg/BezierTrajectory"
TRACKING_STATUS = "quadsafe_msgs/msg/TrackingStatus"
VECTOR3 = "geometry_msgs/msg/Vector3"

QUATERNION_TOL = 1e-3
"""| ||q|| - 1 | above this is a corrupted pose, never silently normalised (so3.rotation_from_quaternion)."""

BOUND_RTOL = 1e-6
"""Relative agreement required between a trajectory's bounds and their recomputation
(the same tolerance gains_file uses: JSON/CDR keep every digit, so only LAPACK differs)."""

THIRD_PARTY_MSG_DIR = Path(msg_defs.__file__).resolve().parent / "third_party"
"""``.msg`` definitions of third-party types the DDS backend must know (motion_capture_tracking)."""


class MessageFactory(Protocol):
    """What conversions need from a node: its message classes and time stamps."""

    def message(self, type_name: str) -> type: ...

    def time_msg(self, t: float) -> Any: ...


# ----------------------------------------------------------------------------- helpers


def stamp_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _vec(msg: Any) -> Array:
    return np.array([msg.x, msg.y, msg.z], dtype=float)


def _set_vec(msg: Any, v: ArrayLike) -> None:
    a = np.asarray(v, dtype=float).reshape(3)
    msg.x, msg.y, msg.z = float(a[0]), float(a[1]), float(a[2])


def _header(node: MessageFactory, msg: Any, t: float, frame_id: str) -> None:
    msg.header.stamp = node.time_msg(t)
    msg.header.frame_id = frame_id


def _check_frame(where: str, got: str, expected: str | None) -> None:
    if expected is not None and got != expected:
        raise ParameterError(f"{where}.header.frame_id", f"is {got!r}, expected {expected!r} (ENU world frame)")


def ensure_message_type(node: MessageFactory, type_name: str) -> type:
    """``node.message(type_name)``, registering a third-party type from msg_defs/third_party if needed.

    On a Jazzy machine rclpy imports the real package (install it, e.g.
    ros-jazzy-motion-capture-tracking-interfaces). The DDS backend knows only Jazzy's
    standard types and quadsafe_msgs; a type defined under ``msg_defs/third_party/<pkg>/msg``
    is parsed from its ``.msg`` file into the backend's typestore on first use (the RIHS01
    hash then follows from the same definition as the real package's).
    """
    try:
        return node.message(type_name)
    except (QuadsafeError, ImportError, ModuleNotFoundError, AttributeError) as first:
        parts = type_name.strip("/").split("/")
        pkg, short = parts[0], parts[-1]
        folder = THIRD_PARTY_MSG_DIR / pkg / "msg"
        if not (folder / f"{short}.msg").is_file():
            raise QuadsafeError(f"message type {type_name!r} is not available: {first}") from None
        try:
            from rosbags.typesys import get_types_from_msg

            from quadsafe_ros.transport.messages.types import typestore
        except ImportError:  # a ROS machine without rosbags: the real package is the only source
            raise QuadsafeError(f"message type {type_name!r} is not available: {first}") from None

        store = typestore()
        defs: dict[str, Any] = {}
        for path in sorted(folder.glob("*.msg")):
            name = f"{pkg}/msg/{path.stem}"
            if name not in store.fielddefs:
                defs.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        if defs:
            store.register(defs)
        return node.message(type_name)


# ----------------------------------------------------------------------------- poses


@dataclass(frozen=True)
class PoseMeasurement:
    """One pose sample: time t (s, the message stamp), p (3,) in the world frame, R (3,3) body -> world."""

    t: float
    p: Array
    R: Array
    frame_id: str


def pose_from_msg(pose: Any, where: str = "pose", tol: float = QUATERNION_TOL) -> tuple[Array, Array]:
    """geometry_msgs/Pose -> (p, R); a quaternion whose norm is not 1 (within ``tol``) is refused."""
    p = _vec(pose.position)
    o = pose.orientation
    q = np.array([o.x, o.y, o.z, o.w], dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ParameterError(where, "contains a non-finite value")
    try:
        R = rotation_from_quaternion(q, tol=tol)
    except ValueError as exc:
        raise ParameterError(f"{where}.orientation", f"{exc} (x, y, z, w) = {q.tolist()}") from None
    return p, R


def pose_stamped_from_msg(
    msg: Any, *, expected_frame: str | None = None, where: str = "pose", tol: float = QUATERNION_TOL
) -> PoseMeasurement:
    """geometry_msgs/PoseStamped -> PoseMeasurement (frame checked when ``expected_frame`` is given)."""
    _check_frame(where, msg.header.frame_id, expected_frame)
    p, R = pose_from_msg(msg.pose, f"{where}.pose", tol)
    return PoseMeasurement(stamp_seconds(msg.header.stamp), p, R, msg.header.frame_id)


def _fill_pose(pose: Any, p: ArrayLike, R: ArrayLike) -> None:
    _set_vec(pose.position, p)
    q = quaternion_from_rotation(np.asarray(R, dtype=float))
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in q)


def pose_stamped_msg(node: MessageFactory, t: float, p: ArrayLike, R: ArrayLike, frame_id: str) -> Any:
    """PoseStamped at time t of position p and attitude R."""
    msg = node.message(POSE)()
    _header(node, msg, t, frame_id)
    _fill_pose(msg.pose, p, R)
    return msg


def odometry_msg(
    node: MessageFactory,
    t: float,
    state: QuadState,
    frame_id: str,
    child_frame_id: str,
) -> Any:
    """nav_msgs/Odometry of the first state of ``state`` (twist in the body frame, see module docstring)."""
    msg = node.message(ODOM)()
    _header(node, msg, t, frame_id)
    msg.child_frame_id = child_frame_id
    R = state.R[0]
    _fill_pose(msg.pose.pose, state.p[0], R)
    _set_vec(msg.twist.twist.linear, R.T @ state.v[0])
    _set_vec(msg.twist.twist.angular, state.w[0])
    return msg


def odometry_from_msg(
    msg: Any, *, expected_frame: str | None = None, where: str = "odom", tol: float = QUATERNION_TOL
) -> tuple[float, QuadState]:
    """nav_msgs/Odometry -> (t, QuadState with one run): v = R twist.linear, omega = twist.angular."""
    _check_frame(where, msg.header.frame_id, expected_frame)
    p, R = pose_from_msg(msg.pose.pose, f"{where}.pose.pose", tol)
    v = R @ _vec(msg.twist.twist.linear)
    w = _vec(msg.twist.twist.angular)
    return stamp_seconds(msg.header.stamp), QuadState(p[None], v[None], R[None], w[None])


# Motive's default world frame is Y-up (x, y up, z); ENU (Z-up) = a +90 deg rotation about x:
# (x, y, z)_ENU = (x, -z, y)_Y-up. A rigid body created aligned with that world frame has
# its body axes converted by the same rotation, so R_ENU = C R C^T.
Y_UP_TO_ENU = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def mocap_to_enu(p: ArrayLike, q: ArrayLike, up_axis: str = "z_up", tol: float = QUATERNION_TOL) -> tuple[Array, Array]:
    """A mocap pose (position, quaternion x, y, z, w) in a Z-up or Y-up world -> (p, R) in ENU.

    The values are 'z_up' / 'y_up', not 'z' / 'y': ROS parameters are typed as YAML, where
    a bare y (like yes/on) is the boolean true.
    """
    pa = np.asarray(p, dtype=float).reshape(3)
    qa = np.asarray(q, dtype=float).reshape(4)
    try:
        R = rotation_from_quaternion(qa, tol=tol)
    except ValueError as exc:
        raise ParameterError("pose.orientation", f"{exc} (x, y, z, w) = {qa.tolist()}") from None
    if up_axis == "z_up":
        return pa, R
    if up_axis == "y_up":
        C = Y_UP_TO_ENU
        return C @ pa, C @ R @ C.T
    raise ParameterError("up_axis", f"must be 'z_up' or 'y_up', got {up_axis!r}")


def clock_msg(node: MessageFactory, t: float) -> Any:
    msg = node.message(CLOCK)()
    msg.clock = node.time_msg(t)
    return msg


# ----------------------------------------------------------------------------- commands


def thrust_torque_msg(node: MessageFactory, t: float, f: float, tau: ArrayLike, frame_id: str) -> Any:
    """ThrustTorque stamped t: collective thrust f (N, >= 0) and body torque tau (N m, FLU body frame)."""
    msg = node.message(THRUST_TORQUE)()
    _header(node, msg, t, frame_id)
    msg.thrust = float(f)
    _set_vec(msg.torque, tau)
    return msg


def thrust_torque_from_msg(msg: Any, where: str = "cmd_thrust_torque") -> tuple[float, float, Array]:
    """ThrustTorque -> (t, f, tau); a negative thrust is refused (the rotors cannot pull down)."""
    f = float(msg.thrust)
    if not f >= 0.0:
        raise ParameterError(f"{where}.thrust", f"must be >= 0 N, got {f}")
    return stamp_seconds(msg.header.stamp), f, _vec(msg.torque)


def motor_pwm_msg(node: MessageFactory, t: float, pwm: ArrayLike, saturated: bool, frame_id: str) -> Any:
    """MotorPwm stamped t; ``pwm`` must already be integers in 0..65535 (motor_mixing.pwm_command clamps)."""
    p = np.asarray(pwm)
    if p.shape != (4,) or np.any(p < 0) or np.any(p > 65535):
        raise ParameterError("pwm", f"must be 4 values in 0..65535, got {p.tolist()}")
    msg = node.message(MOTOR_PWM)()
    _header(node, msg, t, frame_id)
    msg.pwm = [int(x) for x in p]
    msg.saturated = bool(saturated)
    return msg


def motor_pwm_from_msg(msg: Any) -> tuple[float, NDArray[np.uint16], bool]:
    """MotorPwm -> (t, pwm (4,) uint16, saturated)."""
    pwm = np.asarray(list(msg.pwm), dtype=np.int64)
    if pwm.shape != (4,) or np.any(pwm < 0) or np.any(pwm > 65535):
        raise ParameterError("cmd_pwm.pwm", f"must be 4 values in 0..65535, got {pwm.tolist()}")
    return stamp_seconds(msg.header.stamp), pwm.astype(np.uint16), bool(msg.saturated)


# ----------------------------------------------------------------------------- trajectory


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
    _header(node, msg, stamp, frame_id)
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
    cert: CertificateParams,
    *,
    expected_frame: str | None = None,
    where: str = "trajectory",
) -> TrajectoryCommand:
    """Validate a BezierTrajectory and rebuild its curve and bounds (see the module docstring).

    Refused (ParameterError naming the field): a frame other than ``expected_frame``; lengths
    that disagree with num_segments x points_per_segment x dimension; a dimension other than 3
    or 4; a time-varying yaw row (PiecewiseBezier flies a constant yaw); a non-positive
    duration; gains or gammas the bounds cannot be computed for; carried bounds that differ
    from the recomputed ones (another vehicle, a_max or certificate than this node's).
    """
    _check_frame(where, msg.header.frame_id, expected_frame)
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
    _header(node, msg, stamp, frame_id)
    R = np.eye(3)
    poses = []
    for ti, pi in zip(t, p, strict=True):
        poses.append(pose_stamped_msg(node, start_time + float(ti), pi, R, frame_id))
    msg.poses = poses
    return msg


# ----------------------------------------------------------------------------- safe tube


def safe_tube_msg(
    node: MessageFactory, centers: ArrayLike, half_sizes: ArrayLike, margin: float, *, stamp: float, frame_id: str
) -> Any:
    """SafeTube of boxes ``centers[i] +- half_sizes[i]`` grown with obstacles inflated by ``margin``."""
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    h = np.asarray(half_sizes, dtype=float).reshape(-1, 3)
    if c.shape != h.shape:
        raise ParameterError("safe_tube", f"{c.shape[0]} centers but {h.shape[0]} half sizes")
    msg = node.message(SAFE_TUBE)()
    _header(node, msg, stamp, frame_id)
    point_cls, vec_cls = node.message(POINT), node.message(VECTOR3)
    centers_out, halves_out = [], []
    for ci, hi in zip(c, h, strict=True):
        pt, hv = point_cls(), vec_cls()
        _set_vec(pt, ci)
        _set_vec(hv, hi)
        centers_out.append(pt)
        halves_out.append(hv)
    msg.centers = centers_out
    msg.half_sizes = halves_out
    msg.margin = float(margin)
    return msg


def safe_tube_from_msg(msg: Any, where: str = "safe_tube") -> tuple[Array, Array, float]:
    """SafeTube -> (centers (N,3), half_sizes (N,3), margin); lengths must agree and half sizes be > 0."""
    c = np.array([_vec(p) for p in msg.centers], dtype=float).reshape(-1, 3)
    h = np.array([_vec(v) for v in msg.half_sizes], dtype=float).reshape(-1, 3)
    if c.shape != h.shape:
        raise ParameterError(f"{where}.half_sizes", f"has {h.shape[0]} entries, centers has {c.shape[0]}")
    if np.any(h <= 0.0):
        raise ParameterError(f"{where}.half_sizes", "every component must be > 0")
    return c, h, float(msg.margin)


# ----------------------------------------------------------------------------- markers

# RGBA per layer: what RViz/Foxglove users expect to tell apart at a glance.
_COLORS: dict[str, tuple[float, float, float, float]] = {
    "tube": (0.1, 0.8, 0.2, 0.18),
    "obstacles": (0.85, 0.1, 0.1, 0.9),
    "inflated_obstacles": (1.0, 0.55, 0.0, 0.25),
    "target": (0.1, 0.3, 1.0, 0.35),
    "domain": (0.6, 0.6, 0.6, 1.0),
    "trajectory": (1.0, 1.0, 1.0, 1.0),
}


def _color(msg: Any, rgba: tuple[float, float, float, float]) -> None:
    msg.r, msg.g, msg.b, msg.a = rgba


def _cube_marker(node: MessageFactory, ns: str, idx: int, lo: Array, hi: Array, stamp: float, frame_id: str) -> Any:
    cls: Any = node.message(MARKER)
    m = cls()
    _header(node, m, stamp, frame_id)
    m.ns, m.id, m.type, m.action = ns, idx, cls.CUBE, cls.ADD
    _set_vec(m.pose.position, 0.5 * (lo + hi))
    m.pose.orientation.w = 1.0
    # RViz draws nothing for a zero scale (the seed's zero-width pole): give it a visible 5 mm.
    _set_vec(m.scale, np.maximum(hi - lo, 5e-3))
    _color(m.color, _COLORS[ns])
    return m


def plan_markers_msg(
    node: MessageFactory,
    *,
    stamp: float,
    frame_id: str,
    tube_lower: ArrayLike,
    tube_upper: ArrayLike,
    obstacles_lower: ArrayLike,
    obstacles_upper: ArrayLike,
    margin: float,
    target_lower: ArrayLike,
    target_upper: ArrayLike,
    trajectory_points: ArrayLike,
    domain_lower: ArrayLike | None = None,
    domain_upper: ArrayLike | None = None,
) -> Any:
    """MarkerArray of a plan: a DELETEALL first (stale markers of an earlier plan go), then
    namespaces ``tube``, ``obstacles``, ``inflated_obstacles`` (by ``margin``, the infinity-norm
    inflation of (3.2)), ``target``, ``domain`` (line list of its edges) and ``trajectory`` (line strip)."""
    cls: Any = node.message(MARKER)
    markers: list[Any] = []
    clear = cls()
    _header(node, clear, stamp, frame_id)
    clear.action = cls.DELETEALL
    markers.append(clear)
    tl, tu = np.asarray(tube_lower, dtype=float).reshape(-1, 3), np.asarray(tube_upper, dtype=float).reshape(-1, 3)
    for i, (lo, hi) in enumerate(zip(tl, tu, strict=True)):
        markers.append(_cube_marker(node, "tube", i, lo, hi, stamp, frame_id))
    ol = np.asarray(obstacles_lower, dtype=float).reshape(-1, 3)
    ou = np.asarray(obstacles_upper, dtype=float).reshape(-1, 3)
    for i, (lo, hi) in enumerate(zip(ol, ou, strict=True)):
        markers.append(_cube_marker(node, "obstacles", i, lo, hi, stamp, frame_id))
        markers.append(_cube_marker(node, "inflated_obstacles", i, lo - margin, hi + margin, stamp, frame_id))
    markers.append(
        _cube_marker(
            node, "target", 0, np.asarray(target_lower, dtype=float), np.asarray(target_upper, dtype=float), stamp,
            frame_id,
        )
    )  # fmt: skip
    point_cls = node.message(POINT)

    def points(rows: Sequence[Array]) -> list[Any]:
        out = []
        for r in rows:
            pt = point_cls()
            _set_vec(pt, r)
            out.append(pt)
        return out

    if domain_lower is not None and domain_upper is not None:
        lo, hi = np.asarray(domain_lower, dtype=float), np.asarray(domain_upper, dtype=float)
        corners = [np.where([(k >> a) & 1 for a in range(3)], hi, lo) for k in range(8)]
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
        m = cls()
        _header(node, m, stamp, frame_id)
        m.ns, m.id, m.type, m.action = "domain", 0, cls.LINE_LIST, cls.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 0.01
        _color(m.color, _COLORS["domain"])
        m.points = points([corners[i] for e in edges for i in e])
        markers.append(m)
    m = cls()
    _header(node, m, stamp, frame_id)
    m.ns, m.id, m.type, m.action = "trajectory", 0, cls.LINE_STRIP, cls.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 0.01  # line width [m]
    _color(m.color, _COLORS["trajectory"])
    m.points = points(list(np.asarray(trajectory_points, dtype=float).reshape(-1, 3)))
    markers.append(m)
    out = node.message(MARKER_ARRAY)()
    out.markers = markers
    return out


# ----------------------------------------------------------------------------- status


def tracking_status_msg(
    node: MessageFactory,
    t: float,
    *,
    frame_id: str,
    state: int,
    detail: str,
    e_p: float = 0.0,
    e_v: float = 0.0,
    e_r: float = 0.0,
    e_w: float = 0.0,
    v1: float = 0.0,
    v2: float = 0.0,
    l_p: float = 0.0,
    l_v: float = 0.0,
    bound: float = 0.0,
    trajectory_time: float = -1.0,
) -> Any:
    """TrackingStatus stamped t (errors are norms; ``state`` one of the message's constants)."""
    msg = node.message(TRACKING_STATUS)()
    _header(node, msg, t, frame_id)
    msg.e_p, msg.e_v, msg.e_r, msg.e_w = float(e_p), float(e_v), float(e_r), float(e_w)
    msg.v1, msg.v2, msg.l_p, msg.l_v, msg.bound = float(v1), float(v2), float(l_p), float(l_v), float(bound)
    msg.state = int(state)
    msg.detail = detail
    msg.trajectory_time = float(trajectory_time)
    return msg


# ----------------------------------------------------------------------------- parameters


def default_child_frame(namespace: str) -> str:
    """The vehicle's frame name: the namespace's last token ('/cf1' -> 'cf1'), else REP 105's ``base_link``."""
    token = namespace.strip("/").split("/")[-1]
    return token or "base_link"


class ParameterReader:
    """Declare a node's parameters with their defaults (ros2/examples style), validating values.

    ``reader(name, default, description, ...)`` declares ``name`` typed by ``default`` and
    returns its value. A value outside its ``choices`` or range is rejected with an error
    log naming the parameter, and the default is used instead (the node keeps running).
    An override of the wrong type is rejected by the transport (ParameterError naming it);
    it is logged here and the default is used when the backend can ignore the override
    (``ignore_override``), otherwise the error propagates and the node refuses to start:
    a misconfigured controller must fail closed rather than fly on a value nobody chose.
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.rejected: list[str] = []

    def _reject(self, name: str, problem: str, default: Any) -> Any:
        line = f"rejected parameter '{name}': {problem}; using the default {default!r}"
        self.rejected.append(line)
        self.node.logger.error(line)
        return default

    def __call__(
        self,
        name: str,
        default: Any,
        description: str = "",
        *,
        choices: Sequence[Any] | None = None,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: float | None = None,
        length: int | None = None,
    ) -> Any:
        try:
            value = self.node.declare_parameter(name, default, description)
        except ParameterError as exc:
            line = f"rejected parameter override: {exc}"
            self.node.logger.error(line)
            self.rejected.append(line)
            try:
                return self.node.declare_parameter(name, default, description, ignore_override=True)
            except TypeError:
                raise exc from None
        if choices is not None and value not in choices:
            return self._reject(name, f"must be one of {list(choices)}, got {value!r}", default)
        items = value if isinstance(value, list) else [value]
        if length is not None and len(items) != length:
            return self._reject(name, f"must have {length} elements, got {len(items)}", default)
        for x in items:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                continue
            if isinstance(x, float) and math.isnan(x):
                return self._reject(name, "must not be NaN", default)
            if minimum is not None and not x >= minimum:
                return self._reject(name, f"must be >= {minimum}, got {value!r}", default)
            if exclusive_minimum is not None and not x > exclusive_minimum:
                return self._reject(name, f"must be > {exclusive_minimum}, got {value!r}", default)
            if maximum is not None and not x <= maximum:
                return self._reject(name, f"must be <= {maximum}, got {value!r}", default)
        return value
