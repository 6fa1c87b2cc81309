"""Another node's parameters, set and read through its parameter services (either backend).

Every rclcpp/rclpy node offers ``/<node>/set_parameters`` (rcl_interfaces/srv/SetParameters)
and ``/<node>/get_parameters`` (GetParameters); ``ros2 param set`` uses the same. This module
speaks them through the transport's own clients (``Node.create_client``), so it runs
unchanged on rclpy and on the DDS backend (e.g. setting a Crazyswarm2 ``crazyflie_server``'s
parameters from the controller).

- a value is sent as rcl_interfaces/msg/ParameterValue typed by its Python type, as rclpy's
  ``Parameter`` does: bool -> PARAMETER_BOOL (1, ``bool_value``), int -> PARAMETER_INTEGER
  (2, ``integer_value``), float -> PARAMETER_DOUBLE (3, ``double_value``), str ->
  PARAMETER_STRING (4, ``string_value``); any other value, or a non-finite float, is refused
  before anything is sent (ParameterError naming the parameter);
- like ``ros2 param set``, a call waits (within ``timeout_s``, on the steady clock) for the
  target's service to be matched before it sends: a first call right after start-up, while
  discovery is still under way, does not fail for "no server";
- ``on_done`` runs once in the node's spin thread: for a set, ``on_done(failures, reason)``
  with ``failures`` mapping every parameter that was not set to the server's reason (empty:
  all set) and ``reason`` empty when the server answered; when the call itself failed (no
  server, timeout), every parameter is in ``failures`` with that ``reason``. For a get,
  ``on_done(values, reason)`` with ``values`` name -> value (None: not set on the server;
  an rclpy node answers nothing at all if one name is undeclared: ``reason`` says so).

One client per (node, target, service) is kept for the node's lifetime: a retry reuses it.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.interface import Node, ServiceClient
from quadsafe_ros.transport.names import normalize_namespace, validate_node_name

__all__ = [
    "PARAMETER_TYPES",
    "get_remote_parameters",
    "parameter_services",
    "set_remote_parameters",
]

ParamValue = bool | int | float | str
SetDone = Callable[[dict[str, str], str], None]
GetDone = Callable[[dict[str, Any], str], None]

# rcl_interfaces/msg/ParameterType constants -> the ParameterValue field holding the value.
PARAMETER_TYPES: dict[int, str] = {
    1: "bool_value",
    2: "integer_value",
    3: "double_value",
    4: "string_value",
    5: "byte_array_value",
    6: "bool_array_value",
    7: "integer_array_value",
    8: "double_array_value",
    9: "string_array_value",
}
_INT64 = (-(2**63), 2**63 - 1)
_READY_POLL_S = 0.02

_CLIENTS: weakref.WeakKeyDictionary[Any, dict[str, ServiceClient]] = weakref.WeakKeyDictionary()


def parameter_services(target_node: str) -> tuple[str, str]:
    """'/ns/name' (or 'name': in the root namespace) -> its set_parameters and get_parameters services."""
    if not isinstance(target_node, str) or not target_node.strip("/"):
        raise ParameterError("target node", f"must be a node name like '/crazyflie_server', got {target_node!r}")
    ns, _, name = ("/" + target_node.lstrip("/")).rpartition("/")
    validate_node_name(name)
    base = f"{normalize_namespace(ns or '/').rstrip('/')}/{name}"
    return f"{base}/set_parameters", f"{base}/get_parameters"


def _client(node: Node, srv_type: str, service: str) -> ServiceClient:
    per_node = _CLIENTS.setdefault(node, {})
    if service not in per_node:
        per_node[service] = node.create_client(srv_type, service)
    return per_node[service]


def _call_when_ready(
    node: Node, client: ServiceClient, request: Any, on_done: Callable[[Any, str], None], timeout_s: float
) -> None:
    """``client.call_async`` once the server is matched, all within ``timeout_s`` (steady clock)."""
    bad_timeout = isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float)) or not 0 < timeout_s < math.inf
    if bad_timeout or client.service_is_ready():
        client.call_async(request, on_done, timeout_s)  # call_async reports a bad timeout itself
        return
    deadline = time.monotonic() + timeout_s

    def poll() -> None:
        left = deadline - time.monotonic()
        if client.service_is_ready() or left <= 0:
            timer.cancel()
            client.call_async(request, on_done, left if left > 0 else 1e-9)

    timer = node.create_steady_timer(_READY_POLL_S, poll)


def _typed(name: str, value: Any) -> tuple[int, str, Any]:
    """(ParameterType, ParameterValue field, value) for one value, or ParameterError naming the parameter."""
    where = f"remote parameter '{name}'"
    if isinstance(value, bool):
        return 1, "bool_value", value
    if isinstance(value, int):
        if not _INT64[0] <= value <= _INT64[1]:
            raise ParameterError(where, f"{value} does not fit an int64 parameter")
        return 2, "integer_value", value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ParameterError(where, f"must be finite, got {value!r}")
        return 3, "double_value", value
    if isinstance(value, str):
        return 4, "string_value", value
    raise ParameterError(where, f"must be a bool, int, float or str, got {type(value).__name__} {value!r}")


def set_remote_parameters(
    node: Node,
    target_node: str,
    values: Mapping[str, ParamValue],
    on_done: SetDone,
    timeout_s: float,
) -> None:
    """Set ``values`` on ``target_node`` through ``<target_node>/set_parameters`` (see the module docstring).

    Raises ParameterError (nothing sent) for an empty name or a value that cannot be typed.
    """
    if not isinstance(values, Mapping) or not values:
        raise ParameterError("remote parameters", f"need a non-empty mapping of name -> value, got {values!r}")
    typed = {}
    for name, value in values.items():
        if not isinstance(name, str) or not name:
            raise ParameterError("remote parameter name", f"must be a non-empty string, got {name!r}")
        typed[name] = _typed(name, value)
    service = parameter_services(target_node)[0]
    request_cls = node.service_types("rcl_interfaces/srv/SetParameters")[0]
    param_cls, value_cls = (
        node.message("rcl_interfaces/msg/Parameter"),
        node.message("rcl_interfaces/msg/ParameterValue"),
    )
    params = []
    for name, (kind, field, value) in typed.items():
        pv = value_cls()
        pv.type = kind
        setattr(pv, field, value)
        p = param_cls()
        p.name, p.value = name, pv
        params.append(p)
    request = request_cls()
    request.parameters = params
    names = list(typed)

    def done(response: Any, reason: str) -> None:
        if response is None:
            on_done(dict.fromkeys(names, reason), reason)
            return
        results = list(response.results)
        if len(results) != len(names):
            why = f"{service}: {len(results)} results for {len(names)} parameters"
            on_done(dict.fromkeys(names, why), why)
            return
        on_done({n: str(r.reason) or "refused" for n, r in zip(names, results, strict=True) if not r.successful}, "")

    _call_when_ready(node, _client(node, "rcl_interfaces/srv/SetParameters", service), request, done, timeout_s)


def _plain(value: Any) -> Any:
    """One rcl_interfaces/msg/ParameterValue -> a Python value (None when PARAMETER_NOT_SET or unknown)."""
    field = PARAMETER_TYPES.get(int(value.type))
    if field is None:
        return None
    raw = getattr(value, field)
    if field.endswith("_array_value"):
        return [x.item() if hasattr(x, "item") else x for x in raw]
    return raw


def get_remote_parameters(
    node: Node, target_node: str, names: Sequence[str], on_done: GetDone, timeout_s: float
) -> None:
    """Read ``names`` from ``target_node`` through ``<target_node>/get_parameters`` (see the module docstring)."""
    if isinstance(names, str) or not names or not all(isinstance(n, str) and n for n in names):
        raise ParameterError("remote parameter names", f"need a non-empty list of names, got {names!r}")
    service = parameter_services(target_node)[1]
    request = node.service_types("rcl_interfaces/srv/GetParameters")[0]()
    request.names = list(names)
    wanted = list(names)

    def done(response: Any, reason: str) -> None:
        if response is None:
            on_done({}, reason)
            return
        values = list(response.values)
        if len(values) != len(wanted):
            # rclpy answers no values at all when one name is not declared on the node.
            on_done({}, f"{service}: {len(values)} values for {len(wanted)} names (one not declared there?)")
            return
        on_done({n: _plain(v) for n, v in zip(wanted, values, strict=True)}, "")

    _call_when_ready(node, _client(node, "rcl_interfaces/srv/GetParameters", service), request, done, timeout_s)
