"""Crazyswarm2 client mode, the pure parts: the server parameters of the Lee gains, the stand-in server's
rules (parameters typed as rclcpp types them, Lee only, arming, the high-level landing), the server's
names and our layouts (issue 13 items 1-2)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.crazyflie.firmware_gains import LEE_CONTROLLER, certified_gains_from_lee, lee_firmware_gains
from quadsafe_ros.crazyflie.server_parameters import (
    LAND_HEIGHT_ABOVE_FLOOR,
    lee_server_parameters,
    server_landing,
    server_parameter_name,
    split_server_parameter,
)
from quadsafe_ros.crazyflie.setpoint_packing import LANDING_SPEED
from quadsafe_ros.crazyflie.standin_server import FIRMWARE_PARAMETERS, StandInServer, SupervisorInfo
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.transport.crazyswarm2 import (
    colliding_topics,
    layout_pose_source,
    server_inputs,
    server_outputs,
    server_services,
)

LAB = load_scenario("lab")
GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)


def lee_values(gains: ControlGains = GAINS) -> dict[str, int | float]:
    return lee_server_parameters("cf1", lee_firmware_gains(gains, LAB.vehicle))


def test_the_lee_parameters_are_named_and_typed_as_the_server_declares_them() -> None:
    values = lee_values()
    names = list(values)
    assert all(n.startswith("cf1.params.") for n in names)
    # Gains first, the controller switch last, an integer (uint8 -> ROS integer), = 5 (ControllerTypeLee).
    assert names[-1] == "cf1.params.stabilizer.controller" and values[names[-1]] == 5 == LEE_CONTROLLER
    assert type(values[names[-1]]) is int
    assert all(type(values[n]) is float for n in names[:-1])
    assert values["cf1.params.ctrlLee.Kpos_Px"] == pytest.approx(GAINS.kp / LAB.vehicle.mass)
    assert values["cf1.params.ctrlLee.Kw_z"] == GAINS.kw
    assert values["cf1.params.ctrlLee.KI_x"] == 0.0 and values["cf1.params.ctrlLee.Kpos_Iz"] == 0.0
    # Every name the firmware has (controller_lee.c's PARAM_ADD), none it lacks.
    assert {split_server_parameter(n)[1] for n in names} <= set(FIRMWARE_PARAMETERS)


@settings(max_examples=40, deadline=None)
@given(
    kp=st.floats(1e-3, 5.0),
    kv=st.floats(1e-3, 5.0),
    kR=st.floats(1e-5, 0.1),
    kw=st.floats(1e-6, 0.01),
)
def test_the_stand_in_flies_exactly_the_gains_it_was_sent(kp: float, kv: float, kR: float, kw: float) -> None:
    gains = ControlGains(kp=kp, kv=kv, kR=kR, kw=kw)
    fw = lee_firmware_gains(gains, LAB.vehicle)
    server = StandInServer("cf1", LAB.vehicle)
    assert server.lee_gains()[0] is None  # the firmware's default controller is not Lee
    for name, value in lee_server_parameters("cf1", fw).items():
        assert server.set_parameter(name, value) is None, name
    flown, note = server.lee_gains()
    assert flown == fw and note == ""
    back, mass, _ = certified_gains_from_lee(
        {k: float(v) for k, v in server.values.items() if k.startswith("ctrlLee.")}
    )
    assert back.kp == pytest.approx(kp, rel=1e-12) and back.kw == pytest.approx(kw, rel=1e-12)
    assert mass == LAB.vehicle.mass


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("cf1.params.stabilizer.controller", 5.0, "is of type {integer}, setting it to {double}"),
        ("cf1.params.ctrlLee.KR_x", 1, "is of type {double}, setting it to {integer}"),
        ("cf1.params.ctrlLee.KR_x", True, "setting it to {bool}"),
        ("cf1.params.ctrlLee.KR_x", math.nan, "not a finite number"),
        ("cf1.params.ctrlLee.nope", 1.0, "not declared"),
        ("cf2.params.ctrlLee.KR_x", 1.0, "not declared"),
        ("ctrlLee.KR_x", 1.0, "not declared"),
        ("cf1.params.stabilizer.controller", 300, "uint8"),
    ],
)
def test_the_stand_in_refuses_what_rclcpp_and_the_firmware_refuse(name: str, value: object, words: str) -> None:
    server = StandInServer("cf1", LAB.vehicle)
    before = dict(server.values)
    why = server.set_parameter(name, value)
    assert why is not None and words in why
    assert server.values == before


def test_a_setpoint_is_refused_until_lee_is_selected_and_the_brushless_armed() -> None:
    server = StandInServer("cf1", LAB.vehicle)
    assert "not armed" in (server.low_level_refusal() or "")
    server.arm(True)
    why = server.low_level_refusal() or ""
    assert "stabilizer.controller is 0, not 5 (Lee)" in why
    assert server.set_parameter("cf1.params.stabilizer.controller", 5) is None
    assert server.low_level_refusal() is None
    gains, note = server.lee_gains()
    assert gains is not None and "integral gains" in note  # the firmware's default KI = 0.03 is not simulated
    server.on_emergency()
    assert "emergency" in (server.low_level_refusal() or "")
    server.arm(True)  # an emergency stop stays latched
    assert not server.armed and server.supervisor_info() & SupervisorInfo.IS_LOCKED


def test_notify_then_land_hands_over_to_a_landing_that_ends_idle_on_the_floor() -> None:
    server = StandInServer("cf1", LAB.vehicle)
    server.arm(True)
    server.set_parameter("cf1.params.stabilizer.controller", 5)
    server.on_low_level(0.0)
    assert server.supervisor_info() & SupervisorInfo.IS_FLYING
    start = np.array([0.2, -0.1, 1.0])
    land = server_landing(start[2], 0.0, 2.0)
    assert land.height == LAND_HEIGHT_ABOVE_FLOOR and land.duration >= 2.0
    server.notify_setpoints_stop(10.0, 100)
    assert server.land(10.0, land.height, land.duration, start, 0.3) is None
    assert not server.high_level_active(10.05)  # the last low-level setpoint is valid 100 ms
    assert server.high_level_active(10.1)
    zs = [server.high_level_setpoint(10.1 + k * 0.05) for k in range(int(land.duration / 0.05) + 2)]
    heights = [sp.position[2] for sp in zs if sp is not None]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(heights))
    assert heights[0] == pytest.approx(1.0, abs=1e-3) and heights[-1] == pytest.approx(land.height)
    last = server.high_level_setpoint(10.0 + land.duration + 1.0)
    assert last is not None and last.acceleration[2] == pytest.approx(-LAB.vehicle.gravity)  # idle: thrust 0
    assert not server.supervisor_info() & SupervisorInfo.IS_FLYING
    # A new low-level setpoint takes the priority back (the firmware's commander).
    server.on_low_level(20.0)
    assert not server.high_level_active(20.0)


def test_land_is_ignored_unarmed_or_without_an_estimate() -> None:
    server = StandInServer("cf1", LAB.vehicle)
    assert "not armed" in (server.land(0.0, 0.04, 2.0, (0, 0, 1), 0.0) or "")
    server.arm(True)
    assert "no position estimate" in (server.land(0.0, 0.04, 2.0, (0, math.nan, 1), 0.0) or "")
    assert server.high_level_setpoint(1.0) is None


@settings(max_examples=50, deadline=None)
@given(z=st.floats(-1.0, 5.0), floor=st.floats(-1.0, 1.0), d=st.floats(0.0, 5.0))
def test_the_failsafe_landing_is_never_faster_than_the_landing_speed(z: float, floor: float, d: float) -> None:
    land = server_landing(z, floor, d)
    assert math.isfinite(land.height) and math.isfinite(land.duration)
    assert land.height == pytest.approx(floor + LAND_HEIGHT_ABOVE_FLOOR)
    assert land.duration >= max(d, 0.1) - 1e-12
    assert max(z - land.height, 0.0) / land.duration <= LANDING_SPEED + 1e-9


def test_server_names_and_the_layouts() -> None:
    assert server_parameter_name("cf1", "ctrlLee.KR_x") == "cf1.params.ctrlLee.KR_x"
    for bad in ("ctrlLee", "a.b.c", ""):
        with pytest.raises(ParameterError):
            server_parameter_name("cf1", bad)
    with pytest.raises(ParameterError):
        server_parameter_name("cf/1", "ctrlLee.KR_x")
    assert server_services("cf1") == {
        "/cf1/arm": "crazyflie_interfaces/srv/Arm",
        "/cf1/land": "crazyflie_interfaces/srv/Land",
        "/cf1/takeoff": "crazyflie_interfaces/srv/Takeoff",
        "/cf1/notify_setpoints_stop": "crazyflie_interfaces/srv/NotifySetpointsStop",
        "/cf1/emergency": "std_srvs/srv/Empty",
    }
    assert server_inputs("cf1")["/cf1/cmd_full_state"][0] == "crazyflie_interfaces/msg/FullState"
    assert {"/cf1/pose", "/cf1/odom", "/cf1/status", "/poses", "/tf"} <= set(server_outputs("cf1"))
    assert colliding_topics({"/cf1/pose", "/cf1/cmd_full_state", "/cf1/trajectory"}, "cf1") == ["/cf1/pose"]
    assert layout_pose_source("motion_capture_tracking") == "named_pose_array"
    assert layout_pose_source("server_pose") == "pose"
    with pytest.raises(ParameterError, match="lab_layout"):
        layout_pose_source("vicon")
