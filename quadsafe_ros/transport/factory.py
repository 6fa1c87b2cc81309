"""Creating and running nodes: the one module that knows the backends (and imports them, lazily).

``backend="auto"`` picks rclpy when it can be imported, else Cyclone DDS;
``QUADSAFE_TRANSPORT=rclpy|dds`` in the environment overrides "auto". The backends
import ``interface``/``guards``, never this module, so there is no import circle.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Literal, TypeVar

from quadsafe_ros.errors import MAX_MESSAGE_CHARS, ParameterError, QuadsafeError, shorten
from quadsafe_ros.transport.interface import Node

__all__ = ["BackendName", "create_node", "rclpy_available", "run_node"]

BackendName = Literal["auto", "rclpy", "dds"]
T = TypeVar("T")


def rclpy_available() -> bool:
    """True when rclpy can be imported (a sourced ROS 2 environment)."""
    import importlib.util

    try:
        return importlib.util.find_spec("rclpy") is not None
    except (ImportError, ValueError):
        return False


def create_node(
    name: str,
    *,
    namespace: str = "",
    argv: Sequence[str] | None = None,
    backend: BackendName = "auto",
) -> Node:
    """Create a node on the chosen backend.

    ``argv`` is the process's argument list (``sys.argv`` when None): its ``--ros-args``
    section sets parameters, remaps, the namespace and the node name as ``ros2 run`` does.
    """
    if argv is None:
        argv = list(sys.argv)
    chosen = backend
    if chosen == "auto":
        env = os.environ.get("QUADSAFE_TRANSPORT", "").strip().lower()
        if env in ("rclpy", "dds"):
            chosen = env  # type: ignore[assignment]
        elif env:
            raise ParameterError("QUADSAFE_TRANSPORT", f"must be 'rclpy' or 'dds', got {env!r}")
        else:
            chosen = "rclpy" if rclpy_available() else "dds"
    if chosen == "rclpy":
        from quadsafe_ros.transport.backends.rclpy_backend import RclpyNode

        return RclpyNode(name, namespace=namespace, argv=argv)
    if chosen == "dds":
        from quadsafe_ros.transport.backends.dds_backend import DdsNode

        return DdsNode(name, namespace=namespace, argv=argv)
    raise ParameterError("backend", f"must be 'auto', 'rclpy' or 'dds', got {backend!r}")


def run_node(
    name: str,
    build: Callable[[Node], T],
    argv: Sequence[str] | None = None,
    *,
    on_exit: Callable[[T], None] | None = None,
    refusals: Sequence[tuple[type[QuadsafeError], int, str]] = (),
) -> int:
    """The life of a node process, shared by every node's ``main()``.

    Creates the node, builds the node object with ``build(node)``, spins until Ctrl-C /
    SIGTERM / shutdown, then calls ``on_exit(obj)`` (e.g. the controller's final stop
    command) while the node can still publish, and shuts down. A QuadsafeError while
    building is logged and gives exit status 2 ("cannot start"), or the status and words
    of the first matching ``refusals`` entry (exception type, status, what).
    """
    node = create_node(name, argv=argv)
    try:
        obj = build(node)
    except QuadsafeError as exc:
        code, what = next(((c, w) for kind, c, w in refusals if isinstance(exc, kind)), (2, "cannot start"))
        node.logger.error(f"{what}: {shorten(str(exc), MAX_MESSAGE_CHARS)}")  # one line, no traceback
        node.shutdown()
        return code
    try:
        node.spin()
    except KeyboardInterrupt:
        pass  # a backend that lets Ctrl-C through: the same orderly exit
    finally:
        if on_exit is not None:
            on_exit(obj)
        node.shutdown()
    return 0
