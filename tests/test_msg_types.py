"""Message types from the .msg files, checked against bytes and hashes made by real ROS 2 Jazzy.

The golden data (tests/data/ros2_golden, see its README) was produced by real rclpy:
``serialize_message`` bytes, the values as rosidl_runtime_py dicts, and the RIHS01 hashes
from Jazzy's installed type descriptions. Both of our serialisation paths (the rosbags
typestore and the Cyclone DDS IdlStruct classes) must reproduce every file byte for byte.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from dds_helpers import GOLDEN_DIR
from hypothesis import given, settings
from hypothesis import strategies as st

from msg_defs import MSG_DIR, PACKAGE_DIR
from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.messages import types

INDEX = json.loads((GOLDEN_DIR / "index.json").read_text())
GOLDEN_FILES = sorted((GOLDEN_DIR / "cdr").glob("*.cdr"))
OUR_TYPES = types.our_type_names()


def type_of(path: Path) -> str:
    pkg, _, name = path.stem.split("__")
    return f"{pkg}/msg/{name}"


def _yaml_floats(value: Any) -> Any:
    """rosidl's YAML prints non-finite floats bare (``nan``, ``inf``), which YAML reads as strings."""
    if isinstance(value, dict):
        return {k: _yaml_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_yaml_floats(v) for v in value]
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    return value


def golden_values(path: Path) -> dict:
    return _yaml_floats(yaml.safe_load(path.with_suffix(".yaml").read_text()))


def assert_values_equal(ours: object, theirs: object, where: str = "") -> None:
    """Values equal, float32 fields compared at float32 precision (rosidl prints them rounded)."""
    if isinstance(theirs, dict):
        assert isinstance(ours, dict) and list(ours) == list(theirs), where
        for k in theirs:
            assert_values_equal(ours[k], theirs[k], f"{where}.{k}")
    elif isinstance(theirs, list):
        assert isinstance(ours, list) and len(ours) == len(theirs), where
        for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            assert_values_equal(a, b, f"{where}[{i}]")
    elif isinstance(theirs, float):
        assert isinstance(ours, float), where
        assert ours == theirs or np.float32(ours) == np.float32(theirs), (where, ours, theirs)
    else:
        assert ours == theirs and type(ours) is type(theirs), (where, ours, theirs)


SHARED_GOLDEN = Path("/work/shared/ros2-golden")


@pytest.mark.skipif(not SHARED_GOLDEN.is_dir(), reason="the shared ground-truth directory is not on this machine")
def test_vendored_golden_data_is_identical_to_the_shared_copy() -> None:
    for src in sorted((SHARED_GOLDEN / "cdr").iterdir()) + [SHARED_GOLDEN / "index.json"]:
        dst = GOLDEN_DIR / src.relative_to(SHARED_GOLDEN)
        assert dst.read_bytes() == src.read_bytes(), dst


def test_the_golden_set_is_complete() -> None:
    """Every message listed in index.json has its bytes, and nothing is left unchecked."""
    assert {type_of(p) for p in GOLDEN_FILES} == set(INDEX["messages"])
    for name, info in INDEX["messages"].items():
        assert (GOLDEN_DIR / "cdr" / f"{info['file']}.cdr").stat().st_size == info["bytes"], name


@pytest.mark.parametrize("path", GOLDEN_FILES, ids=lambda p: p.stem)
def test_rosbags_path_reproduces_rclpy_bytes(path: Path) -> None:
    """Golden bytes -> message -> bytes, and yaml values -> message -> bytes, both identical."""
    name = type_of(path)
    raw = path.read_bytes()
    assert raw[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation, as rclpy writes
    msg = types.deserialize(raw, name)
    assert types.serialize(msg, name) == raw
    rebuilt = types.from_dict(name, golden_values(path))
    assert types.serialize(rebuilt, name) == raw
    assert_values_equal(types.to_dict(msg), golden_values(path))


@pytest.mark.parametrize("path", GOLDEN_FILES, ids=lambda p: p.stem)
def test_cyclonedds_path_reproduces_rclpy_bytes(path: Path) -> None:
    """The IdlStruct classes (what the DDS backend puts on the wire) give the same bytes."""
    name = type_of(path)
    raw = path.read_bytes()
    msg = types.idl_deserialize(raw, name)
    assert isinstance(msg, types.idl_class(name))
    assert types.serialize(msg, name) == raw
    built = types.idl_from_dict(name, golden_values(path))
    assert types.serialize(built, name) == raw
    assert_values_equal(types.to_dict(built), golden_values(path))


@pytest.mark.parametrize("name", sorted(INDEX["type_hashes"]))
def test_type_hashes_match_jazzy(name: str) -> None:
    assert types.type_hash(name) == INDEX["type_hashes"][name]


@pytest.mark.parametrize("name", sorted(INDEX["messages"]) + OUR_TYPES)
def test_idl_class_has_the_ros_dds_shape(name: str) -> None:
    """Typename <pkg>::msg::dds_::<Name>_, final, keyless, fields in .msg order."""
    cls = types.idl_class(name)
    pkg, _, short = name.split("/")
    assert cls.__idl_typename__ == f"{pkg}::msg::dds_::{short}_"
    assert cls.__idl_annotations__.get("extensibility") == "final"
    assert list(cls.__annotations__) == types.field_names(name)
    assert "keylist" not in cls.__idl_annotations__
    zero = cls()
    assert types.serialize(zero, name) == types.serialize(types.from_dict(name, {}), name)
    cls.__idl__.populate()
    assert cls.__idl__.keyless


def test_our_package_has_the_required_types() -> None:
    assert set(OUR_TYPES) >= {
        f"quadsafe_msgs/msg/{n}" for n in ("SafeTube", "BezierTrajectory", "ThrustTorque", "MotorPwm", "TrackingStatus")
    }


def test_tracking_status_state_constants() -> None:
    cls = types.idl_class("quadsafe_msgs/msg/TrackingStatus")
    assert (cls.WAITING, cls.ARMED, cls.TRACKING, cls.VIOLATION, cls.FAILSAFE) == (0, 1, 2, 3, 4)
    assert types.typestore().types["quadsafe_msgs/msg/TrackingStatus"].FAILSAFE == 4
    from quadsafe_ros.control.supervisor import FlightMode

    for mode in FlightMode:  # every supervisor mode is a constant of the message, same value
        assert getattr(cls, mode.name) == int(mode)
    op = types.idl_class("quadsafe_msgs/msg/OperatorCommand")
    assert (op.GO, op.ABORT, op.EMERGENCY) == (1, 2, 3)


# rosidl_adapter.parser's rules: colcon would reject the package otherwise.
FIELD_NAME = re.compile(r"^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$")
CONSTANT_NAME = re.compile(r"^[A-Z]([A-Z0-9_]?[A-Z0-9]+)*$")
MESSAGE_NAME = re.compile(r"^[A-Z][A-Za-z0-9]*$")


@pytest.mark.parametrize("path", sorted(MSG_DIR.glob("*.msg")), ids=lambda p: p.stem)
def test_msg_files_follow_rosidl_naming_and_document_units(path: Path) -> None:
    assert MESSAGE_NAME.match(path.stem)
    name = f"quadsafe_msgs/msg/{path.stem}"
    consts, fields = types.typestore().fielddefs[name]
    for fname, _ in fields:
        assert FIELD_NAME.match(fname), f"{path.name}: field {fname!r} is not a valid rosidl field name"
    for cname, *_ in consts:
        assert CONSTANT_NAME.match(cname), cname
    text = path.read_text()
    assert text.count("#") >= len(fields) // 2, f"{path.name}: fields need comments with units and frames"
    assert "[" in text and ("frame" in text.lower() or "body" in text.lower())


def test_cmake_lists_every_msg_file_and_the_dependencies() -> None:
    cmake = (PACKAGE_DIR / "CMakeLists.txt").read_text()
    listed = re.findall(r'"msg/([A-Za-z0-9]+\.msg)"', cmake)
    assert sorted(listed) == sorted(p.name for p in MSG_DIR.glob("*.msg"))
    assert "rosidl_generate_interfaces(${PROJECT_NAME}" in cmake
    deps = re.search(r"DEPENDENCIES([^)]*)\)", cmake)
    assert deps is not None
    assert set(deps.group(1).split()) == {"builtin_interfaces", "std_msgs", "geometry_msgs"}
    assert "ament_package()" in cmake


def test_package_xml_is_a_format3_interface_package() -> None:
    root = ET.parse(PACKAGE_DIR / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "quadsafe_msgs"
    assert {e.text for e in root.findall("buildtool_depend")} == {"ament_cmake", "rosidl_default_generators"}
    assert {e.text for e in root.findall("depend")} >= {"builtin_interfaces", "std_msgs", "geometry_msgs"}
    assert root.findtext("exec_depend") == "rosidl_default_runtime"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert root.find("export/build_type") is not None and root.findtext("export/build_type") == "ament_cmake"
    # Every package a .msg file refers to is declared.
    used = set()
    for path in MSG_DIR.glob("*.msg"):
        used |= set(re.findall(r"^([a-z_]+)/[A-Z]", path.read_text(), flags=re.M))
    assert used <= {e.text for e in root.findall("depend")}


def test_type_hashes_are_stable_and_sensitive(tmp_path: Path) -> None:
    """A fresh parse of the same .msg files gives the same hashes; any field change alters them."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    fresh = get_typestore(Stores.ROS2_JAZZY)
    defs = {}
    for p in MSG_DIR.glob("*.msg"):
        defs.update(get_types_from_msg(p.read_text(), f"quadsafe_msgs/msg/{p.stem}"))
    fresh.register(defs)
    for name in OUR_TYPES:
        h = types.type_hash(name)
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", h)
        assert fresh.hash_rihs01(name) == h
    changed = get_typestore(Stores.ROS2_JAZZY)
    text = (MSG_DIR / "ThrustTorque.msg").read_text().replace("float64 thrust", "float32 thrust")
    changed.register(get_types_from_msg(text, "quadsafe_msgs/msg/ThrustTorque"))
    assert changed.hash_rihs01("quadsafe_msgs/msg/ThrustTorque") != types.type_hash("quadsafe_msgs/msg/ThrustTorque")
    assert len({types.type_hash(n) for n in OUR_TYPES}) == len(OUR_TYPES)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
point = st.fixed_dictionaries({"x": finite, "y": finite, "z": finite})
header = st.fixed_dictionaries(
    {
        "stamp": st.fixed_dictionaries({"sec": st.integers(-(2**31), 2**31 - 1), "nanosec": st.integers(0, 2**32 - 1)}),
        "frame_id": st.text(max_size=12),
    }
)


def _examples() -> dict[str, st.SearchStrategy[dict]]:
    return {
        "quadsafe_msgs/msg/SafeTube": st.integers(0, 5).flatmap(
            lambda n: st.fixed_dictionaries(
                {
                    "header": header,
                    "centers": st.lists(point, min_size=n, max_size=n),
                    "half_sizes": st.lists(point, min_size=n, max_size=n),
                    "margin": finite,
                }
            )
        ),
        "quadsafe_msgs/msg/BezierTrajectory": st.fixed_dictionaries(
            {
                "header": header,
                "start_time": st.fixed_dictionaries({"sec": st.integers(0, 2**31 - 1), "nanosec": st.integers(0, 999)}),
                "durations": st.lists(finite, max_size=4),
                "num_segments": st.integers(0, 2**32 - 1),
                "points_per_segment": st.integers(0, 30),
                "dimension": st.sampled_from([3, 4]),
                "control_points": st.lists(finite, max_size=40),
                "kp": finite,
                "kr": finite,
                "l_p": finite,
                "beta": finite,
            }
        ),
        "quadsafe_msgs/msg/ThrustTorque": st.fixed_dictionaries({"header": header, "thrust": finite, "torque": point}),
        "quadsafe_msgs/msg/MotorPwm": st.fixed_dictionaries(
            {
                "header": header,
                "pwm": st.lists(st.integers(0, 65535), min_size=4, max_size=4),
                "saturated": st.booleans(),
            }
        ),
        "quadsafe_msgs/msg/TrackingStatus": st.fixed_dictionaries(
            {
                "header": header,
                "e_p": finite,
                "e_w": finite,
                "bound": finite,
                "state": st.integers(0, 8),
                "detail": st.text(max_size=30),
            }
        ),
        "quadsafe_msgs/msg/OperatorCommand": st.fixed_dictionaries(
            {
                "header": header,
                "command": st.integers(0, 255),
                "nonce": st.integers(0, 2**64 - 1),
                "sender": st.text(max_size=30),
            }
        ),
        "quadsafe_msgs/msg/Heartbeat": st.fixed_dictionaries(
            {
                "header": header,
                "role": st.sampled_from(["sim", "link", "controller", "monitor"]),
                "node": st.text(max_size=30),
                "state": st.integers(0, 255),
                "sequence": st.integers(0, 2**32 - 1),
            }
        ),
    }


@pytest.mark.parametrize("name", OUR_TYPES)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_our_types_round_trip_identically_on_both_paths(name: str, data: st.DataObject) -> None:
    values = data.draw(_examples()[name])
    a = types.serialize(types.from_dict(name, values), name)
    b = types.serialize(types.idl_from_dict(name, values), name)
    assert a == b
    back = types.to_dict(types.deserialize(a, name))
    again = types.to_dict(types.idl_deserialize(a, name))
    assert back == again
    for key, value in values.items():
        assert back[key] == value


def test_bad_values_name_the_field() -> None:
    with pytest.raises(QuadsafeError, match=r"MotorPwm\.pwm: expected exactly 4"):
        types.from_dict("quadsafe_msgs/msg/MotorPwm", {"pwm": [1, 2, 3]})
    with pytest.raises(QuadsafeError, match=r"ThrustTorque\.torque\.x: expected a number"):
        types.idl_from_dict("quadsafe_msgs/msg/ThrustTorque", {"torque": {"x": "1"}})
    with pytest.raises(QuadsafeError, match=r"SafeTube\.radius: no such field"):
        types.from_dict("quadsafe_msgs/msg/SafeTube", {"radius": 1.0})
    with pytest.raises(QuadsafeError, match="unknown"):
        types.type_hash("quadsafe_msgs/msg/NoSuchType")


@pytest.mark.parametrize("path", GOLDEN_FILES, ids=lambda p: p.stem)
def test_truncated_bytes_are_rejected_not_misread(path: Path) -> None:
    """Every truncation of a golden message fails with a QuadsafeError on both paths."""
    name = type_of(path)
    raw = path.read_bytes()
    for cut in sorted({4, 5, len(raw) // 2, len(raw) - 8}):
        for decode in (types.deserialize, types.idl_deserialize):
            with pytest.raises(QuadsafeError, match=re.escape(name)):
                decode(raw[:cut], name)


def test_nan_round_trips_as_nan() -> None:
    """Serialisation keeps non-finite values (the transport, not the codec, drops them)."""
    name = "quadsafe_msgs/msg/ThrustTorque"
    raw = types.serialize(types.idl_from_dict(name, {"thrust": math.nan}), name)
    assert math.isnan(types.deserialize(raw, name).thrust)


# Third-party types (msg_defs/third_party): our copies of the upstream definitions.
CRAZYSWARM2_DIR = GOLDEN_DIR / "crazyswarm2"
CRAZYSWARM2 = json.loads((CRAZYSWARM2_DIR / "index.json").read_text())
THIRD_PARTY_GOLDEN = sorted(CRAZYSWARM2_DIR.glob("*.cdr"))


@pytest.mark.skipif(not SHARED_GOLDEN.is_dir(), reason="the shared ground-truth directory is not on this machine")
def test_vendored_crazyswarm2_subset_is_the_shared_copy() -> None:
    shared = SHARED_GOLDEN / "crazyswarm2"
    full = json.loads((shared / "index.json").read_text())
    for path in THIRD_PARTY_GOLDEN:
        for suffix in (".cdr", ".yaml"):
            assert path.with_suffix(suffix).read_bytes() == (shared / path.with_suffix(suffix).name).read_bytes()
    for name, h in CRAZYSWARM2["type_hashes"].items():
        assert full["type_hashes"][name] == h
    for name, info in CRAZYSWARM2["messages"].items():
        assert full["messages"][name] == info
        # Our .msg copy has the upstream fields, line for line (comments aside).
        pkg, _, short = name.split("/")
        ours = (MSG_DIR.parent.parent / "third_party" / pkg / "msg" / f"{short}.msg").read_text()
        theirs = (shared / "definitions" / pkg / "msg" / f"{short}.msg").read_text()

        def fields(text: str) -> list[str]:
            return [ln.split("#")[0].strip() for ln in text.splitlines() if ln.split("#")[0].strip()]

        assert fields(ours) == fields(theirs)


@pytest.mark.parametrize("path", THIRD_PARTY_GOLDEN, ids=lambda p: p.stem)
def test_third_party_types_reproduce_rclpy_bytes_and_hash(path: Path) -> None:
    """crazyflie_interfaces/FullState (Crazyswarm2's cmd_full_state) and motion_capture_tracking's
    NamedPoseArray (with a position-only body's NaN orientation): both paths give rclpy's bytes,
    and the RIHS01 hash is the one Jazzy installs (what USER_DATA and the bag metadata carry)."""
    name = type_of(path)
    raw = path.read_bytes()
    assert len(raw) == CRAZYSWARM2["messages"][name]["bytes"]
    assert types.serialize(types.deserialize(raw, name), name) == raw
    assert types.serialize(types.from_dict(name, golden_values(path)), name) == raw
    assert types.serialize(types.idl_deserialize(raw, name), name) == raw
    assert types.serialize(types.idl_from_dict(name, golden_values(path)), name) == raw
    assert types.type_hash(name) == CRAZYSWARM2["type_hashes"][name]
    cls = types.idl_class(name)
    pkg, _, short = name.split("/")
    assert cls.__idl_typename__ == f"{pkg}::msg::dds_::{short}_"
