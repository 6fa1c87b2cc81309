"""What a Crazyswarm2 client sends the ``crazyflie_server``: firmware parameters and high-level requests.

Crazyswarm2's server (IMRCLab/crazyswarm2 ``crazyflie/src/crazyflie_server.cpp``) mirrors
every firmware parameter of a vehicle ``<name>`` as a ROS parameter of the node
``crazyflie_server`` named ``<name>.params.<group>.<param>``, typed as the firmware's TOC
entry (``uint8``..``int32`` -> ROS integer, ``float`` -> ROS double; rclcpp refuses a value
of the other type), and writes a changed one to the vehicle (``change_parameter``).

The client mode selects the firmware's Lee controller and writes its gains:

- ``ctrlLee.*``: :meth:`~quadsafe_ros.crazyflie.firmware_gains.LeeFirmwareGains.parameters`
  of the certified gains (2.23) -> ``ctrlLee`` (Kpos_P = kp/m, Kpos_D = kv/m, KR = kR,
  Kw = kw, integral gains 0, mass and diag(J)), in that order (integral gains zeroed and
  mass and inertia written before the proportional and derivative gains change);
- then ``stabilizer.controller`` = 5 (``ControllerTypeLee`` in the firmware's
  ``controller.h``: AutoSelect 0, PID 1, Mellinger 2, INDI 3, Brescianini 4, Lee 5), an
  integer.

The failsafe's high-level landing (the server's ``land`` service, the firmware's
high-level commander): ``notify_setpoints_stop`` first (the low-level stream ends; the last
setpoint stays valid ``NOTIFY_REMAIN_VALID_MS``), then ``land`` to the floor over the
duration :func:`~quadsafe_ros.crazyflie.setpoint_packing.landing_duration` gives (never
faster than LANDING_SPEED on average).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from quadsafe_ros.crazyflie.firmware_gains import LEE_CONTROLLER, LeeFirmwareGains
from quadsafe_ros.crazyflie.setpoint_packing import landing_duration
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.values import finite_number

__all__ = [
    "CONTROLLER_PARAMETER",
    "LAND_HEIGHT_ABOVE_FLOOR",
    "NOTIFY_REMAIN_VALID_MS",
    "LandRequest",
    "lee_server_parameters",
    "server_landing",
    "server_parameter_name",
    "split_server_parameter",
]

CONTROLLER_PARAMETER = "stabilizer.controller"
"""The firmware parameter that selects the onboard controller (uint8)."""

NOTIFY_REMAIN_VALID_MS = 100
"""notify_setpoints_stop's remain_valid_millisecs (Crazyswarm2's Python API default)."""

LAND_HEIGHT_ABOVE_FLOOR = 0.04
"""m: the height ``land`` aims at above the floor (Crazyswarm2's examples land to 0.04 m;
the firmware's high-level commander then cuts the setpoint on touching down)."""

MIN_LAND_DURATION = 0.1
"""s: the shortest ``land`` requested (from on or near the floor)."""

_VEHICLE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _vehicle(name: str) -> str:
    if not isinstance(name, str) or not _VEHICLE_NAME.match(name):
        raise ParameterError("server.vehicle_name", f"must be a ROS name token (e.g. cf1), got {name!r}")
    return name


def server_parameter_name(vehicle: str, firmware_parameter: str) -> str:
    """``<vehicle>.params.<group>.<param>``: the crazyflie_server's name of a firmware parameter."""
    group, sep, param = str(firmware_parameter).partition(".")
    if not sep or not group or not param or "." in param:
        raise ParameterError("server.parameter", f"must be '<group>.<param>', got {firmware_parameter!r}")
    return f"{_vehicle(vehicle)}.params.{group}.{param}"


def split_server_parameter(name: str) -> tuple[str, str]:
    """``cf1.params.ctrlLee.KR_x`` -> (``cf1``, ``ctrlLee.KR_x``); anything else is refused naming it."""
    parts = str(name).split(".")
    if len(parts) != 4 or parts[1] != "params" or not all(parts):
        raise ParameterError(name, "is not a '<vehicle>.params.<group>.<param>' parameter of crazyflie_server")
    return _vehicle(parts[0]), f"{parts[2]}.{parts[3]}"


def lee_server_parameters(vehicle: str, gains: LeeFirmwareGains) -> dict[str, int | float]:
    """The crazyflie_server parameters that select Lee with ``gains`` (module docstring), in write order.

    Floats for ``ctrlLee.*`` (the server declares float firmware parameters as doubles),
    the integer 5 last for ``stabilizer.controller``. Non-finite gains are refused.
    """
    if not isinstance(gains, LeeFirmwareGains):
        raise ParameterError("gains", f"must be LeeFirmwareGains, got {type(gains).__name__}")
    out: dict[str, int | float] = {}
    for key, value in gains.parameters().items():
        out[server_parameter_name(vehicle, key)] = finite_number(key, value)
    out[server_parameter_name(vehicle, CONTROLLER_PARAMETER)] = int(LEE_CONTROLLER)
    return out


@dataclass(frozen=True)
class LandRequest:
    """crazyflie_interfaces/srv/Land's request: height [m, world], duration [s], group_mask (0: this vehicle)."""

    height: float
    duration: float
    group_mask: int = 0


def server_landing(start_z: float, floor_z: float, min_duration: float) -> LandRequest:
    """The ``land`` request of the failsafe from height ``start_z``: to the floor (+ LAND_HEIGHT_ABOVE_FLOOR),
    over :func:`landing_duration` (at least ``min_duration``, average speed within LANDING_SPEED)."""
    z0 = finite_number("land.start_z", start_z)
    floor = finite_number("land.floor_z", floor_z)
    height = floor + LAND_HEIGHT_ABOVE_FLOOR
    duration = landing_duration(max(z0, height), height, min_duration)
    return LandRequest(height=height, duration=max(duration, MIN_LAND_DURATION))
