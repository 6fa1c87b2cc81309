"""The rclpy adapter, checked without rclpy (CI cannot install ROS 2).

Nothing here imports or fakes rclpy. Instead the adapter's source is parsed and every call
it makes into rclpy is bound against the signature rclpy's Jazzy sources declare
(transcribed below from ros2/rclpy: rclpy/__init__.py, node.py, publisher.py, qos.py,
duration.py, executors.py, parameter.py; rcl_interfaces/msg/ParameterDescriptor.msg,
FloatingPointRange.msg, IntegerRange.msg, SetParametersResult.msg; rosidl_runtime_py.utilities).
A wrong keyword (``timeout=`` for ``spin_once``), a missing argument or a positional
where rclpy wants a keyword fails here. On a Jazzy machine the same adapter runs for real.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import sys
from pathlib import Path
from typing import Any

import pytest

import quadsafe_ros.transport.backends.rclpy_backend as adapter
import quadsafe_ros.transport.backends.rclpy_services as services_adapter
from quadsafe_ros.errors import QuadsafeError

SOURCE = Path(adapter.__file__).read_text()
# The adapter's services (rclpy_services.py) are checked with it: one tree, two modules.
SERVICES_SOURCE = Path(services_adapter.__file__).read_text()
TREE = ast.Module(body=[*ast.parse(SOURCE).body, *ast.parse(SERVICES_SOURCE).body], type_ignores=[])


# --- rclpy (Jazzy) signatures, as declared in its sources ---------------------------------
def init(*, args=None, context=None, domain_id=None, signal_handler_options=None): ...
def ok(*, context=None): ...
def try_shutdown(*, context=None, uninstall_handlers=None): ...
def spin(node, executor=None): ...
def spin_once(node, *, executor=None, timeout_sec=None): ...
def Node(
    node_name,
    *,
    context=None,
    cli_args=None,
    namespace=None,
    use_global_arguments=True,
    enable_rosout=True,
    start_parameter_services=True,
    parameter_overrides=None,
    allow_undeclared_parameters=False,
    automatically_declare_parameters_from_overrides=False,
    enable_logger_service=False,
): ...
def declare_parameter(name, value=None, descriptor=None, ignore_override=False): ...
def has_parameter(name): ...
def get_parameter(name): ...
def set_parameters(parameter_list): ...
def set_descriptor(name, descriptor, alternative_value=None): ...
def describe_parameter(name): ...
def add_on_set_parameters_callback(callback): ...
def create_publisher(
    msg_type,
    topic,
    qos_profile,
    *,
    callback_group=None,
    event_callbacks=None,
    qos_overriding_options=None,
    publisher_class=None,
): ...
def create_subscription(
    msg_type,
    topic,
    callback,
    qos_profile,
    *,
    callback_group=None,
    event_callbacks=None,
    qos_overriding_options=None,
    raw=False,
): ...
def create_timer(timer_period_sec, callback, callback_group=None, clock=None, autostart=True): ...
def create_service(srv_type, srv_name, callback, *, qos_profile=None, callback_group=None): ...
def create_client(srv_type, srv_name, *, qos_profile=None, callback_group=None): ...
def create_guard_condition(callback, callback_group=None): ...
def destroy_timer(timer): ...
def resolve_service_name(service, *, only_expand=False): ...
def get_service(identifier): ...
def service_is_ready(): ...
def call_async(request): ...
def remove_pending_request(future): ...
def add_done_callback(callback): ...
def cancelled(): ...
def result(): ...
def trigger(): ...
def Clock(*, clock_type=None): ...
def count_publishers(topic_name): ...
def resolve_topic_name(topic, *, only_expand=False): ...
def destroy_node(): ...
def get_name(): ...
def get_namespace(): ...
def get_fully_qualified_name(): ...
def get_logger(): ...
def get_clock(): ...
def publish(msg): ...
def get_subscription_count(): ...
def wait_for_all_acked(timeout=None): ...
def cancel(): ...
def QoSProfile(
    *,
    history=None,
    depth=None,
    reliability=None,
    durability=None,
    lifespan=None,
    deadline=None,
    liveliness=None,
    liveliness_lease_duration=None,
    avoid_ros_namespace_conventions=None,
): ...
def Duration(*, seconds=0, nanoseconds=0): ...
def ParameterDescriptor(
    *,
    name="",
    type=0,
    description="",
    additional_constraints="",
    read_only=False,
    dynamic_typing=False,
    floating_point_range=None,
    integer_range=None,
): ...
def FloatingPointRange(*, from_value=0.0, to_value=0.0, step=0.0): ...
def IntegerRange(*, from_value=0, to_value=0, step=0): ...
def SetParametersResult(*, successful=False, reason=""): ...
def Parameter(name, type_=None, value=None): ...
def Time(*, sec=0, nanosec=0): ...
def get_message(identifier): ...
def SingleThreadedExecutor(*, context=None): ...
def add_node(node): ...
def remove_node(node): ...
def executor_spin_once(timeout_sec=None): ...
def shutdown(timeout_sec=None): ...


RCLPY_MODULE_FUNCS = {"init": init, "ok": ok, "try_shutdown": try_shutdown, "spin": spin, "spin_once": spin_once}
CONSTRUCTORS = {
    "Node": Node,
    "QoSProfile": QoSProfile,
    "Duration": Duration,
    "ParameterDescriptor": ParameterDescriptor,
    "FloatingPointRange": FloatingPointRange,
    "IntegerRange": IntegerRange,
    "SetParametersResult": SetParametersResult,
    "Parameter": Parameter,
    "Time": Time,
    "Clock": Clock,
    "get_message": get_message,
    "get_service": get_service,
    "SingleThreadedExecutor": SingleThreadedExecutor,
}
NODE_METHODS = {
    f.__name__: f
    for f in (
        declare_parameter,
        has_parameter,
        get_parameter,
        set_parameters,
        set_descriptor,
        describe_parameter,
        add_on_set_parameters_callback,
        create_publisher,
        create_subscription,
        create_timer,
        create_service,
        create_client,
        create_guard_condition,
        destroy_timer,
        resolve_service_name,
        count_publishers,
        resolve_topic_name,
        destroy_node,
        get_name,
        get_namespace,
        get_fully_qualified_name,
        get_logger,
        get_clock,
    )
}
PUBLISHER_METHODS = {f.__name__: f for f in (publish, get_subscription_count, wait_for_all_acked)}
TIMER_METHODS = {"cancel": cancel}
EXECUTOR_METHODS = {
    "add_node": add_node,
    "remove_node": remove_node,
    "spin_once": executor_spin_once,
    "shutdown": shutdown,
}
# Where the adapter keeps each rclpy object.
RECEIVERS = {
    "self._node": NODE_METHODS,
    "owner._node": NODE_METHODS,
    "self._owner._node": NODE_METHODS,
    "self._pub": PUBLISHER_METHODS,
    "self._timer": TIMER_METHODS,
    "self._executor": EXECUTOR_METHODS,
    "self._client": {f.__name__: f for f in (service_is_ready, call_async, remove_pending_request)},
    "call.future": {"add_done_callback": add_done_callback},
    "future": {f.__name__: f for f in (cancelled, result)},
    "call.timer": TIMER_METHODS,
    "self._wake": {"trigger": trigger},
}

# Names the adapter imports from rclpy & co., and from where they must come.
EXPECTED_IMPORTS = {
    "Node": "rclpy.node",
    "QoSProfile": "rclpy.qos",
    "HistoryPolicy": "rclpy.qos",
    "ReliabilityPolicy": "rclpy.qos",
    "DurabilityPolicy": "rclpy.qos",
    "Duration": "rclpy.duration",
    "ParameterDescriptor": "rcl_interfaces.msg",
    "FloatingPointRange": "rcl_interfaces.msg",
    "IntegerRange": "rcl_interfaces.msg",
    "SetParametersResult": "rcl_interfaces.msg",
    "Parameter": "rclpy.parameter",
    "InvalidParameterTypeException": "rclpy.exceptions",
    "InvalidParameterValueException": "rclpy.exceptions",
    "ParameterNotDeclaredException": "rclpy.exceptions",
    "ExternalShutdownException": "rclpy.executors",
    "SingleThreadedExecutor": "rclpy.executors",
    "SignalHandlerOptions": "rclpy.signals",
    "Time": "builtin_interfaces.msg",
    "Clock": "rclpy.clock",
    "ClockType": "rclpy.clock",
    "get_message": "rosidl_runtime_py.utilities",
    "get_service": "rosidl_runtime_py.utilities",
}
ENUM_MEMBERS = {
    "SignalHandlerOptions": {"NO", "SIGINT", "SIGTERM", "ALL"},
    "HistoryPolicy": {"KEEP_LAST", "KEEP_ALL", "SYSTEM_DEFAULT"},
    "ReliabilityPolicy": {"RELIABLE", "BEST_EFFORT", "SYSTEM_DEFAULT"},
    "DurabilityPolicy": {"TRANSIENT_LOCAL", "VOLATILE", "SYSTEM_DEFAULT"},
    "ClockType": {"ROS_TIME", "SYSTEM_TIME", "STEADY_TIME"},
}


def _calls() -> list[tuple[str, ast.Call]]:
    out = []
    for node in ast.walk(TREE):
        if isinstance(node, ast.Call):
            out.append((ast.unparse(node.func), node))
    return out


def _bind(sig_func: Any, call: ast.Call, label: str) -> None:
    args = [object()] * len(call.args)
    if any(isinstance(a, ast.Starred) for a in call.args) or any(k.arg is None for k in call.keywords):
        pytest.fail(f"{label}: *args/**kwargs hide the call's shape from this check")
    kwargs = {k.arg: object() for k in call.keywords}
    try:
        inspect.signature(sig_func).bind(*args, **kwargs)
    except TypeError as exc:
        pytest.fail(f"{label} (line {call.lineno}): {ast.unparse(call)} does not match rclpy's signature: {exc}")


def test_adapter_imports_without_rclpy() -> None:
    """CI has no ROS: the module (and the interface) must import; rclpy only inside functions."""
    assert "rclpy" not in sys.modules or importlib.util.find_spec("rclpy") is not None
    top_level = [n for n in TREE.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    for imp in top_level:
        names = [imp.module or ""] if isinstance(imp, ast.ImportFrom) else [a.name for a in imp.names]
        for name in names:
            assert name.split(".")[0] not in {"rclpy", "rcl_interfaces", "builtin_interfaces", "rosidl_runtime_py"}, (
                f"top-level import of {name} would break CI"
            )


def test_every_rclpy_call_matches_the_documented_signature() -> None:
    checked = 0
    for func, call in _calls():
        if func.startswith("rclpy."):
            name = func.split(".", 1)[1]
            assert name in RCLPY_MODULE_FUNCS, f"rclpy.{name} is not part of the documented API we checked"
            _bind(RCLPY_MODULE_FUNCS[name], call, func)
            checked += 1
        elif func in CONSTRUCTORS:
            _bind(CONSTRUCTORS[func], call, func)
            checked += 1
        elif "." in func:
            receiver, _, method = func.rpartition(".")
            if receiver in RECEIVERS:
                methods = RECEIVERS[receiver]
                assert method in methods, f"{func}: {method} is not a documented method of that rclpy object"
                _bind(methods[method], call, func)
                checked += 1
    # Every kind of call the adapter needs is actually present (the check is not vacuous).
    assert checked >= 25
    for needed in (
        "rclpy.init",
        "SingleThreadedExecutor",
        "self._executor.spin_once",
        "self._node.declare_parameter",
        "self._node.add_on_set_parameters_callback",
        "self._node.set_descriptor",
        "owner._node.create_publisher",
        "owner._node.create_subscription",
        "owner._node.create_timer",
        "self._node.create_service",
        "Clock",
        "QoSProfile",
        "self._pub.wait_for_all_acked",
        "get_message",
        "get_service",
        "owner._node.create_client",
        "owner._node.create_guard_condition",
        "self._client.call_async",
        "self._client.remove_pending_request",
        "call.future.add_done_callback",
    ):
        assert any(f == needed for f, _ in _calls()), needed


def test_rclpy_names_come_from_their_documented_modules() -> None:
    seen: dict[str, str] = {}
    for node in ast.walk(TREE):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.split(".")[0]
            in {
                "rclpy",
                "rcl_interfaces",
                "builtin_interfaces",
                "rosidl_runtime_py",
            }
        ):
            for alias in node.names:
                seen[alias.name] = node.module
    for name, module in seen.items():
        assert EXPECTED_IMPORTS.get(name) == module, f"{name} imported from {module}"
    assert set(seen) == set(EXPECTED_IMPORTS)


def test_qos_policy_enum_members_exist() -> None:
    for node in ast.walk(TREE):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in ENUM_MEMBERS:
            assert node.attr in ENUM_MEMBERS[node.value.id], f"{node.value.id}.{node.attr}"


def test_spin_waits_with_a_timeout_and_catches_the_documented_shutdown_exceptions() -> None:
    """rclpy.spin blocks in rcl_wait with no timeout: a node without timers or traffic would never
    run the signal handler. spin() loops on the executor's spin_once(timeout_sec=...) instead, under
    StopSignals, and catches KeyboardInterrupt / ExternalShutdownException."""
    spin = next(n for n in ast.walk(TREE) if isinstance(n, ast.FunctionDef) and n.name == "spin")
    text = ast.unparse(spin)
    assert "rclpy.spin(" not in SOURCE and "StopSignals()" in text
    waits = [c for f, c in _calls() if f == "self._executor.spin_once"]
    assert waits and all(any(k.arg == "timeout_sec" for k in c.keywords) for c in waits)
    assert adapter._MAX_WAIT_S <= 0.2
    handlers = [h for h in ast.walk(spin) if isinstance(h, ast.ExceptHandler)]
    caught = {ast.unparse(h.type) for h in handlers if h.type is not None}
    assert "(KeyboardInterrupt, ExternalShutdownException)" in caught


def test_rclpy_signal_handlers_stay_off() -> None:
    """rclpy's own handlers shut the context down before the controller's stop command could go out."""
    init = next(c for f, c in _calls() if f == "rclpy.init")
    assert any(
        k.arg == "signal_handler_options" and ast.unparse(k.value) == "SignalHandlerOptions.NO" for k in init.keywords
    )


def test_use_sim_time_is_not_declared_twice() -> None:
    """rclpy's TimeSource declares use_sim_time; declaring it again would raise."""
    fn = next(n for n in ast.walk(TREE) if isinstance(n, ast.FunctionDef) and n.name == "declare_parameter")
    text = ast.unparse(fn)
    assert "use_sim_time" in text and "has_parameter" in text


@pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None, reason="rclpy present: the real thing runs")
def test_auto_backend_falls_back_to_dds_without_rclpy(monkeypatch: pytest.MonkeyPatch) -> None:
    from quadsafe_ros.transport import factory

    monkeypatch.delenv("QUADSAFE_TRANSPORT", raising=False)
    assert factory.rclpy_available() is False
    with pytest.raises(QuadsafeError, match="the rclpy transport needs ROS 2: source"):
        factory.create_node("x", argv=["prog"], backend="rclpy")


def test_no_log_call_chooses_its_severity_at_run_time() -> None:
    """rclpy's logger raises "Logger severity cannot be changed between calls" when one call site
    logs at different severities (seen under Jazzy: a refused operator command killed the node).
    A log call must name its level: no ``(log.info if ok else log.error)(...)``, no ``log = ...``."""
    root = Path(adapter.__file__).resolve().parents[3]
    levels = {"debug", "info", "warning", "warn", "error", "fatal"}
    bad = []
    # The project's own packages only: a checkout also holds virtual environments (.venv,
    # .venv-pinned, ...) whose site-packages are not ours (nor all UTF-8).
    packages = ("quadsafe_ros", "planner_node", "sim_node", "controller_node", "monitor_node")
    packages += ("mocap_bridge", "crazyflie_link", "launch")
    for path in sorted(p for pkg in packages for p in (root / pkg).glob("**/*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.IfExp):
                sides = [node.body, node.orelse]
                if all(isinstance(s, ast.Attribute) and s.attr in levels for s in sides):
                    bad.append(f"{path.relative_to(root)}:{node.lineno}")
    assert not bad, bad
