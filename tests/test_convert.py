"""Message <-> core conversions (quadsafe_ros.transport.messages), on the DDS backend's message classes.

Specification: every conversion is exact (round trips), follows the frame conventions
(REP 103/105; nav_msgs twist in the child frame), and refuses bad input naming the field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from node_harness import LAB, SEED_GAINS, SEED_GAMMAS, lab_bounds, line_trajectory

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.frames import Y_UP_TO_ENU, mocap_to_enu
from quadsafe_ros.geometry.so3 import exp_so3, is_rotation
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.parameters import InitialSetParams
from quadsafe_ros.transport import messages
from quadsafe_ros.transport.clock import seconds_to_stamp
from quadsafe_ros.transport.guards import finite_check
from quadsafe_ros.transport.messages import types
from quadsafe_ros.transport.parameter_reader import ParameterReader, default_child_frame


class Factory:
    """The two things conversions need from a node, on the DDS backend's classes."""

    def message(self, type_name: str) -> type:
        return types.idl_class(type_name)

    def time_msg(self, t: float) -> Any:
        sec, nanosec = seconds_to_stamp(t)
        return types.idl_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


F = Factory()
vec3 = st.lists(st.floats(-100, 100, allow_nan=False), min_size=3, max_size=3).map(np.array)
rotvec = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=3, max_size=3).map(np.array)
stamp = st.floats(0.0, 2.0e9, allow_nan=False)


def wire(msg: Any, name: str) -> Any:
    """Through the CDR bytes and back: what the receiving node really gets."""
    return types.idl_deserialize(types.serialize(msg, name), name)


@settings(max_examples=60, deadline=None)
@given(t=stamp, p=vec3, w=rotvec)
def test_pose_round_trip_is_exact(t: float, p: np.ndarray, w: np.ndarray) -> None:
    R = exp_so3(w)
    msg = wire(messages.pose_stamped_msg(F, t, p, R, "world"), messages.POSE)
    m = messages.pose_stamped_from_msg(msg, expected_frame="world")
    assert m.t == pytest.approx(t, abs=1e-9 * max(1.0, t))
    np.testing.assert_allclose(m.p, p, rtol=0, atol=0)
    np.testing.assert_allclose(m.R, R, atol=1e-12)
    q = msg.pose.orientation
    assert q.w >= 0.0 and math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-12)


@settings(max_examples=60, deadline=None)
@given(p=vec3, v=vec3, w=rotvec, rates=vec3)
def test_odometry_twist_is_in_the_child_frame(p: np.ndarray, v: np.ndarray, w: np.ndarray, rates: np.ndarray) -> None:
    R = exp_so3(w)
    state = QuadState(p[None], v[None], R[None], rates[None])
    msg = wire(messages.odometry_msg(F, 12.5, state, "world", "cf1"), messages.ODOM)
    assert msg.child_frame_id == "cf1" and msg.header.frame_id == "world"
    lin = np.array([msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z])
    np.testing.assert_allclose(lin, R.T @ v, atol=1e-9)  # body-frame velocity (nav_msgs convention)
    t, back = messages.odometry_from_msg(msg, expected_frame="world")
    assert t == 12.5
    np.testing.assert_allclose(back.v[0], v, atol=1e-9)
    np.testing.assert_allclose(back.w[0], rates, atol=0)
    np.testing.assert_allclose(back.p[0], p, atol=0)


def test_non_unit_quaternion_and_wrong_frame_are_refused_by_name() -> None:
    msg = messages.pose_stamped_msg(F, 1.0, np.zeros(3), np.eye(3), "world")
    msg.pose.orientation.w = 1.01
    with pytest.raises(ParameterError, match=r"pose\.pose\.orientation.*norm 1\.01"):
        messages.pose_stamped_from_msg(msg)
    msg.pose.orientation.w = 1.0005  # within the tolerance: a rounding, not a corruption
    assert is_rotation(messages.pose_stamped_from_msg(msg).R)
    msg.header.frame_id = "map"
    with pytest.raises(ParameterError, match=r"pose\.header\.frame_id.*'map'.*'world'"):
        messages.pose_stamped_from_msg(msg, expected_frame="world")


def _traj_msg(curve: Any = None, bounds: Any = None, start: float = 0.0) -> Any:
    return messages.trajectory_msg(
        F, curve or line_trajectory(), bounds or lab_bounds(), stamp=5.0, start_time=start, frame_id="world"
    )


def _from(msg: Any, **kw: Any) -> messages.TrajectoryCommand:
    return messages.trajectory_from_msg(
        msg, LAB.vehicle, kw.pop("a_max", LAB.limits.a_max), kw.pop("cert", LAB.initial_set), **kw
    )


@pytest.mark.parametrize("psi", [0.0, 0.7])
def test_trajectory_round_trip_rebuilds_curve_and_bounds(psi: float) -> None:
    curve = line_trajectory(duration=4.0, psi=psi)
    msg = wire(_traj_msg(curve, start=7.25), messages.TRAJECTORY)
    assert msg.dimension == (4 if psi else 3)
    cmd = _from(msg, expected_frame="world")
    np.testing.assert_array_equal(cmd.trajectory.control_points, curve.control_points)
    np.testing.assert_array_equal(cmd.trajectory.durations, curve.durations)
    assert cmd.trajectory.psi == psi
    assert cmd.start_time == 7.25 and cmd.stamp == 5.0 and cmd.frame_id == "world"
    b = lab_bounds()
    assert cmd.gains == SEED_GAINS
    assert (cmd.bounds.L_p, cmd.bounds.L_v, cmd.bounds.V2_bar, cmd.bounds.beta) == (b.L_p, b.L_v, b.V2_bar, b.beta)
    t = np.linspace(0, 4, 9)
    np.testing.assert_allclose(cmd.trajectory.flat_output(t).p, curve.flat_output(t).p, atol=0)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda m: setattr(m, "num_segments", 2), r"trajectory\.durations"),
        (lambda m: setattr(m, "dimension", 5), r"trajectory\.dimension"),
        (lambda m: setattr(m, "points_per_segment", 1), r"trajectory\.points_per_segment"),
        (lambda m: setattr(m, "control_points", list(m.control_points)[:-1]), r"trajectory\.control_points"),
        (lambda m: setattr(m, "durations", [-1.0]), r"trajectory\.durations"),
        (lambda m: setattr(m, "kp", -0.05), r"trajectory\.gains\.kp"),
        (lambda m: setattr(m, "gamma1", 1.5), r"trajectory\.gamma1"),
        (lambda m: setattr(m, "l_p", m.l_p * 0.9), r"trajectory\.l_p.*disagree"),
        (lambda m: setattr(m, "beta", m.beta * 2), r"trajectory\.beta"),
    ],
)
def test_invalid_trajectories_are_refused_naming_the_field(edit: Any, field: str) -> None:
    msg = _traj_msg()
    edit(msg)
    with pytest.raises(ParameterError, match=field):
        _from(msg)


def test_time_varying_yaw_and_foreign_certificate_are_refused() -> None:
    msg = _traj_msg(line_trajectory(psi=0.3))
    cps = list(msg.control_points)
    cps[3] = 0.4  # the yaw of the first control point differs from the others
    msg.control_points = cps
    with pytest.raises(ParameterError, match="yaw row varies"):
        _from(msg)
    # Bounds computed for another a_max or initial set: the receiver's problem is not the planner's.
    with pytest.raises(ParameterError, match=r"l_p"):
        _from(_traj_msg(), a_max=(0.2, 0.2, 9.9))
    with pytest.raises(ParameterError, match=r"v2_bar|l_p"):
        _from(_traj_msg(), cert=InitialSetParams(psi_bar=0.004))
    with pytest.raises(ParameterError, match="frame_id"):
        _from(_traj_msg(), expected_frame="map")


def test_commands_round_trip_and_refuse_impossible_values() -> None:
    msg = wire(messages.thrust_torque_msg(F, 2.0, 0.3, [1e-4, -2e-4, 3e-5], "cf1"), messages.THRUST_TORQUE)
    t, f, tau = messages.thrust_torque_from_msg(msg)
    assert (t, f) == (2.0, 0.3) and tau.tolist() == [1e-4, -2e-4, 3e-5]
    msg.thrust = -0.01
    with pytest.raises(ParameterError, match=r"thrust.*>= 0"):
        messages.thrust_torque_from_msg(msg)
    pwm = wire(
        messages.motor_pwm_msg(F, 3.0, np.array([0, 1, 65535, 30000], dtype=np.uint16), True, "cf1"), messages.MOTOR_PWM
    )
    t, values, sat = messages.motor_pwm_from_msg(pwm)
    assert t == 3.0 and values.tolist() == [0, 1, 65535, 30000] and sat
    with pytest.raises(ParameterError, match="0..65535"):
        messages.motor_pwm_msg(F, 3.0, [0, 1, 65536, 2], False, "cf1")
    with pytest.raises(ParameterError, match="0..65535"):
        messages.motor_pwm_msg(F, 3.0, [-1, 1, 2, 2], False, "cf1")


def test_safe_tube_round_trip_and_validation() -> None:
    c = np.array([[0.0, 0.0, 1.0], [0.5, 0.2, 1.0]])
    h = np.array([[0.2, 0.3, 0.4], [0.1, 0.1, 0.1]])
    msg = wire(messages.safe_tube_msg(F, c, h, 0.25, stamp=1.0, frame_id="world"), messages.SAFE_TUBE)
    c2, h2, margin = messages.safe_tube_from_msg(msg)
    np.testing.assert_array_equal(c2, c)
    np.testing.assert_array_equal(h2, h)
    assert margin == 0.25
    msg.half_sizes = msg.half_sizes[:1]
    with pytest.raises(ParameterError, match="half_sizes"):
        messages.safe_tube_from_msg(msg)


def test_path_and_markers_show_the_plan() -> None:
    curve = line_trajectory(duration=2.0)
    path = wire(messages.path_msg(F, curve, stamp=1.0, start_time=10.0, frame_id="world", per_segment=8), messages.PATH)
    assert len(path.poses) == 9
    first, last = path.poses[0], path.poses[-1]
    assert messages.stamp_seconds(first.header.stamp) == 10.0 and messages.stamp_seconds(last.header.stamp) == 12.0
    np.testing.assert_allclose(messages.pose_from_msg(last.pose)[0], curve.flat_output(2.0).p[0])
    olo, ohi = LAB.obstacle_bounds()
    lo, hi = np.array([[-1.0, -1.0, 0.5]]), np.array([[-0.1, -0.2, 1.2]])
    arr = wire(
        messages.plan_markers_msg(
            F,
            stamp=1.0,
            frame_id="world",
            tube_lower=lo,
            tube_upper=hi,
            obstacles_lower=olo,
            obstacles_upper=ohi,
            margin=0.2,
            target_lower=LAB.target.lower,
            target_upper=LAB.target.upper,
            trajectory_points=curve.sample(8)[1],
            domain_lower=LAB.domain.lower,
            domain_upper=LAB.domain.upper,
        ),
        messages.MARKER_ARRAY,
    )
    M = types.idl_class(messages.MARKER)
    assert arr.markers[0].action == M.DELETEALL  # a new plan clears the old one in RViz
    by_ns = {m.ns: m for m in arr.markers[1:]}
    assert set(by_ns) == {"tube", "obstacles", "inflated_obstacles", "target", "domain", "trajectory"}
    size = lambda m: np.array([m.scale.x, m.scale.y, m.scale.z])  # noqa: E731
    np.testing.assert_allclose(size(by_ns["tube"]), (hi - lo)[0])
    np.testing.assert_allclose(size(by_ns["inflated_obstacles"]), size(by_ns["obstacles"]) + 0.4)
    assert by_ns["trajectory"].type == M.LINE_STRIP and len(by_ns["trajectory"].points) == 9
    assert len(by_ns["domain"].points) == 24  # 12 edges of the domain box
    assert finite_check(arr) is None


def test_y_up_mocap_frames_become_enu() -> None:
    # A body pitched nose-up in a Y-up world: Y-up x forward, y up; rotation about the Y-up z axis.
    R_yup = exp_so3(np.array([0.0, 0.0, 0.3]))
    q = np.r_[0.0, 0.0, math.sin(0.15), math.cos(0.15)]
    p, R = mocap_to_enu([1.0, 2.0, 3.0], q, "y_up")
    np.testing.assert_allclose(p, [1.0, -3.0, 2.0])  # height (Y-up y) becomes ENU z
    C = Y_UP_TO_ENU
    np.testing.assert_allclose(R, C @ R_yup @ C.T, atol=1e-12)
    assert is_rotation(R)
    # Rotation about the Y-up z axis is rotation about the ENU -y axis: pitch, not yaw.
    np.testing.assert_allclose(R, exp_so3(np.array([0.0, -0.3, 0.0])), atol=1e-12)
    with pytest.raises(ParameterError, match="orientation"):
        mocap_to_enu([0, 0, 0], [0, 0, 0, 2.0], "z_up")


def test_third_party_named_pose_array_is_registered_from_its_msg_files() -> None:
    cls = messages.ensure_message_type(F, "motion_capture_tracking_interfaces/msg/NamedPoseArray")
    msg = cls()
    pose_cls = messages.ensure_message_type(F, "motion_capture_tracking_interfaces/msg/NamedPose")
    entry = pose_cls(name="cf1")
    entry.pose.orientation.w = 1.0
    msg.poses = [entry]
    back = wire(msg, "motion_capture_tracking_interfaces/msg/NamedPoseArray")
    assert back.poses[0].name == "cf1" and back.poses[0].pose.orientation.w == 1.0
    assert types.type_hash("motion_capture_tracking_interfaces/msg/NamedPoseArray").startswith("RIHS01_")
    with pytest.raises(QuadsafeError, match="not available"):
        messages.ensure_message_type(F, "no_such_pkg/msg/Nothing")


class FakeParamNode:
    """Parameter behaviour of a node without DDS: the transport's real ParameterStore."""

    def __init__(self, overrides: dict[str, Any]) -> None:
        from quadsafe_ros.transport.params import ParameterStore

        self.store = ParameterStore("/cf1/test", {k: (v, f"-p {k}") for k, v in overrides.items()})
        self.errors: list[str] = []
        self.namespace = "/cf1"
        outer = self

        class Log:
            def error(self, msg: str) -> None:
                outer.errors.append(msg)

        self.logger = Log()

    def declare_parameter(self, name: str, default: Any, description: str = "", *, constraints: Any = None) -> Any:
        return self.store.declare(name, default, description)  # neither enforces constraints nor ignores overrides


def test_parameter_reader_rejects_out_of_range_values_and_uses_the_default() -> None:
    node = FakeParamNode({"rate": -5.0, "mode": "sideways", "xyz": [1.0, 2.0], "ok": 3.0})
    read = ParameterReader(node)
    assert read("rate", 100.0, exclusive_minimum=0.0) == 100.0
    assert read("mode", "pose", choices=("pose", "odom")) == "pose"
    assert read("xyz", [0.0, 0.0, 0.0], length=3) == [0.0, 0.0, 0.0]
    assert read("ok", 1.0, minimum=0.0) == 3.0
    assert len(node.errors) == 3
    assert "rejected parameter 'rate': must be > 0.0" in node.errors[0]
    assert "'mode'" in node.errors[1] and "'xyz'" in node.errors[2]


def test_wrong_type_parameter_is_logged_and_fails_closed() -> None:
    node = FakeParamNode({"pose_timeout_s": 1})
    read = ParameterReader(node)
    with pytest.raises(ParameterError, match=r"pose_timeout_s.*expects type double"):
        read("pose_timeout_s", 0.1)
    assert "rejected parameter override" in node.errors[0] and "pose_timeout_s" in node.errors[0]


def test_default_child_frame_is_the_vehicle_name() -> None:
    assert default_child_frame("/cf1") == "cf1"
    assert default_child_frame("/lab/cf7") == "cf7"
    assert default_child_frame("/") == "base_link"


def test_uniform_bounds_helper_matches_the_seed_gains() -> None:
    b = uniform_bounds(LAB.vehicle, SEED_GAINS, *SEED_GAMMAS, LAB.limits.a_max, LAB.initial_set)
    assert b.L_p == lab_bounds().L_p and 0.2 < b.L_p < 0.4  # the seed's gains give about 0.333 m (seed-facts)


@settings(max_examples=60, deadline=None)
@given(
    t=stamp,
    vals=st.lists(st.floats(-32.0, 32.0, allow_nan=False), min_size=12, max_size=12),
    w=rotvec,
)
def test_full_state_round_trip_is_exact(t: float, vals: list[float], w: np.ndarray) -> None:
    from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint
    from quadsafe_ros.geometry.so3 import quaternion_from_rotation

    q = quaternion_from_rotation(exp_so3(w))
    sp = FullStateSetpoint(
        tuple(vals[0:3]), tuple(vals[3:6]), tuple(vals[6:9]), tuple(float(c) for c in q), tuple(vals[9:12])
    )  # type: ignore[arg-type]
    msg = wire(messages.full_state_msg(F, t, sp, "world"), messages.FULL_STATE)
    t2, back = messages.full_state_from_msg(msg, expected_frame="world")
    assert t2 == pytest.approx(t, abs=1e-9 * max(1.0, t))
    for name in ("position", "velocity", "acceleration", "body_rate"):
        assert getattr(back, name) == getattr(sp, name), name
    np.testing.assert_allclose(back.quaternion, sp.quaternion, atol=1e-15)
    # Crazyswarm2's layout: pose, twist (linear: velocity, angular: body rates), acc.
    assert (msg.twist.angular.x, msg.acc.z, msg.pose.position.y) == (vals[9], vals[8], vals[1])


def test_full_state_refusals_name_the_field() -> None:
    from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint, SetpointRangeError

    sp = FullStateSetpoint((0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3, (0.0, 0.0, 0.0, 1.0), (0.0,) * 3)  # type: ignore[arg-type]
    msg = messages.full_state_msg(F, 1.0, sp, "world")
    with pytest.raises(ParameterError, match=r"^cmd_full_state.header.frame_id"):
        messages.full_state_from_msg(msg, expected_frame="map")
    msg.acc.z = 40.0  # beyond what the radio's int16 mm/s^2 carries
    with pytest.raises(SetpointRangeError, match=r"^cmd_full_state\.acceleration\.z"):
        messages.full_state_from_msg(msg)
    msg.acc.z = 0.0
    msg.pose.orientation.w = 2.0
    with pytest.raises(ParameterError, match=r"^cmd_full_state.pose.orientation"):
        messages.full_state_from_msg(msg)
