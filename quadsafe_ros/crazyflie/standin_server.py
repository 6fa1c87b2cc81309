"""A stand-in for Crazyswarm2's ``crazyflie_server`` and one Crazyflie 2.1 Brushless behind it, as pure logic.

What the SIL's simulated vehicle (sim_node ``server: crazyswarm2``) does with what a client
sends the real server (IMRCLab/crazyswarm2 ``crazyflie/src/crazyflie_server.cpp``) and the
server sends the firmware (bitcraze/crazyflie-firmware):

- parameters ``<name>.params.<group>.<param>`` on node ``crazyflie_server``: the firmware's
  ``stabilizer.controller`` (uint8 -> a ROS integer) and the ``ctrlLee`` group (floats ->
  ROS doubles), with the firmware's defaults (``controller_lee.c``'s ``g_self``, CF_MASS of
  ``platform_defaults_cf21bl.h``). A value of the other ROS type is refused as rclcpp
  refuses it, an undeclared name as "not declared", a non-finite one as the firmware could
  not store it;
- ``arm``: a Brushless does not run its motors before the arming request
  (cflib ``send_arming_request``; the server's ``arm`` service); ``emergency`` stops the
  motors, latched (``cf_.emergencyStop()``);
- ``cmd_full_state``: a low-level setpoint, flown only while armed, not in emergency and
  with ``stabilizer.controller`` = 5 (Lee: the only controller this stand-in runs; any other
  refuses the setpoint and says which controller is selected). It takes the setpoint
  priority back from the high-level commander, as in the firmware's commander;
- ``notify_setpoints_stop``: the low-level stream ends, the high-level commander may take over
  (after ``remain_valid_millisecs`` the last low-level setpoint expires);
- ``land`` (and ``takeoff``): the high-level commander flies straight up/down from where the
  vehicle is to ``height`` over ``duration`` (a rest-to-rest C^4 curve, as the ground's
  landing, :func:`~quadsafe_ros.crazyflie.setpoint_packing.landing_setpoint`; the firmware
  plans a degree-7 polynomial), then, landed, stops the motors;
- ``status``: crazyflie_interfaces/Status's ``supervisor_info`` bits (CAN_BE_ARMED, IS_ARMED,
  CAN_FLY, IS_FLYING, ...), from this state.

Integral gains (``Kpos_I*``, ``KI_*``, firmware default KI = 0.03) are not simulated
(:func:`~quadsafe_ros.crazyflie.firmware_gains.lee_firmware_control` has none):
:meth:`StandInServer.lee_gains` says so in its note when they are not zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.crazyflie.firmware_gains import LEE_CONTROLLER, LeeFirmwareGains
from quadsafe_ros.crazyflie.server_parameters import CONTROLLER_PARAMETER, split_server_parameter
from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint, idle_setpoint, landing_setpoint
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.values import finite_number

__all__ = ["FIRMWARE_PARAMETERS", "StandInServer", "SupervisorInfo"]

_AXES = ("x", "y", "z")


def _firmware_parameters() -> dict[str, int | float]:
    out: dict[str, int | float] = {CONTROLLER_PARAMETER: 0, "stabilizer.estimator": 2}  # 0: auto-select (PID)
    lee: dict[str, float | tuple[float, float, float]] = {
        "mass": 0.0393,
        "J": (16.571710e-6, 16.655602e-6, 29.261652e-6),
        "Kpos_P": (7.0, 7.0, 7.0),
        "Kpos_D": (4.0, 4.0, 4.0),
        "Kpos_I": (0.0, 0.0, 0.0),
        "KR": (0.007, 0.007, 0.008),
        "Kw": (0.00115, 0.00115, 0.002),
        "KI": (0.03, 0.03, 0.03),
    }
    for name, value in lee.items():
        if isinstance(value, tuple):
            sep = "" if name.startswith("Kpos") else "_"
            for axis, v in zip(_AXES, value, strict=True):
                out[f"ctrlLee.{name}{sep}{axis}"] = float(v)
        else:
            out[f"ctrlLee.{name}"] = float(value)
    out.update({"ctrlLee.Kpos_P_limit": 100.0, "ctrlLee.Kpos_D_limit": 100.0, "ctrlLee.Kpos_I_limit": 2.0})
    return out


FIRMWARE_PARAMETERS: dict[str, int | float] = _firmware_parameters()
"""The firmware parameters the stand-in declares, with the firmware's defaults (int: a ROS integer)."""


class SupervisorInfo(IntFlag):
    """crazyflie_interfaces/Status SUPERVISOR_INFO_* bits."""

    CAN_BE_ARMED = 1
    IS_ARMED = 2
    AUTO_ARM = 4
    CAN_FLY = 8
    IS_FLYING = 16
    IS_TUMBLED = 32
    IS_LOCKED = 64


@dataclass
class _HighLevel:
    start: np.ndarray
    yaw: float
    height: float
    duration: float
    t0: float
    landing: bool


class StandInServer:
    """The server's and the firmware's state for one vehicle ``name`` (module docstring); times in seconds."""

    def __init__(self, name: str, vehicle: VehicleParams, *, requires_arming: bool = True) -> None:
        self.name = name
        self.vehicle = vehicle
        self.requires_arming = bool(requires_arming)
        self.values: dict[str, int | float] = dict(FIRMWARE_PARAMETERS)
        self.armed = not self.requires_arming
        self.emergency = False
        self.flying = False
        self._high_level: _HighLevel | None = None
        self._notified_at: float | None = None
        self._remain_valid = 0.0
        self.events: list[str] = []
        """What the clients asked, in order (``arm(True)``, ``land(0.04, 2.0)``, ...): for logs and tests."""

    # ------------------------------------------------------------------ parameters

    def parameter_names(self) -> list[str]:
        return [f"{self.name}.params.{k}" for k in self.values]

    def set_parameter(self, name: str, value: object) -> str | None:
        """Set ``<name>.params.<group>.<param>``: None when accepted, else the reason (rclcpp's wording)."""
        try:
            vehicle, key = split_server_parameter(name)
        except ParameterError as exc:
            return f"parameter '{name}' cannot be set because it was not declared ({exc.problem})"
        if vehicle != self.name or key not in self.values:
            return f"parameter '{name}' cannot be set because it was not declared"
        declared = self.values[key]
        if isinstance(declared, int):
            if isinstance(value, bool) or not isinstance(value, int):
                return f"Wrong parameter type, parameter {{{name}}} is of type {{integer}}, setting it to {{{_kind(value)}}} is not allowed."
            if not 0 <= value <= 255:
                return f"{name}: {value} does not fit the firmware's uint8"
            self.values[key] = int(value)
        else:
            if isinstance(value, bool) or not isinstance(value, float):
                return f"Wrong parameter type, parameter {{{name}}} is of type {{double}}, setting it to {{{_kind(value)}}} is not allowed."
            if not math.isfinite(value):
                return f"{name}: {value} is not a finite number"
            self.values[key] = float(value)
        self.events.append(f"param {key} = {value}")
        return None

    @property
    def controller(self) -> int:
        return int(self.values[CONTROLLER_PARAMETER])

    def lee_gains(self) -> tuple[LeeFirmwareGains | None, str]:
        """The ctrlLee values in force and a note; (None, why) unless stabilizer.controller selects Lee."""
        if self.controller != LEE_CONTROLLER:
            return None, (
                f"{CONTROLLER_PARAMETER} is {self.controller}, not {LEE_CONTROLLER} (Lee): the stand-in flies "
                "the Lee controller only (set <name>.params.stabilizer.controller)"
            )
        gains = self.ctrl_lee()
        note = ""
        if any(gains.Kpos_I) or any(gains.KI):
            note = f"integral gains Kpos_I = {gains.Kpos_I}, KI = {gains.KI} are not simulated by the stand-in"
        return gains, note

    def ctrl_lee(self) -> LeeFirmwareGains:
        """The ``ctrlLee`` group's values as they stand (whichever controller is selected)."""
        v = self.values

        def vec(name: str, sep: str) -> tuple[float, float, float]:
            return (
                float(v[f"ctrlLee.{name}{sep}x"]),
                float(v[f"ctrlLee.{name}{sep}y"]),
                float(v[f"ctrlLee.{name}{sep}z"]),
            )

        return LeeFirmwareGains(
            Kpos_P=vec("Kpos_P", ""),
            Kpos_D=vec("Kpos_D", ""),
            Kpos_I=vec("Kpos_I", ""),
            KR=vec("KR", "_"),
            Komega=vec("Kw", "_"),
            KI=vec("KI", "_"),
            mass=float(v["ctrlLee.mass"]),
            J=vec("J", "_"),
            Kpos_P_limit=float(v["ctrlLee.Kpos_P_limit"]),
            Kpos_D_limit=float(v["ctrlLee.Kpos_D_limit"]),
            Kpos_I_limit=float(v["ctrlLee.Kpos_I_limit"]),
        )

    # ------------------------------------------------------------------ services

    def arm(self, arm: bool) -> None:
        self.events.append(f"arm({bool(arm)})")
        if not self.emergency:
            self.armed = bool(arm) or not self.requires_arming

    def on_emergency(self) -> None:
        self.events.append("emergency()")
        self.emergency = True
        self.armed = False
        self._high_level = None

    def notify_setpoints_stop(self, t: float, remain_valid_ms: int) -> None:
        self.events.append(f"notify_setpoints_stop({int(remain_valid_ms)})")
        self._notified_at = finite_number("t", t)
        self._remain_valid = max(int(remain_valid_ms), 0) * 1e-3

    def land(self, t: float, height: float, duration: float, p: ArrayLike, yaw: float) -> str | None:
        """The high-level landing from ``p``: None when started, else why not."""
        return self._plan(t, height, duration, p, yaw, landing=True)

    def takeoff(self, t: float, height: float, duration: float, p: ArrayLike, yaw: float) -> str | None:
        return self._plan(t, height, duration, p, yaw, landing=False)

    def _plan(self, t: float, height: float, duration: float, p: ArrayLike, yaw: float, *, landing: bool) -> str | None:
        what = "land" if landing else "takeoff"
        self.events.append(f"{what}({height:g}, {duration:g})")
        if self.emergency:
            return f"{what} ignored: emergency stop is latched"
        if not self.armed:
            return f"{what} ignored: not armed"
        try:
            h = finite_number(f"{what}.height", height)
            d = finite_number(f"{what}.duration", duration, nonneg=True)
            start = np.asarray(p, dtype=float).reshape(3)
            if not np.all(np.isfinite(start)):
                return f"{what} ignored: no position estimate"
        except ParameterError as exc:
            return f"{what} ignored: {exc}"
        self._high_level = _HighLevel(start.copy(), float(yaw), h, d, finite_number("t", t), landing)
        return None

    # ------------------------------------------------------------------ setpoints

    def low_level_refusal(self) -> str | None:
        """Why a cmd_full_state would not be flown now; None: it is (and takes priority back)."""
        if self.emergency:
            return "emergency stop is latched"
        if not self.armed:
            return "not armed (a Crazyflie 2.1 Brushless needs the arm service first)"
        gains, why = self.lee_gains()
        if gains is None:
            return why
        return None

    def on_low_level(self, t: float) -> None:
        """A low-level setpoint was accepted: the high-level commander yields (firmware commander priority)."""
        self._high_level = None
        self._notified_at = None
        self.flying = True

    @property
    def notified(self) -> bool:
        """notify_setpoints_stop was called and no low-level setpoint came since."""
        return self._notified_at is not None

    def high_level_active(self, t: float) -> bool:
        """Whether the high-level commander flies now (after notify_setpoints_stop and its validity, a plan)."""
        if self._high_level is None or self.emergency:
            return False
        return self._notified_at is None or t >= self._notified_at + self._remain_valid - 1e-9

    def high_level_setpoint(self, t: float) -> FullStateSetpoint | None:
        """The high-level commander's setpoint at ``t``; None when it does not fly (see high_level_active).

        Once a landing is over, the idle setpoint on the floor (motors stop: thrust 0 at rest there).
        """
        if not self.high_level_active(t):
            return None
        hl = self._high_level
        assert hl is not None
        dt = max(t - hl.t0, 0.0)
        if hl.landing or hl.height <= hl.start[2]:
            sp = landing_setpoint(hl.start, hl.yaw, hl.height, hl.duration, dt, self.vehicle)
            if hl.landing and dt >= hl.duration and np.allclose(sp.velocity, 0.0, atol=1e-9):
                self.flying = False
                floor = (float(hl.start[0]), float(hl.start[1]), hl.height)
                return idle_setpoint(floor, hl.yaw, self.vehicle.gravity)
            return sp
        # takeoff: the landing curve flown backwards in time (rest to rest, up)
        top = np.array([hl.start[0], hl.start[1], hl.height])
        T = max(hl.duration, 1e-3)
        sp = landing_setpoint(top, hl.yaw, float(hl.start[2]), T, max(T - dt, 0.0), self.vehicle)
        self.flying = True
        return FullStateSetpoint(
            sp.position,
            tuple(-x for x in sp.velocity),  # type: ignore[arg-type]
            sp.acceleration,
            sp.quaternion,
            tuple(-x for x in sp.body_rate),  # type: ignore[arg-type]
        )

    def supervisor_info(self) -> int:
        bits = SupervisorInfo(0)
        if not self.emergency:
            bits |= SupervisorInfo.CAN_BE_ARMED
            if self.armed:
                bits |= SupervisorInfo.IS_ARMED | SupervisorInfo.CAN_FLY
            if self.flying and self.armed:
                bits |= SupervisorInfo.IS_FLYING
        else:
            bits |= SupervisorInfo.IS_LOCKED
        return int(bits)


def _kind(value: object) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    return type(value).__name__
