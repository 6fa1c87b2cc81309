"""The OptiTrack NatNet source of the mocap bridge (``source:=natnet``).

A :class:`mocap_bridge.sources.PoseSource`: it receives Motive's stream directly
(:mod:`mocap_bridge.natnet`), picks the rigid body by name (``body_name``, resolved through
the model definitions) or by streaming id (``natnet_body_id``), and hands every pose of
that body to the bridge, which owns the one rejection filter (non-finite, non-unit
quaternion, out-of-order, teleport), the frame conversion (``up_axis``: Motive's default
is ``y_up``), the velocity estimate and the output topics.

Rejected here, with the bridge's ``reject`` (counted and logged there): poses of other
bodies (``other_body``), frames in which the body is missing or flagged untracked
(``untracked``), a body with NaN/Inf (``non_finite``), the body's name not in the model
definitions (``unknown_body``) or no definitions yet (``no_model_definition``), and
packets that do not parse (``truncated``, ``malformed``, ``unsupported``, ``no_version``).

Stamps (the bridge's ``stamp_source:=message``): Motive's frame timestamp mapped onto this
node's clock by :class:`mocap_bridge.natnet.StampMapper` (latency floor, so the stamps keep
Motive's order and reordered datagrams are caught as out of order). ``natnet_stamp:=receipt``
stamps with the receipt time instead.

The sockets are polled non-blocking from a node timer (``natnet_poll_rate_hz``, default
500 Hz: at most 2 ms added latency), so every callback runs in the node's thread.

Parameters: natnet_server_address, natnet_local_address, natnet_multicast,
natnet_multicast_group, natnet_command_port, natnet_data_port, natnet_version ('' = ask
the server), natnet_body_id (-1 = by name), natnet_position_scale, natnet_poll_rate_hz,
natnet_stamp.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mocap_bridge.natnet import (
    DEFAULT_COMMAND_PORT,
    DEFAULT_DATA_PORT,
    DEFAULT_MULTICAST_GROUP,
    Dropped,
    FrameOfData,
    ModelDefinitions,
    NatNetParams,
    NatNetReceiver,
    NatNetVersion,
    ServerInfo,
    StampMapper,
)
from mocap_bridge.sources import Deliver, RawPose, Reject
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport import Node, ParameterReader

__all__ = ["NatNetSource"]


class NatNetSource:
    """Motive's NatNet stream -> RawPose of one rigid body (see the module docstring)."""

    def __init__(self, topic: str, body: str) -> None:
        # ``topic`` is the bridge's generic factory argument; a socket source has none.
        self.body = body
        self.description = f"NatNet (OptiTrack Motive) rigid body {body!r}"
        self.receiver: NatNetReceiver | None = None
        self.stamps = StampMapper()
        self._node: Node | None = None
        self._deliver: Any = None
        self._reject: Any = None
        self._body_id: int | None = None
        self._scale = 1.0
        self._stamp = "motive"
        self._announced_model = False

    def start(self, node: Node, deliver: Deliver, reject: Reject) -> None:
        param = ParameterReader(node)
        server = param("natnet_server_address", "127.0.0.1", "Motive's IPv4 address (its command port answers)")
        local = param("natnet_local_address", "0.0.0.0", "this machine's IPv4 address on the mocap network")
        multicast = param("natnet_multicast", True, "multicast (Motive's default) or unicast streaming")
        group = param("natnet_multicast_group", DEFAULT_MULTICAST_GROUP, "Motive's multicast group")
        cmd_port = param("natnet_command_port", DEFAULT_COMMAND_PORT, "Motive's command port", minimum=1, maximum=65535)
        data_port = param("natnet_data_port", DEFAULT_DATA_PORT, "Motive's data port", minimum=1, maximum=65535)
        version = param("natnet_version", "", "bitstream version, e.g. '3.1' ('' = ask the server)")
        body_id = param("natnet_body_id", -1, "rigid body streaming id (-1 = pick by body_name)", minimum=-1)
        self._scale = param(
            "natnet_position_scale", 1.0, "metres per streamed unit (Motive streams metres)", exclusive_minimum=0.0
        )
        rate = param("natnet_poll_rate_hz", 500.0, "socket poll rate [Hz]", exclusive_minimum=0.0)
        self._stamp = param(
            "natnet_stamp", "motive", "'motive' (frame time on our clock) or 'receipt'", choices=("motive", "receipt")
        )
        self.receiver = NatNetReceiver(
            NatNetParams(
                server_address=server,
                local_address=local,
                multicast=bool(multicast),
                multicast_group=group,
                command_port=int(cmd_port),
                data_port=int(data_port),
                version=NatNetVersion.parse(version) if version else None,
            )
        )
        self._body_id = int(body_id) if int(body_id) >= 0 else None
        if self._body_id is None and not self.body:
            raise ParameterError("body_name", "empty: set body_name (Motive's rigid body name) or natnet_body_id")
        if self._body_id is not None:
            self.description = f"NatNet (OptiTrack Motive) rigid body id {self._body_id}"
        self._node, self._deliver, self._reject = node, deliver, reject
        self.receiver.open()
        node.create_timer(1.0 / float(rate), self.poll)
        mode = f"multicast {group}:{data_port}" if multicast else "unicast"
        node.logger.info(
            f"NatNet: {mode}, server {server}:{cmd_port}, local {local}, version {version or 'from server'}"
        )

    def close(self) -> None:
        if self.receiver is not None:
            self.receiver.close()

    # ------------------------------------------------------------------ events

    def poll(self) -> None:
        assert self.receiver is not None and self._node is not None
        for event in self.receiver.poll(time.monotonic()):
            self.handle(event, self._node.now())

    def handle(self, event: FrameOfData | ModelDefinitions | ServerInfo | Dropped, receipt: float) -> None:
        """One receiver event at local time ``receipt`` (poll() passes the node clock)."""
        assert self._node is not None
        log = self._node.logger
        if isinstance(event, Dropped):
            self._reject(event.kind, f"NatNet packet dropped: {event.detail}")
        elif isinstance(event, ServerInfo):
            log.info(
                f"NatNet server {event.application!r} {'.'.join(map(str, event.server_version))}, "
                f"bitstream {event.natnet_version}"
            )
        elif isinstance(event, ModelDefinitions):
            names = {rb.id: rb.name for rb in event.rigid_bodies}
            if not self._announced_model or self._body_id is None:
                log.info(f"NatNet model definitions: rigid bodies {names}")
                self._announced_model = True
        else:
            self._frame(event, receipt)

    def _target_id(self) -> int | None:
        if self._body_id is not None:
            return self._body_id
        assert self.receiver is not None
        model = self.receiver.model
        return None if model is None else model.id_of(self.body)

    def _frame(self, frame: FrameOfData, receipt: float) -> None:
        assert self.receiver is not None
        target = self._target_id()
        if target is None:
            model = self.receiver.model
            if model is None:
                self._reject(
                    "no_model_definition", f"frame {frame.frame_number}: no model definitions yet to find {self.body!r}"
                )
            else:
                known = sorted(rb.name for rb in model.rigid_bodies)
                self._reject("unknown_body", f"no rigid body named {self.body!r} in Motive's model (known: {known})")
            return
        t = receipt if self._stamp == "receipt" else self.stamps.map(frame.timestamp, receipt)
        found = False
        for rb in frame.rigid_bodies:
            if rb.id != target:
                self._reject("other_body", f"rigid body id {rb.id}")
                continue
            found = True
            if not rb.tracking_valid:
                self._reject("untracked", f"frame {frame.frame_number}: rigid body {target} flagged untracked")
                continue
            self._deliver(
                RawPose(t, self.body or str(target), np.asarray(rb.position) * self._scale, np.asarray(rb.quaternion))
            )
        if target in frame.non_finite_ids:
            self._reject("non_finite", f"frame {frame.frame_number}: rigid body {target} has NaN/Inf")
        elif not found:
            self._reject("untracked", f"frame {frame.frame_number} has no rigid body {target}")
