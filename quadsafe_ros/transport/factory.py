"""Creating and running nodes: the one module that knows the backends (and imports them, lazily).

``backend="auto"`` picks rclpy when it can be imported, else Cyclone DDS;
``QUADSAFE_TRANSPORT=rclpy|dds`` in the environment overrides "auto". The backends
import ``interface``/``guards``, never this module, so there is no import circle.
"""

from __future__ import annotations

import gc
import inspect
import os
import sys
from collections.abc import Callable, Sequence
from typing import Literal, TypeVar

from quadsafe_ros.errors import MAX_MESSAGE_CHARS, ParameterError, QuadsafeError, shorten
from quadsafe_ros.transport.interface import Node
from quadsafe_ros.transport.params import parse_ros_args
from quadsafe_ros.transport.stopping import StopSignals

__all__ = ["BackendName", "create_node", "node_usage", "rclpy_available", "run_node"]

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
    A backend that cannot be used here (rclpy or cyclonedds not importable) is a
    QuadsafeError saying what to install or source.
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
        try:
            import rclpy  # noqa: F401
        except ImportError as exc:
            raise QuadsafeError(
                f"the rclpy transport needs ROS 2: source /opt/ros/jazzy/setup.bash (or your workspace's "
                f"install/setup.bash), or use QUADSAFE_TRANSPORT=dds ({exc})"
            ) from exc
        from quadsafe_ros.transport.backends.rclpy_backend import RclpyNode

        return RclpyNode(name, namespace=namespace, argv=argv)
    if chosen == "dds":
        from quadsafe_ros.transport.backends.dds_backend import DdsNode

        return DdsNode(name, namespace=namespace, argv=argv)
    raise ParameterError("backend", f"must be 'auto', 'rclpy' or 'dds', got {backend!r}")


def node_usage(name: str, prog: str, build: Callable[..., object]) -> str:
    """The ``--help`` text of a node process: its command line and what the node does."""
    module = sys.modules.get(getattr(build, "__module__", ""), None)
    doc = inspect.cleandoc(module.__doc__ or "") if module is not None else ""
    return (
        f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE] [--params-file FILE] [-r __ns:=/NAMESPACE] "
        f"[-r __node:=NAME] [-r FROM:=TO] [--log-level LEVEL] ...]\n\n"
        + (f"{doc}\n\n" if doc else "")
        + f"The {name} node's parameters, with their defaults and descriptions, are in config/{name}.yaml; "
        f"on a running node `ros2 param list` / `ros2 param describe` show them with their constraints.\n"
        "Transport: rclpy when it can be imported, else Cyclone DDS (QUADSAFE_TRANSPORT=rclpy|dds forces one).\n"
    )


def _command_line(name: str, args: list[str], build: Callable[..., object]) -> int | None:
    """Handle what is not for the node: ``-h``/``--help`` (usage, 0), stray arguments (2); else None."""
    try:
        extra = parse_ros_args(args).remaining[1:]
    except ParameterError as exc:
        print(f"[ERROR] [{name}]: cannot start: {exc}", file=sys.stderr)
        return 2
    if not extra:
        return None
    prog = os.path.basename(args[0]) if args else name
    if extra[0] in ("-h", "--help"):
        print(node_usage(name, prog, build), end="")
        return 0
    print(
        f"{prog}: unexpected argument(s) {extra}: node arguments go after --ros-args "
        f"(e.g. {prog} --ros-args -p scenario:=lab); see {prog} --help",
        file=sys.stderr,
    )
    return 2


def _interrupted_while_starting(stop: StopSignals, node: Node) -> int:
    stop.begin_exit()
    node.logger.info("interrupted while starting, shutting down")
    node.shutdown()
    return 0


def run_node(
    name: str,
    build: Callable[[Node], T],
    argv: Sequence[str] | None = None,
    *,
    on_exit: Callable[[T], None] | None = None,
    refusals: Sequence[tuple[type[QuadsafeError], int, str]] = (),
) -> int:
    """The life of a node process, shared by every node's ``main()`` and both backends.

    ``-h``/``--help`` prints the usage and returns 0; arguments outside ``--ros-args``
    return 2. Otherwise creates the node, builds the node object with ``build(node)``,
    spins until SIGINT / SIGTERM / shutdown, then calls ``on_exit(obj)`` (e.g. the
    controller's final stop command) while the node can still publish, and shuts down.
    From the first signal on, further signals are ignored (stopping.py: Ctrl-C of
    ``ros2 launch`` delivers two), so that exit runs to its end and the status is 0.
    A QuadsafeError while creating, building or starting to spin (an override naming
    no declared parameter) is logged and gives exit status 2 ("cannot start"), or the status and words of the first matching ``refusals`` entry
    (exception type, status, what); a signal while building ends it with status 0.
    """
    args = list(sys.argv if argv is None else argv)
    handled = _command_line(name, args, build)
    if handled is not None:
        return handled
    with StopSignals() as stop:
        try:
            node = create_node(name, argv=args)
        except KeyboardInterrupt:
            return 0
        except QuadsafeError as exc:
            print(f"[ERROR] [{name}]: cannot start: {shorten(str(exc), MAX_MESSAGE_CHARS)}", file=sys.stderr)
            return 2
        try:
            obj = build(node)
        except KeyboardInterrupt:
            return _interrupted_while_starting(stop, node)
        except QuadsafeError as exc:
            if stop.requested:
                return _interrupted_while_starting(stop, node)
            stop.begin_exit()
            code, what = next(((c, w) for kind, c, w in refusals if isinstance(exc, kind)), (2, "cannot start"))
            node.logger.error(f"{what}: {shorten(str(exc), MAX_MESSAGE_CHARS)}")  # one line, no traceback
            node.shutdown()
            return code
        except Exception:
            if not stop.requested:
                raise
            # What a signal cut short fails in its own way (an import interrupted half-way raises
            # ImportError on the next try): the user asked to stop, so this is the interruption.
            return _interrupted_while_starting(stop, node)
        if stop.requested:  # a signal while building, its KeyboardInterrupt swallowed by library code
            return _interrupted_while_starting(stop, node)
        code = 0
        try:
            node.spin()
        except KeyboardInterrupt:
            node.logger.info("interrupted, shutting down")  # between build() and spin()
        except QuadsafeError as exc:  # the first spin checks that every override names a parameter
            node.logger.error(f"cannot start: {exc}")
            code = 2
        finally:
            stop.begin_exit()  # later signals are ignored: the exit below runs to its end
            if on_exit is not None:
                on_exit(obj)
            node.shutdown()
    # The process is about to exit: the collector's passes over every object while the
    # interpreter tears down its modules (cvxpy, scipy: ~1500) took 0.5-1.5 s of the 1 s a
    # node has to stop in; frozen objects are still freed, just not traversed again.
    gc.freeze()
    return code
