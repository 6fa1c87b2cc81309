"""A child process for the multi-process service tests: a DDS-backend node offering services.

``python tests/service_peer.py [--timeout S]`` creates node ``/svc/server`` with

  /svc/set_bool    std_srvs/srv/SetBool: success = data, message "data was <data>"
  /svc/explode     std_srvs/srv/Trigger whose callback raises RuntimeError (zero response)
  /svc/arm         crazyflie_interfaces/srv/Arm: counts the requests, prints each
  /svc/server/set_parameters  rcl_interfaces/srv/SetParameters: accepts all but "locked"

prints ``{"event": "ready"}`` and one ``{"event": "request", ...}`` line per request, and
exits after --timeout seconds or when its stdin closes (the test went away).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

from quadsafe_ros.transport import create_node


def emit(event: str, **data: Any) -> None:
    sys.stdout.write(json.dumps({"event": event, **data}) + "\n")
    sys.stdout.flush()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--timeout", type=float, default=60.0)
    a = ap.parse_args()
    node = create_node("server", namespace="/svc", argv=["peer"], backend="dds")
    _, set_bool_response = node.service_types("std_srvs/srv/SetBool")
    _, arm_response = node.service_types("crazyflie_interfaces/srv/Arm")

    def set_bool(req: Any) -> Any:
        emit("request", service="set_bool", data=bool(req.data))
        return set_bool_response(success=bool(req.data), message=f"data was {bool(req.data)}")

    def explode(req: Any) -> Any:
        emit("request", service="explode")
        raise RuntimeError("boom")

    def arm(req: Any) -> Any:
        emit("request", service="arm", arm=bool(req.arm))
        return arm_response()

    set_params_response = node.service_types("rcl_interfaces/srv/SetParameters")[1]
    result = node.message("rcl_interfaces/msg/SetParametersResult")

    def set_parameters(req: Any) -> Any:
        emit("parameters", names=[p.name for p in req.parameters], types=[int(p.value.type) for p in req.parameters])
        return set_params_response(
            results=[
                result(successful=p.name != "locked", reason="locked" if p.name == "locked" else "")
                for p in req.parameters
            ]
        )

    ok = [
        node.create_service("std_srvs/srv/SetBool", "set_bool", set_bool),
        node.create_service("std_srvs/srv/Trigger", "explode", explode),
        node.create_service("crazyflie_interfaces/srv/Arm", "arm", arm),
        node.create_service("rcl_interfaces/srv/SetParameters", "~/set_parameters", set_parameters),
    ]
    emit("ready", offered=ok)
    stdin_closed = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stdin_closed.set()), daemon=True).start()
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline and not stdin_closed.is_set():
        node.spin_once(0.05)
    node.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
