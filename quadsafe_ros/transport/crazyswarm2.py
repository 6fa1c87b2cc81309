"""Crazyswarm2 client mode: the server's names and QoS, the lab layouts, and the link to ``crazyflie_server``.

Names and QoS, read from IMRCLab/crazyswarm2 ``crazyflie/src/crazyflie_server.cpp`` (and
../shared/ros2-golden/crazyswarm2/README.md): the server is one node ``/crazyflie_server``
(root namespace); per vehicle ``<name>`` it

- subscribes ``/<name>/cmd_full_state`` (crazyflie_interfaces/FullState), ``cmd_position``,
  ``cmd_hover``, ``cmd_velocity_world``, ``cmd_vel_legacy`` with SystemDefaultsQoS (reliable,
  volatile, keep-last 10) and ``/poses`` (NamedPoseArray) with sensor-data QoS;
- publishes ``/<name>/pose`` (PoseStamped, the onboard estimate, 10 Hz by default),
  ``/<name>/odom``, ``/<name>/status`` (crazyflie_interfaces/Status, 1 Hz by default), all
  depth 10, ``/<name>/robot_description`` (transient local), ``/<name>/scan``,
  ``/<name>/connection_statistics`` and the log blocks a lab configures (``/<name>/<topic>``),
  and ``/tf`` ``world -> <name>``;
- offers ``/<name>/{takeoff,land,go_to,notify_setpoints_stop,arm,emergency,start_trajectory,
  upload_trajectory}`` (and ``/all/...``);
- mirrors each firmware parameter as ``<name>.params.<group>.<param>`` on ``/crazyflie_server``.

Lab layouts (:data:`LAB_LAYOUTS`, the launch argument ``lab_layout``): where the controller's
poses come from when the server runs.

- ``motion_capture_tracking``: motion_capture_tracking's ``/poses`` (the body named like the
  vehicle), what the server itself forwards to the vehicle;
- ``server_pose``: the server's ``/<name>/pose`` (the onboard estimate; raise its
  ``default_topics.pose.frequency`` to the control rate).

:func:`colliding_topics` checks a set of our topics against the server's outputs: in client
mode quadsafe publishes nothing on a name the server (or motion_capture_tracking) writes.

:class:`ServerLink` (the controller's side, every call asynchronous, on the services API of
the transport: ``node.create_client``, ``node.service_types``,
:func:`~quadsafe_ros.transport.remote_parameters.set_remote_parameters`): at go it writes
the Lee controller's parameters (:func:`~quadsafe_ros.crazyflie.server_parameters.lee_server_parameters`
of the certified gains) and calls ``arm``; until both succeeded it allows no setpoint
(:attr:`ServerLink.streaming`), and a refused parameter, a missing service or a timeout
fails it with a reason naming what failed. A failsafe calls ``notify_setpoints_stop`` then
``land``; once the server acknowledged the stop, the stream ends (a new setpoint would take
the vehicle back from the high-level commander); an emergency calls ``emergency``.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from typing import Any

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_gains
from quadsafe_ros.crazyflie.server_parameters import NOTIFY_REMAIN_VALID_MS, lee_server_parameters, server_landing
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport import qos
from quadsafe_ros.transport.interface import Node
from quadsafe_ros.transport.messages.common import FULL_STATE, ODOM, POSE, TF
from quadsafe_ros.transport.messages.crazyswarm2 import (
    ARM_SRV,
    EMPTY_SRV,
    LAND_SRV,
    NAMED_POSE_ARRAY,
    NOTIFY_SETPOINTS_STOP_SRV,
    STATUS,
    TAKEOFF_SRV,
    fill_arm_request,
    fill_land_request,
    fill_notify_request,
)
from quadsafe_ros.transport.remote_parameters import set_remote_parameters

__all__ = [
    "CLIENT_MODE_SERVICE_PREFIX",
    "LAB_LAYOUTS",
    "POSES_TOPIC",
    "SERVER_NODE",
    "SERVER_SERVICE_NAMES",
    "LinkState",
    "ServerLink",
    "colliding_topics",
    "layout_pose_source",
    "server_inputs",
    "server_outputs",
    "server_services",
]

SERVER_NODE = "crazyflie_server"
POSES_TOPIC = "/poses"
LAB_LAYOUTS = ("motion_capture_tracking", "server_pose")
SERVER_OUTPUT_TOPICS = ("pose", "odom", "status", "robot_description", "scan", "connection_statistics")
SERVER_COMMAND_TOPICS = ("cmd_full_state", "cmd_position", "cmd_hover", "cmd_velocity_world", "cmd_vel_legacy")
SERVICE_TYPES = {
    "arm": ARM_SRV,
    "land": LAND_SRV,
    "takeoff": TAKEOFF_SRV,
    "notify_setpoints_stop": NOTIFY_SETPOINTS_STOP_SRV,
    "emergency": EMPTY_SRV,
}
"""The services the client mode and the stand-in use, by name, with their types."""
CLIENT_MODE_SERVICE_PREFIX = "quadsafe_"
"""In client mode the controller's operator services are ``quadsafe_go``, ``quadsafe_abort``,
``quadsafe_emergency``: the server offers ``/<name>/emergency`` (std_srvs/Empty) on the same name."""
SERVER_SERVICE_NAMES = (
    "takeoff",
    "land",
    "go_to",
    "notify_setpoints_stop",
    "arm",
    "emergency",
    "start_trajectory",
    "upload_trajectory",
)
"""Every per-vehicle service of crazyflie_server (``/<name>/...``; crazyflie_server.cpp)."""
SET_PARAMETERS_SRV = "rcl_interfaces/srv/SetParameters"
SERVICE_POLL_S = 0.05
"""s: how often a call waits for its service to appear (discovery), up to the link's timeout."""


def _ns(name: str) -> str:
    if not name or "/" in name:
        raise ParameterError("server.vehicle_name", f"must be one name token (cf1), got {name!r}")
    return f"/{name}"


def server_outputs(name: str) -> dict[str, tuple[str | None, qos.QosProfile]]:
    """Topics the server (and motion_capture_tracking) write for vehicle ``name``: topic -> (type, QoS).

    Type None: a topic whose type depends on the lab's configuration (robot_description is
    std_msgs/String, scan sensor_msgs/LaserScan, ...)."""
    ns = _ns(name)
    return {
        f"{ns}/pose": (POSE, qos.DEFAULT),
        f"{ns}/odom": (ODOM, qos.DEFAULT),
        f"{ns}/status": (STATUS, qos.DEFAULT),
        f"{ns}/robot_description": ("std_msgs/msg/String", qos.LATCHED),
        f"{ns}/scan": ("sensor_msgs/msg/LaserScan", qos.DEFAULT),
        f"{ns}/connection_statistics": ("crazyflie_interfaces/msg/ConnectionStatisticsArray", qos.DEFAULT),
        POSES_TOPIC: (NAMED_POSE_ARRAY, qos.SENSOR_DATA),
        "/tf": (TF, qos.TF),
    }


def server_inputs(name: str) -> dict[str, tuple[str, qos.QosProfile]]:
    """Topics the server reads for vehicle ``name`` (what a client may write): topic -> (type, QoS)."""
    ns = _ns(name)
    return {f"{ns}/cmd_full_state": (FULL_STATE, qos.DEFAULT), POSES_TOPIC: (NAMED_POSE_ARRAY, qos.SENSOR_DATA)}


def server_services(name: str) -> dict[str, str]:
    """The server's services for vehicle ``name`` that quadsafe uses: service name -> type."""
    ns = _ns(name)
    return {f"{ns}/{srv}": kind for srv, kind in SERVICE_TYPES.items()}


def colliding_topics(ours: set[str], name: str) -> list[str]:
    """Our published topics that the server or motion_capture_tracking also write (sorted; [] is the goal)."""
    theirs = set(server_outputs(name))
    return sorted(t for t in ours if t in theirs)


def layout_pose_source(layout: str) -> str:
    """The controller's ``pose_source`` for a lab layout (module docstring)."""
    if layout == "motion_capture_tracking":
        return "named_pose_array"
    if layout == "server_pose":
        return "pose"
    raise ParameterError("lab_layout", f"must be one of {list(LAB_LAYOUTS)}, got {layout!r}")


class LinkState(enum.Enum):
    IDLE = "idle"
    CONFIGURING = "setting the Lee controller's parameters"
    ARMING = "arming"
    READY = "ready: Lee selected, gains set, armed"
    FAILED = "failed"


Log = Callable[[str, str], None]


class ServerLink:
    """The controller's link to ``crazyflie_server`` for one vehicle (module docstring)."""

    def __init__(
        self,
        node: Node,
        vehicle: str,
        *,
        server_node: str = SERVER_NODE,
        timeout_s: float = 2.0,
        arm: bool = True,
    ) -> None:
        if not timeout_s > 0.0:
            raise ParameterError("server_timeout_s", f"must be > 0, got {timeout_s}")
        self.node = node
        self.vehicle = vehicle
        self.server_node = "/" + server_node.strip("/")
        self.timeout_s = float(timeout_s)
        self.arm_first = bool(arm)
        self.state = LinkState.IDLE
        self.reason = ""
        self._notified = False  # notify_setpoints_stop acknowledged: the stream must end
        self._failsafe_started = False
        self._emergency_sent = False
        self.calls: list[str] = []
        """Requests sent, in order (for the log and the tests)."""
        self.clients = {
            srv: node.create_client(kind, f"{_ns(vehicle)}/{srv}")
            for srv, kind in SERVICE_TYPES.items()
            if srv != "takeoff"
        }
        self._parameters_client = node.create_client(SET_PARAMETERS_SRV, f"{self.server_node}/set_parameters")

    # ------------------------------------------------------------------ state

    @property
    def ready(self) -> bool:
        return self.state == LinkState.READY

    @property
    def failed(self) -> bool:
        return self.state == LinkState.FAILED

    @property
    def streaming(self) -> bool:
        """Whether a cmd_full_state may go out now: configured and armed, and no acknowledged stop."""
        return self.state == LinkState.READY and not self._notified

    def _log(self, level: str, text: str) -> None:
        getattr(self.node.logger, level)(f"crazyflie_server link ({self.vehicle}): {text}")

    def _fail(self, reason: str) -> None:
        self.state = LinkState.FAILED
        self.reason = reason
        self._log("error", reason)

    # ------------------------------------------------------------------ go: parameters, then arm

    def start(self, bounds: UniformBounds) -> None:
        """At go: Lee's gains from the certified ``bounds`` and stabilizer.controller, then arm (once)."""
        if self.state != LinkState.IDLE:
            return
        try:
            fw = lee_firmware_gains(bounds.gains, bounds.vehicle, L_p=bounds.L_p, L_v=bounds.L_v)
            values = lee_server_parameters(self.vehicle, fw)
        except QuadsafeError as exc:
            self._fail(f"no Lee parameters for the certified gains: {exc}")
            return
        self.state = LinkState.CONFIGURING
        self.calls.append(f"set_parameters({len(values)})")
        self._log(
            "info", f"setting {len(values)} parameters on {self.server_node} (ctrlLee.*, stabilizer.controller = 5)"
        )

        def send() -> None:
            set_remote_parameters(self.node, self.server_node, values, self._on_parameters, self.timeout_s)

        self._when_ready(
            self._parameters_client,
            f"{self.server_node}/set_parameters",
            send,
            lambda why: self._on_parameters({}, why),
        )

    def _on_parameters(self, failures: dict[str, str], reason: str) -> None:
        if self.state != LinkState.CONFIGURING:
            return
        if failures or reason:
            by_reason: dict[str, list[str]] = {}
            for name, why in sorted(failures.items()):
                by_reason.setdefault(why, []).append(name)
            what = "; ".join(
                f"{names[0]}{f' and {len(names) - 1} more' if len(names) > 1 else ''}: {why}"
                for why, names in by_reason.items()
            )
            self._fail(
                f"{self.server_node} did not take the Lee parameters ({what}); nothing is streamed"
                if failures
                else f"setting the Lee parameters on {self.server_node} failed: {reason}; nothing is streamed"
            )
            return
        if not self.arm_first:
            self.state = LinkState.READY
            self._log("info", "Lee selected and its gains set (arm skipped: server_arm is false)")
            return
        self.state = LinkState.ARMING
        self._call("arm", lambda req: fill_arm_request(req, True), self._on_armed)

    def _on_armed(self, response: Any, reason: str) -> None:
        if self.state != LinkState.ARMING:
            return
        if response is None:
            self._fail(f"arm failed: {reason}; nothing is streamed")
            return
        self.state = LinkState.READY
        self._log("info", "Lee selected, gains set, armed: streaming cmd_full_state")

    # ------------------------------------------------------------------ failsafes

    def failsafe(self, start_z: float, floor_z: float, min_descent_s: float) -> None:
        """notify_setpoints_stop, then land from ``start_z`` to the floor (once; nothing if never armed)."""
        if self._failsafe_started or self.state not in (LinkState.READY, LinkState.ARMING):
            return
        self._failsafe_started = True
        try:
            land = server_landing(start_z, floor_z, min_descent_s)
        except QuadsafeError as exc:
            self._log("error", f"failsafe: no land request ({exc}); the setpoint landing goes on")
            return

        def after_notify(response: Any, reason: str) -> None:
            if response is None:
                self._log("error", f"notify_setpoints_stop failed ({reason}): the setpoint landing goes on")
                return
            self._notified = True
            self._call(
                "land",
                lambda req: fill_land_request(req, land.height, land.duration, land.group_mask),
                lambda r, why: self._log(
                    "info" if r is not None else "error",
                    f"land to {land.height:g} m over {land.duration:.2f} s "
                    + ("accepted" if r is not None else f"failed ({why}); the firmware's watchdog stops the motors"),
                ),
            )

        self._call("notify_setpoints_stop", lambda req: fill_notify_request(req, NOTIFY_REMAIN_VALID_MS), after_notify)

    def emergency(self) -> None:
        """The server's ``emergency`` (motors off at once), once."""
        if self._emergency_sent:
            return
        self._emergency_sent = True
        self._notified = True
        self._call(
            "emergency",
            lambda req: req,
            lambda r, why: self._log(
                "warning" if r is not None else "error",
                "emergency stop sent" if r is not None else f"emergency failed: {why}",
            ),
        )

    # ------------------------------------------------------------------ calls

    def _call(self, srv: str, fill: Callable[[Any], Any], on_done: Callable[[Any, str], None]) -> None:
        client = self.clients[srv]
        self.calls.append(srv)
        self._when_ready(
            client,
            f"{_ns(self.vehicle)}/{srv}",
            lambda: self._send(srv, client, fill, on_done),
            lambda why: on_done(None, why),
        )

    def _when_ready(self, client: Any, name: str, then: Callable[[], None], fail: Callable[[str], None]) -> None:
        """``then()`` once ``client``'s service is matched (discovery may still run), else ``fail(why)``
        after timeout_s of the steady clock."""
        if client.service_is_ready():
            then()
            return
        waited = [0.0]

        def poll() -> None:
            waited[0] += SERVICE_POLL_S
            if client.service_is_ready():
                timer.cancel()
                then()
            elif waited[0] >= self.timeout_s:
                timer.cancel()
                fail(
                    f"service {name} is not available within {self.timeout_s:g} s "
                    f"(is crazyflie_server running for {self.vehicle}?)"
                )

        timer = self.node.create_steady_timer(SERVICE_POLL_S, poll)

    def _send(self, srv: str, client: Any, fill: Callable[[Any], Any], on_done: Callable[[Any, str], None]) -> None:
        name = f"{_ns(self.vehicle)}/{srv}"
        request_cls, _ = self.node.service_types(SERVICE_TYPES[srv])
        try:
            request = fill(request_cls())
        except QuadsafeError as exc:
            on_done(None, f"{name}: bad request: {exc}")
            return
        client.call_async(request, on_done, self.timeout_s)
