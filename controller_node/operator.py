"""The controller's operator control and liveness wiring (issue 12): topics, services, heartbeats, steady timers.

Everything judged here is judged by the core: the supervisor (go / abort / emergency,
:meth:`Supervisor.on_monitor_alive`, :meth:`Supervisor.on_pose_silence`) and
:mod:`quadsafe_ros.control.liveness` (:class:`SilenceWatch`, :func:`wall_timeout`). This
module only connects them to the graph:

- the operator's commands: ``operator`` and ``/all/operator`` (quadsafe_msgs/OperatorCommand)
  and the ``go`` / ``abort`` / ``emergency`` services (std_srvs/Trigger, both backends). Each
  answer is also published as a ``controller_status`` whose detail names the command and
  its nonce (``operator go (nonce 17): accepted: ...``): the CLI's acknowledgement;
- this node's heartbeat (role ``controller``) and the watch of the monitor's;
- a steady (wall-clock) timer at the watchdog rate: the wall-clock pose watchdog and the
  monitor watch, and a latched command (failsafe, off) kept flowing when ROS time stands
  still (``/clock`` stopped with the simulator).
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from quadsafe_ros.control.abort import AbortPlan
from quadsafe_ros.control.liveness import Role, SilenceWatch, wall_timeout
from quadsafe_ros.control.supervisor import AIRBORNE, FlightMode, OperatorReply, Supervisor
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport import Node
from quadsafe_ros.transport.crazyswarm2 import CLIENT_MODE_SERVICE_PREFIX
from quadsafe_ros.transport.messages import OperatorRequest
from quadsafe_ros.transport.operator import HeartbeatPublisher, OperatorInbox, watch_heartbeats

__all__ = ["ControllerOperator"]


class _Controller(Protocol):
    """What this wiring uses of controller_node.node.ControllerNode."""

    node: Node
    supervisor: Supervisor
    floor_z: float
    _last_state: QuadState | None

    def _report_mode(self) -> None: ...
    def _publish_status(self, t: float, out: None, *, ack: str | None = None) -> None: ...
    def _publish_latched(self, t: float) -> None: ...


_LATCHED_OUTPUT = (FlightMode.FAILSAFE, FlightMode.EMERGENCY, FlightMode.LANDED)


class ControllerOperator:
    """Operator commands, heartbeats and the wall-clock watchdogs of one ControllerNode."""

    def __init__(
        self,
        owner: _Controller,
        *,
        monitor_timeout_s: float,
        real_time_factor: float,
        wall_timeout_min_s: float,
        period_s: float,
    ) -> None:
        self.owner = owner
        node = owner.node
        self.real_time_factor = real_time_factor
        self.wall_timeout_min_s = wall_timeout_min_s
        self.period_s = period_s
        self.pose_watch = SilenceWatch(1.0)  # only its last-heard time is used (wall_timeout below)
        self.monitor_watch = SilenceWatch(monitor_timeout_s) if monitor_timeout_s > 0 else None
        self.last_command_wall: float | None = None
        self._abort_plan: AbortPlan | None = None
        sup = owner.supervisor
        if self.monitor_watch is not None:
            sup.on_monitor_alive(node.now(), False, "not heard yet")
            watch_heartbeats(node, Role.MONITOR.value, self.monitor_watch.heard)
        self.heartbeat = HeartbeatPublisher(node, Role.CONTROLLER.value, lambda: int(owner.supervisor.mode))
        # Beside a Crazyswarm2 server (which offers <name>/emergency itself): quadsafe_go, ... instead.
        prefix = CLIENT_MODE_SERVICE_PREFIX if getattr(owner, "server", None) is not None else ""
        self.inbox = OperatorInbox(node, self.on_command, service_prefix=prefix)
        node.create_steady_timer(period_s, self.on_steady)

    # ------------------------------------------------------------------ inputs

    def pose_heard(self) -> None:
        self.pose_watch.heard(time.monotonic())

    def command_sent(self) -> None:
        self.last_command_wall = time.monotonic()

    def wall_pose_timeout(self) -> float:
        """The wall-clock pose timeout (liveness.wall_timeout of the supervisor's pose_timeout_s)."""
        return wall_timeout(self.owner.supervisor.config.pose_timeout_s, self.real_time_factor, self.wall_timeout_min_s)

    def on_command(self, req: OperatorRequest) -> tuple[bool, str]:
        owner = self.owner
        sup = owner.supervisor
        now = max(owner.node.now(), 0.0)
        act = {"go": sup.on_go, "abort": sup.on_abort, "emergency": sup.on_emergency}[req.command]
        reply: OperatorReply = act(now)
        owner._report_mode()
        verdict = "accepted" if reply.success else "refused"
        owner._publish_status(now, None, ack=f"operator {req.command} (nonce {req.nonce}): {verdict}: {reply.message}")
        if sup.mode in _LATCHED_OUTPUT:
            owner._publish_latched(now)
        return reply.success, reply.message

    def abort_plan(self) -> AbortPlan:
        """The operator's abort: hover where the vehicle was when it began, then straight down to the floor."""
        if self._abort_plan is None:
            owner = self.owner
            s = owner._last_state
            if s is not None and np.all(np.isfinite(s.p)):
                start, yaw = s.p[0].copy(), float(euler_zyx_from_rotation(s.R[0])[2])
            else:
                start, yaw = np.array([0.0, 0.0, owner.floor_z]), 0.0
            cfg = owner.supervisor.config
            self._abort_plan = AbortPlan(
                start, yaw, owner.floor_z, hover_s=cfg.abort_hover_s, descent_s=cfg.failsafe_descent_s
            )
        return self._abort_plan

    # ------------------------------------------------------------------ the steady timer

    def on_steady(self) -> None:
        owner = self.owner
        sup = owner.supervisor
        wall = time.monotonic()
        now = max(owner.node.now(), 0.0)
        if self.monitor_watch is not None:
            alive = self.monitor_watch.changed(wall)
            if alive is not None:
                silent = self.monitor_watch.silent_for(wall)
                detail = "heartbeat heard" if alive else f"no heartbeat for {silent:.2f} s of wall time"
                if alive:  # (one severity per call site: rclpy refuses a changing one)
                    owner.node.logger.info(f"monitor {detail}")
                else:
                    owner.node.logger.error(f"monitor silent: {detail}")
                sup.on_monitor_alive(now, alive, detail)
        if sup.mode in (*AIRBORNE, FlightMode.READY):
            sup.on_pose_silence(now, self.pose_watch.silent_for(wall), self.wall_pose_timeout())
        owner._report_mode()
        if sup.mode in _LATCHED_OUTPUT and (
            self.last_command_wall is None or wall - self.last_command_wall >= 2.0 * self.period_s
        ):
            owner._publish_latched(now)  # ROS time may stand still: keep the latched command flowing
