"""The stand-in ``crazyflie_server`` on the graph: its services, its parameter service and its topics.

Wires a :class:`~quadsafe_ros.crazyflie.standin_server.StandInServer` (the logic) to a node
(sim_node ``server: crazyswarm2``) under the real server's names
(:mod:`quadsafe_ros.transport.crazyswarm2`):

- services ``/<name>/{arm,land,takeoff,notify_setpoints_stop,emergency}`` (crazyflie_interfaces,
  std_srvs/Empty) through ``node.create_service``;
- ``/crazyflie_server/set_parameters`` (rcl_interfaces/srv/SetParameters): what
  ``ros2 param set /crazyflie_server cf1.params.ctrlLee.KR_x 0.005`` and the client's
  :func:`~quadsafe_ros.transport.remote_parameters.set_remote_parameters` call; each
  parameter's result is the stand-in's (refused: undeclared, wrong ROS type, non-finite);
- ``/<name>/status`` (crazyflie_interfaces/Status, depth 10) every ``status_period_s`` of wall
  time (the server's default 1 Hz), and ``/poses`` (NamedPoseArray, sensor-data QoS), the
  measured pose as motion_capture_tracking sends it (:meth:`StandInWiring.publish_poses`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from quadsafe_ros.crazyflie.firmware_gains import LeeFirmwareGains
from quadsafe_ros.crazyflie.onboard_firmware import OnboardFirmware
from quadsafe_ros.crazyflie.standin_server import StandInServer
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation
from quadsafe_ros.transport import qos
from quadsafe_ros.transport.crazyswarm2 import POSES_TOPIC, SERVER_NODE, SERVICE_TYPES, SET_PARAMETERS_SRV
from quadsafe_ros.transport.interface import Node
from quadsafe_ros.transport.messages.common import ensure_message_type
from quadsafe_ros.transport.messages.crazyswarm2 import (
    NAMED_POSE_ARRAY,
    STATUS,
    duration_seconds,
    named_pose_array_msg,
    status_msg,
)

__all__ = ["SET_PARAMETERS_SRV", "StandInWiring", "parameter_value", "position_and_yaw"]

# rcl_interfaces/msg/ParameterType
_BOOL, _INTEGER, _DOUBLE, _STRING = 1, 2, 3, 4


def parameter_value(value: Any) -> object:
    """rcl_interfaces/ParameterValue -> a Python value (bool, int, float, str; arrays as lists; None unset)."""
    kind = int(value.type)
    if kind == _BOOL:
        return bool(value.bool_value)
    if kind == _INTEGER:
        return int(value.integer_value)
    if kind == _DOUBLE:
        return float(value.double_value)
    if kind == _STRING:
        return str(value.string_value)
    for field, code in (
        ("byte_array_value", 5),
        ("bool_array_value", 6),
        ("integer_array_value", 7),
        ("double_array_value", 8),
        ("string_array_value", 9),
    ):
        if kind == code:
            return list(getattr(value, field))
    return None


def position_and_yaw(firmware: OnboardFirmware | None, truth: Any) -> tuple[Any, float]:
    """Where the high-level commander plans from: the firmware's last estimate, else ``truth`` (a QuadState)."""
    state = firmware.last_estimate if firmware is not None and firmware.last_estimate is not None else truth
    return np.asarray(state.p[0], dtype=float), float(euler_zyx_from_rotation(state.R[0])[2])


class StandInWiring:
    """The stand-in server's services and topics on ``node`` (module docstring).

    ``now()`` is the vehicle's time (the sim's), ``where()`` the position and yaw the
    high-level commander plans from (the onboard estimate), ``stamp(t)`` the ROS stamp of time t.
    """

    def __init__(
        self,
        node: Node,
        server: StandInServer,
        *,
        now: Callable[[], float],
        where: Callable[[], tuple[Any, float]],
        stamp: Callable[[float], float],
        status_period_s: float = 1.0,
    ) -> None:
        self.node, self.server = node, server
        self.now, self.where, self.stamp = now, where, stamp
        self._refusal_logged = ""
        self._flown = False  # the first setpoint flown is logged with the gains in force
        name = server.name
        ensure_message_type(node, STATUS)
        ensure_message_type(node, NAMED_POSE_ARRAY)
        self.pub_status = node.create_publisher(STATUS, f"/{name}/status", qos.DEFAULT)
        self.pub_poses = node.create_publisher(NAMED_POSE_ARRAY, POSES_TOPIC, qos.SENSOR_DATA)
        handlers: dict[str, Callable[[Any, Any], None]] = {
            "arm": lambda req, _res: server.arm(bool(req.arm)),
            "land": self._land,
            "takeoff": self._takeoff,
            "notify_setpoints_stop": lambda req, _res: server.notify_setpoints_stop(
                self.now(), int(req.remain_valid_millisecs)
            ),
            "emergency": lambda _req, _res: server.on_emergency(),
        }
        self.offered: dict[str, bool] = {}
        for srv, handle in handlers.items():
            self.offered[f"/{name}/{srv}"] = self._offer(SERVICE_TYPES[srv], f"/{name}/{srv}", handle)
        self.offered[f"/{SERVER_NODE}/set_parameters"] = node.create_service(
            SET_PARAMETERS_SRV, f"/{SERVER_NODE}/set_parameters", self._set_parameters
        )
        missing = [n for n, ok in self.offered.items() if not ok]
        if missing:
            node.logger.error(f"stand-in crazyflie_server: could not offer {missing}")
        node.create_timer(status_period_s, self.publish_status)
        node.logger.info(
            f"stand-in crazyflie_server for {name}: services {sorted(self.offered)}, "
            f"topics /{name}/status, {POSES_TOPIC}; parameters {name}.params.<group>.<param> "
            f"(stabilizer.controller = {server.controller}: set it to 5, Lee, to fly)"
        )

    # ------------------------------------------------------------------ the vehicle's side

    def on_setpoint(
        self, firmware: OnboardFirmware | None, make: Callable[[LeeFirmwareGains], OnboardFirmware]
    ) -> tuple[OnboardFirmware | None, str | None]:
        """A cmd_full_state arrived: (the firmware to fly it, with the gains in force; None) or (firmware, why not)."""
        why = self.server.low_level_refusal()
        if why is not None:
            if why != self._refusal_logged:  # once per reason: setpoints come at 100 Hz
                self._refusal_logged = why
                self.node.logger.error(f"stand-in crazyflie_server: setpoint not flown: {why}")
            return firmware, why
        self._refusal_logged = ""
        gains, note = self.server.lee_gains()
        assert gains is not None
        if firmware is None:
            firmware = make(gains)
        if firmware.gains != gains or not self._flown:
            firmware.gains = gains
            self._flown = True
            k = gains
            self.node.logger.info(
                f"stand-in firmware: Lee with the ctrlLee set by the client: Kpos_P {k.Kpos_P[0]:.4g}, "
                f"Kpos_D {k.Kpos_D[0]:.4g}, KR {k.KR[0]:.4g}, Kw {k.Komega[0]:.4g}, mass {k.mass:.4g}"
                + (f"; {note}" if note else "")
            )
        self.server.on_low_level(self.now())
        return firmware, None

    def tick(self, t: float, firmware: OnboardFirmware | None) -> bool:
        """A firmware tick: the high-level commander's setpoint to the firmware; True when it flew one."""
        if firmware is None:
            return False
        sp = self.server.high_level_setpoint(t)
        if sp is None:
            return False
        firmware.receive_setpoint(sp)
        return True

    def commands_itself(self, t: float) -> bool:
        """Whether no client command is due now (the stream was stopped, the high-level commander flies, emergency)."""
        return self.server.emergency or self.server.notified or self.server.high_level_active(t)

    def _offer(self, kind: str, name: str, handle: Callable[[Any, Any], None]) -> bool:
        _, response_cls = self.node.service_types(kind)

        def callback(request: Any) -> Any:
            response = response_cls()
            handle(request, response)
            self.node.logger.info(
                f"stand-in crazyflie_server: {self.server.events[-1] if self.server.events else name}"
            )
            return response

        return bool(self.node.create_service(kind, name, callback))

    def _land(self, req: Any, _res: Any) -> None:
        p, yaw = self.where()
        why = self.server.land(self.now(), float(req.height), duration_seconds(req.duration), p, yaw)
        if why:
            self.node.logger.warning(f"stand-in crazyflie_server: {why}")

    def _takeoff(self, req: Any, _res: Any) -> None:
        p, yaw = self.where()
        why = self.server.takeoff(self.now(), float(req.height), duration_seconds(req.duration), p, yaw)
        if why:
            self.node.logger.warning(f"stand-in crazyflie_server: {why}")

    def _set_parameters(self, request: Any) -> Any:
        _, response_cls = self.node.service_types(SET_PARAMETERS_SRV)
        result_cls = self.node.message("rcl_interfaces/msg/SetParametersResult")
        response = response_cls()
        results = []
        for parameter in request.parameters:
            why = self.server.set_parameter(str(parameter.name), parameter_value(parameter.value))
            result = result_cls()
            result.successful = why is None
            result.reason = why or ""
            if why:
                self.node.logger.warning(f"stand-in crazyflie_server: refused {parameter.name}: {why}")
            else:  # as the server logs "Update parameter ..."
                self.node.logger.info(f"stand-in crazyflie_server: {self.server.events[-1]}")
            results.append(result)
        response.results = results
        return response

    def publish_status(self) -> None:
        self.pub_status.publish(status_msg(self.node, self.node.now(), self.server.name, self.server.supervisor_info()))

    def publish_poses(self, t: float, p: Any, R: Any, frame_id: str) -> None:
        """/poses with this vehicle's measured pose (stamped t), as motion_capture_tracking publishes it."""
        self.pub_poses.publish(named_pose_array_msg(self.node, t, frame_id, [(self.server.name, p, R)]))
