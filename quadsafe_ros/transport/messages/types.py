"""Message types from the ``.msg`` files: one source of truth for both backends and the bags.

``rosbags`` parses our ``msg_defs/quadsafe_msgs/msg/*.msg`` and the third-party types under
``msg_defs/third_party/<pkg>/msg`` (Crazyswarm2's crazyflie_interfaces/FullState,
motion_capture_tracking's NamedPoseArray), and already knows every Jazzy standard type (PoseStamped, Odometry, Path, MarkerArray, Clock, rmw_dds_common...).
From its field definitions we derive

- CDR (de)serialisation identical to ``rclpy.serialization`` (4-byte encapsulation
  header, XCDR1 little-endian), through the rosbags typestore;
- the RIHS01 type hash ROS 2 Jazzy puts in USER_DATA and in bag metadata;
- Cyclone DDS ``IdlStruct`` classes with ROS's DDS names
  (``<pkg>::msg::dds_::<Name>_``), final (XCDR1), keyless, fields in ``.msg`` order,
  default-constructible like rclpy's classes (``cls()`` is a zero message).

The type mapping follows ../shared/reference/ros2-wire-facts.md: string -> str;
string<=N -> bounded_str[N]; T[] -> sequence[T]; T[<=N] -> sequence[T, N];
T[N] -> array[T, N]; byte/char -> uint8.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import threading
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from msg_defs import MSG_DIR, THIRD_PARTY_DIR
from quadsafe_ros.errors import QuadsafeError

__all__ = [
    "OUR_PACKAGE",
    "dds_type_name",
    "deserialize",
    "field_names",
    "from_dict",
    "idl_class",
    "idl_deserialize",
    "idl_from_dict",
    "idl_from_rosbags",
    "idl_service_wire_class",
    "normalize_service_type",
    "normalize_type_name",
    "our_type_names",
    "serialize",
    "service_type_names",
    "to_dict",
    "type_hash",
    "typestore",
]

OUR_PACKAGE = "quadsafe_msgs"

# Primitive .msg types -> numpy dtypes (rosbags stores primitive arrays as numpy arrays).
_NP_DTYPES: dict[str, str] = {
    "bool": "bool",
    "byte": "uint8",
    "char": "uint8",
    "int8": "int8",
    "uint8": "uint8",
    "int16": "int16",
    "uint16": "uint16",
    "int32": "int32",
    "uint32": "uint32",
    "int64": "int64",
    "uint64": "uint64",
    "float32": "float32",
    "float64": "float64",
}
_INT_BASES = {"byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"}
_FLOAT_BASES = {"float32", "float64"}


def normalize_type_name(name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name`` (the typestore's key).

    A service's request or response type, ``pkg/srv/Name_Request`` / ``_Response``, is a
    message type too (see :func:`service_type_names`).
    """
    parts = name.strip("/").split("/") if isinstance(name, str) else []
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] == "msg":
        return "/".join(parts)
    if len(parts) == 3 and parts[1] == "srv" and parts[2].endswith(("_Request", "_Response")):
        return "/".join(parts)
    raise QuadsafeError(f"message type {name!r}: expected 'pkg/msg/Name' or 'pkg/Name'")


def normalize_service_type(name: str) -> str:
    """``pkg/Name`` or ``pkg/srv/Name`` -> ``pkg/srv/Name``; QuadsafeError naming it otherwise."""
    parts = name.strip("/").split("/") if isinstance(name, str) else []
    if len(parts) == 2:
        parts = [parts[0], "srv", parts[1]]
    if len(parts) != 3 or parts[1] != "srv" or not all(parts):
        raise QuadsafeError(f"service type {name!r}: expected 'pkg/srv/Name' or 'pkg/Name'")
    return "/".join(parts)


def service_type_names(name: str) -> tuple[str, str]:
    """``pkg/srv/Name`` -> (``pkg/srv/Name_Request``, ``pkg/srv/Name_Response``), both known to the typestore.

    QuadsafeError when the service type is unknown (not under msg_defs/third_party/<pkg>/srv).
    """
    srv = normalize_service_type(name)
    request, response = f"{srv}_Request", f"{srv}_Response"
    if request not in typestore().fielddefs or response not in typestore().fielddefs:
        raise QuadsafeError(f"service type {srv!r}: unknown (no .srv file for it under msg_defs/third_party)")
    return request, response


def _srv_types(text: str, name: str) -> dict[str, Any]:
    """The request and response types of one ``.srv`` text, as rosidl builds them.

    rosbags parses ``.msg`` text only: the two halves around the ``---`` line are parsed
    as messages (references to the package's own messages resolve as in a .msg) and then
    named ``pkg/srv/<Name>_Request`` / ``_Response``; an empty half gets rosidl's single
    ``uint8 structure_needs_at_least_one_member`` field, as std_msgs/Empty has, so the
    wire bytes and the RIHS01 hash are Jazzy's.
    """
    from rosbags.interfaces import Nodetype
    from rosbags.typesys import get_types_from_msg

    halves = re.split(r"^---[ \t]*$", text, maxsplit=1, flags=re.MULTILINE)
    if len(halves) != 2:
        raise QuadsafeError(f"service type {name}: its .srv text has no '---' line")
    pkg, _, short = name.split("/")
    out: dict[str, Any] = {}
    for half, suffix in zip(halves, ("_Request", "_Response"), strict=True):
        parsed = get_types_from_msg(half.strip("\n") + "\n", f"{pkg}/msg/{short}{suffix}")
        consts, fields = parsed.pop(f"{pkg}/msg/{short}{suffix}")
        if not fields:
            fields = [("structure_needs_at_least_one_member", (Nodetype.BASE, ("uint8", 0)))]
        out[f"{pkg}/srv/{short}{suffix}"] = (consts, fields)
        out.update(parsed)
    return out


_STORE_LOCK = threading.Lock()


@functools.cache
def typestore() -> Any:
    """The rosbags Typestore for Jazzy with ``quadsafe_msgs`` registered from the .msg files."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    with _STORE_LOCK:
        store = get_typestore(Stores.ROS2_JAZZY)
        defs: dict[str, Any] = {}
        for path in sorted(MSG_DIR.glob("*.msg")):
            defs.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{OUR_PACKAGE}/msg/{path.stem}"))
        # Third-party types the nodes use (msg_defs/third_party/<pkg>/msg): copies of the
        # upstream definitions, so their hashes and wire format are the real package's.
        for path in sorted(THIRD_PARTY_DIR.glob("*/msg/*.msg")):
            name = f"{path.parent.parent.name}/msg/{path.stem}"
            if name not in store.fielddefs:
                defs.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        # Service types (msg_defs/third_party/<pkg>/srv/*.srv: std_srvs, rcl_interfaces'
        # parameter services, crazyflie_interfaces): Jazzy's typestore has no services.
        for path in sorted(THIRD_PARTY_DIR.glob("*/srv/*.srv")):
            defs.update(_srv_types(path.read_text(encoding="utf-8"), f"{path.parent.parent.name}/srv/{path.stem}"))
        store.register(defs)
        return store


def our_type_names() -> list[str]:
    """``quadsafe_msgs/msg/<Name>`` for every .msg file, sorted."""
    return sorted(f"{OUR_PACKAGE}/msg/{p.stem}" for p in MSG_DIR.glob("*.msg"))


def _fielddefs(name: str) -> tuple[list[Any], list[Any]]:
    name = normalize_type_name(name)
    try:
        return typestore().fielddefs[name]
    except KeyError:
        raise QuadsafeError(f"message type {name!r}: unknown (not a Jazzy standard type nor in msg_defs)") from None


def field_names(name: str) -> list[str]:
    """Field names of a type, in .msg order."""
    return [f for f, _ in _fielddefs(name)[1]]


@functools.cache
def type_hash(name: str) -> str:
    """RIHS01 type hash (``RIHS01_<64 hex>``) as in Jazzy's installed type description."""
    name = normalize_type_name(name)
    _fielddefs(name)
    return str(typestore().hash_rihs01(name))


def dds_type_name(name: str) -> str:
    """ROS type ``pkg/msg/Name`` -> DDS type ``pkg::msg::dds_::Name_`` (``pkg/srv/N_Request`` -> ``pkg::srv::dds_::N_Request_``)."""
    pkg, kind, short = normalize_type_name(name).split("/")
    return f"{pkg}::{kind}::dds_::{short}_"


# ---------------------------------------------------------------------------- rosbags path


def serialize(msg: Any, name: str) -> bytes:
    """CDR bytes (4-byte header + XCDR1 LE), exactly what ``rclpy.serialization.serialize_message`` gives.

    ``msg`` may be a rosbags message object or one of our ``idl_class`` instances.
    """
    name = normalize_type_name(name)
    from cyclonedds.idl import IdlStruct

    if isinstance(msg, IdlStruct):
        return _idl_serialize(msg)
    return bytes(typestore().serialize_cdr(msg, name, little_endian=True))


def deserialize(data: bytes | bytearray | memoryview, name: str) -> Any:
    """CDR bytes -> rosbags message object; raises QuadsafeError on malformed data."""
    from rosbags.serde import SerdeError

    name = normalize_type_name(name)
    try:
        return typestore().deserialize_cdr(bytes(data), name)
    except (SerdeError, ValueError, IndexError, TypeError) as exc:
        raise QuadsafeError(f"{name}: cannot deserialise {len(data)} bytes: {exc}") from exc


def _base_value(base: str, value: Any, where: str) -> Any:
    if base == "string" or base == "wstring":
        if not isinstance(value, str):
            raise QuadsafeError(f"{where}: expected a string, got {value!r}")
        return value
    if base == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise QuadsafeError(f"{where}: expected a bool, got {value!r}")
        return bool(value)
    if base in _INT_BASES:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise QuadsafeError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if base in _FLOAT_BASES:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise QuadsafeError(f"{where}: expected a number, got {value!r}")
        return float(value)
    raise QuadsafeError(f"{where}: unsupported base type {base!r}")


def from_dict(name: str, values: Mapping[str, Any] | None = None, *, where: str = "") -> Any:
    """Build a rosbags message from a nested dict (rosidl_runtime_py's dict form); missing fields are zero.

    Unknown field names and wrong value types raise QuadsafeError naming the field.
    """
    from rosbags.interfaces import Nodetype

    name = normalize_type_name(name)
    values = dict(values or {})
    where = where or name
    _, fields = _fielddefs(name)
    known = {f for f, _ in fields}
    for key in values:
        if key not in known:
            raise QuadsafeError(f"{where}.{key}: no such field in {name}")
    kwargs: dict[str, Any] = {}
    for fname, desc in fields:
        here = f"{where}.{fname}"
        kind, spec = desc
        if kind == Nodetype.BASE:
            base = spec[0]
            v = values.get(fname, _zero_base(base))
            kwargs[fname] = _base_value(base, v, here)
        elif kind == Nodetype.NAME:
            v = values.get(fname, {})
            if not isinstance(v, Mapping):
                raise QuadsafeError(f"{here}: expected a mapping for {spec}, got {v!r}")
            kwargs[fname] = from_dict(spec, v, where=here)
        else:
            (sub_kind, sub_spec), length = spec
            default_len = length if kind == Nodetype.ARRAY else 0
            v = values.get(fname)
            if v is None:
                v = [None] * default_len
            if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__"):
                raise QuadsafeError(f"{here}: expected a list, got {v!r}")
            if kind == Nodetype.ARRAY and len(v) != length:
                raise QuadsafeError(f"{here}: expected exactly {length} elements, got {len(v)}")
            if kind == Nodetype.SEQUENCE and length and len(v) > length:
                raise QuadsafeError(f"{here}: at most {length} elements allowed, got {len(v)}")
            if sub_kind == Nodetype.BASE and sub_spec[0] in _NP_DTYPES:
                base = sub_spec[0]
                items = [
                    _base_value(base, _zero_base(base) if x is None else x, f"{here}[{i}]") for i, x in enumerate(v)
                ]
                kwargs[fname] = np.array(items, dtype=_NP_DTYPES[base])
            elif sub_kind == Nodetype.BASE:
                base = sub_spec[0]
                kwargs[fname] = [
                    _base_value(base, _zero_base(base) if x is None else x, f"{here}[{i}]") for i, x in enumerate(v)
                ]
            else:
                kwargs[fname] = [from_dict(sub_spec, x or {}, where=f"{here}[{i}]") for i, x in enumerate(v)]
    return typestore().types[name](**kwargs)


def normalize_fieldname(name: str) -> str:
    """The Python attribute for a .msg field (rosbags appends '_' to Python keywords)."""
    import keyword

    return f"{name}_" if keyword.iskeyword(name) else name


def _zero_base(base: str) -> Any:
    if base in ("string", "wstring"):
        return ""
    if base == "bool":
        return False
    if base in _FLOAT_BASES:
        return 0.0
    return 0


def to_dict(msg: Any) -> Any:
    """A message (rosbags or IdlStruct) -> nested plain dict/list/scalars, fields in .msg order."""
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_dict(x) for x in msg]
    msgtype = getattr(msg, "__msgtype__", None)
    if isinstance(msgtype, str) and not isinstance(msg, type):
        # Fields from the type definition: rosbags classes also list constants and
        # ``__msgtype__`` as dataclass fields.
        return {name: to_dict(getattr(msg, normalize_fieldname(name))) for name in field_names(msgtype)}
    if dataclasses.is_dataclass(msg) and not isinstance(msg, type):
        return {f.name: to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg) if not f.name.startswith("__")}
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


# ---------------------------------------------------------------------------- cyclonedds path


def _idl_base(base: str, str_size: int) -> Any:
    from cyclonedds.idl import types

    t: Any = types  # cyclonedds' type constructors are subscripted at runtime

    mapping: dict[str, Any] = {
        "bool": bool,
        "byte": t.uint8,
        "char": t.uint8,
        "int8": t.int8,
        "uint8": t.uint8,
        "int16": t.int16,
        "uint16": t.uint16,
        "int32": t.int32,
        "uint32": t.uint32,
        "int64": t.int64,
        "uint64": t.uint64,
        "float32": t.float32,
        "float64": t.float64,
    }
    if base == "string":
        return t.bounded_str[str_size] if str_size else str
    if base not in mapping:
        raise QuadsafeError(f"base type {base!r} has no DDS mapping")
    return mapping[base]


_IDL_LOCK = threading.RLock()
_IDL_CACHE: dict[str, type] = {}


def idl_class(name: str) -> type:
    """The Cyclone DDS IdlStruct class for a ROS message type (cached; nested types built recursively).

    Typename ``<pkg>::msg::dds_::<Name>_``, final extensibility (XCDR1), no keys, fields in
    ``.msg`` order, every field defaulted to zero so ``cls()`` is a zero message; the
    .msg constants are class attributes (``TrackingStatus.ARMED``), as in rclpy.
    """
    name = normalize_type_name(name)
    with _IDL_LOCK:
        if name not in _IDL_CACHE:
            _IDL_CACHE[name] = _build_idl_class(name)
        return _IDL_CACHE[name]


def idl_service_wire_class(name: str) -> type:
    """The DDS topic type of a service request/reply as rmw_cyclonedds sends it (cached).

    ``pkg/srv/N_Request`` -> struct ``pkg::srv::dds_::N_Request_`` { uint64 client guid;
    int64 sequence number; the request's fields }: rmw_cyclonedds's ``cdds_request_header_t``
    ahead of the message (ros2-wire-facts.md). Only the topic's type: the samples are
    written and read as raw CDR (``transport/backends/dds_services.py``), and the user sees
    :func:`idl_class`'s plain request/response classes.
    """
    name = normalize_type_name(name)
    if name.split("/")[1] != "srv":
        raise QuadsafeError(f"{name}: not a service request or response type")
    key = f"{name}#wire"
    with _IDL_LOCK:
        if key not in _IDL_CACHE:
            _IDL_CACHE[key] = _build_idl_class(name, rmw_header=True)
        return _IDL_CACHE[key]


def _build_idl_class(name: str, *, rmw_header: bool = False) -> type:
    from cyclonedds.idl import IdlMeta, IdlStruct, types
    from rosbags.interfaces import Nodetype

    t: Any = types  # cyclonedds' type constructors are subscripted at runtime

    constants, fields = _fielddefs(name)
    pkg, kind, short = name.split("/")
    clsname = f"{pkg}__{kind}__{short}{'__wire' if rmw_header else ''}"
    ns: Any = IdlMeta.__prepare__(clsname, (IdlStruct,), typename=dds_type_name(name))
    ns["__module__"] = __name__
    ns["__qualname__"] = clsname
    ns["__idl_annotations__"]["extensibility"] = "final"
    ns["__msgtype__"] = name
    if rmw_header:
        for hname, htype in (("rmw_client_guid", t.uint64), ("rmw_sequence_number", t.int64)):
            ns["__annotations__"][hname] = htype
            ns[hname] = dataclasses.field(default=0)
    for fname, desc in fields:
        kind, spec = desc
        factory: Callable[[], Any]
        if kind == Nodetype.BASE:
            base, str_size = spec
            ftype = _idl_base(base, str_size)
            zero = _zero_base(base)
            factory = functools.partial(_const, zero)
        elif kind == Nodetype.NAME:
            ftype = idl_class(spec)
            factory = ftype
        else:
            (sub_kind, sub_spec), length = spec
            if sub_kind == Nodetype.BASE:
                sub = _idl_base(*sub_spec)
                sub_zero = _zero_base(sub_spec[0])
                elem: Callable[[], Any] = functools.partial(_const, sub_zero)
            else:
                sub = idl_class(sub_spec)
                elem = sub
            if kind == Nodetype.ARRAY:
                ftype = t.array[sub, length]
                factory = functools.partial(_array_of, elem, length)
            else:
                ftype = t.sequence[sub, length] if length else t.sequence[sub]
                factory = list
        ns["__annotations__"][fname] = ftype
        ns[fname] = dataclasses.field(default_factory=factory)
    for cname, _ctype, cvalue in constants:
        # Plain (unannotated) class attributes: neither a dataclass field nor an IDL member.
        ns[cname] = cvalue
    cls: Any = IdlMeta(clsname, (IdlStruct,), ns)
    return dataclasses.dataclass(cls)  # type: ignore[no-any-return]


def _const(value: Any) -> Any:
    return value


def _array_of(elem: Callable[[], Any], length: int) -> list[Any]:
    return [elem() for _ in range(length)]


def _idl_serialize(msg: Any) -> bytes:
    from cyclonedds.idl._support import Endianness

    return bytes(msg.serialize(endianness=Endianness.Little, use_version_2=False))


def idl_deserialize(data: bytes | bytearray | memoryview, name: str) -> Any:
    """CDR bytes (with header) -> an ``idl_class(name)`` instance; QuadsafeError on malformed data."""
    cls: Any = idl_class(name)
    try:
        return cls.deserialize(bytes(data), has_header=True)
    except Exception as exc:  # cyclonedds raises struct.error, IndexError, UnicodeDecodeError...
        raise QuadsafeError(f"{normalize_type_name(name)}: cannot deserialise {len(data)} bytes: {exc}") from exc


def idl_from_dict(name: str, values: Mapping[str, Any] | None = None, *, where: str = "") -> Any:
    """Build an ``idl_class(name)`` instance from a nested dict; missing fields are zero.

    Same checks as :func:`from_dict` (unknown fields, wrong types, array lengths), but
    constructs the Cyclone classes directly, so both paths are tested independently.
    """
    from rosbags.interfaces import Nodetype

    name = normalize_type_name(name)
    values = dict(values or {})
    where = where or name
    _, fields = _fielddefs(name)
    cls = idl_class(name)
    known = {f for f, _ in fields}
    for key in values:
        if key not in known:
            raise QuadsafeError(f"{where}.{key}: no such field in {name}")
    kwargs: dict[str, Any] = {}
    for fname, (kind, spec) in fields:
        if fname not in values:
            continue  # the dataclass default is the zero value
        here = f"{where}.{fname}"
        v = values[fname]
        if kind == Nodetype.BASE:
            kwargs[fname] = _base_value(spec[0], v, here)
        elif kind == Nodetype.NAME:
            if not isinstance(v, Mapping):
                raise QuadsafeError(f"{here}: expected a mapping for {spec}, got {v!r}")
            kwargs[fname] = idl_from_dict(spec, v, where=here)
        else:
            (sub_kind, sub_spec), length = spec
            if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__"):
                raise QuadsafeError(f"{here}: expected a list, got {v!r}")
            if kind == Nodetype.ARRAY and len(v) != length:
                raise QuadsafeError(f"{here}: expected exactly {length} elements, got {len(v)}")
            if kind == Nodetype.SEQUENCE and length and len(v) > length:
                raise QuadsafeError(f"{here}: at most {length} elements allowed, got {len(v)}")
            if sub_kind == Nodetype.BASE:
                kwargs[fname] = [_base_value(sub_spec[0], x, f"{here}[{i}]") for i, x in enumerate(v)]
            else:
                kwargs[fname] = [idl_from_dict(sub_spec, x, where=f"{here}[{i}]") for i, x in enumerate(v)]
    return cls(**kwargs)


def idl_from_rosbags(msg: Any, name: str) -> Any:
    """rosbags message -> IdlStruct instance (through the wire bytes, which both sides agree on)."""
    return idl_deserialize(serialize(msg, name), name)
