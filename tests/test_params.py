"""ROS command-line arguments, parameter files, names and QoS presets, as ROS 2 Jazzy defines them.

Value typing follows rcl_yaml_param_parser (parse.c, get_value); file layout and node
keys follow its parse_key(); names follow rmw's validators and rcl's expansion; the QoS
presets are compared with ``ros2 topic info -v`` of real rclpy publishers (golden qos/).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from dds_helpers import GOLDEN_DIR
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport import qos
from quadsafe_ros.transport.clock import RosClock, TimerSchedule, seconds_to_stamp, stamp_to_seconds
from quadsafe_ros.transport.guards import DropLog, finite_check, guarded_subscription_callback
from quadsafe_ros.transport.messages.types import idl_class, idl_from_dict
from quadsafe_ros.transport.names import dds_topic_name, fully_qualified_node_name, resolve_topic
from quadsafe_ros.transport.params import (
    ParameterStore,
    load_params_file,
    node_identity,
    node_pattern_matches,
    param_type,
    parse_param_value,
    parse_ros_args,
    parse_scalar,
    remove_ros_args,
)

# ------------------------------------------------------------------ value typing (rcl)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("true", True),
        ("True", True),
        ("yes", True),
        ("on", True),
        ("Y", True),
        ("false", False),
        ("NO", False),
        ("off", False),
        ("n", False),
        ("42", 42),
        ("-7", -7),
        ("+5", 5),
        ("0x1F", 31),
        ("010", 8),
        ("0", 0),
        ("1.5", 1.5),
        ("1e3", 1000.0),
        ("-2.5E-1", -0.25),
        (".5", 0.5),
        ("5.", 5.0),
        ("08", 8.0),
        (".inf", math.inf),
        ("-.Inf", -math.inf),
        ("hello", "hello"),
        ("1_000", "1_000"),
        ("/cf1/pose", "/cf1/pose"),
        ("1.2.3", "1.2.3"),
    ],
)
def test_scalars_are_typed_as_rcl_types_them(text: str, value: object) -> None:
    got = parse_scalar(text)
    assert got == value and type(got) is type(value)


def test_nan_and_quoted_values() -> None:
    assert math.isnan(parse_scalar(".nan"))  # type: ignore[arg-type]
    assert parse_param_value("'42'") == "42"
    assert parse_param_value('"true"') == "true"
    assert parse_param_value("2**63") == "2**63"
    assert parse_param_value("9223372036854775808") == 9.223372036854775808e18  # strtol ERANGE -> strtod


def test_arrays_must_be_homogeneous() -> None:
    assert parse_param_value("[1, 2, 3]") == [1, 2, 3]
    assert parse_param_value("[0.1, 2.0]") == [0.1, 2.0]
    assert parse_param_value("[a, 'b']") == ["a", "b"]
    with pytest.raises(ParameterError, match="one type"):
        parse_param_value("[1, 2.5]")
    with pytest.raises(ParameterError, match="mapping"):
        parse_param_value("{a: 1}")


@given(st.integers(-(2**63), 2**63 - 1))
def test_every_int64_survives_the_command_line(n: int) -> None:
    assert parse_param_value(str(n)) == n


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_every_float_survives_the_command_line(x: float) -> None:
    got = parse_param_value(repr(x))
    assert (got == x and isinstance(got, float)) or (x.is_integer() and "e" not in repr(x) and got == x)


# ------------------------------------------------------------------ argv


def test_ros_args_sections_and_remaining() -> None:
    argv = ["prog", "--scenario", "a.yaml", "--ros-args", "-p", "rate:=100", "-r", "__ns:=/cf1", "--", "tail"]
    ra = parse_ros_args(argv)
    assert ra.remaining == ["prog", "--scenario", "a.yaml", "tail"]
    assert remove_ros_args(argv) == ra.remaining
    assert ra.overrides_for("/cf1/x") == {"rate": (100, "-p rate")}
    assert ra.node_name_and_namespace("x", "") == ("x", "/cf1")


def test_node_and_namespace_remaps() -> None:
    ra = parse_ros_args(["--ros-args", "-r", "__node:=ctl", "-r", "__ns:=cf2", "-r", "other:__ns:=/nope"])
    assert node_identity("controller", "", ra) == ("ctl", "/cf2", "/cf2/ctl")
    ra2 = parse_ros_args(["--ros-args", "-r", "controller:__ns:=/cf3"])
    assert node_identity("controller", "", ra2)[2] == "/cf3/controller"
    assert node_identity("planner", "", ra2)[2] == "/planner"


def test_topic_remaps_are_expanded_in_the_node_namespace() -> None:
    ra = parse_ros_args(["--ros-args", "-r", "pose:=/mocap/cf1/pose", "-r", "~/status:=status_out"])
    assert ra.remap_topic("/cf1/pose", "ctl", "/cf1") == "/mocap/cf1/pose"
    assert ra.remap_topic("/cf1/ctl/status", "ctl", "/cf1") == "/cf1/status_out"
    assert ra.remap_topic("/cf1/odom", "ctl", "/cf1") == "/cf1/odom"


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--ros-args", "-p"], "missing value"),
        (["--ros-args", "-p", "rate=100"], "NAME:=VALUE"),
        (["--ros-args", "--frobnicate"], "unknown ROS argument '--frobnicate'"),
        (["--ros-args", "--log-level", "loud"], "unknown level"),
        (["--ros-args", "-r", "__node:=1abc"], "node name"),
        (["--ros-args", "--params-file", "/nonexistent/p.yaml"], "cannot read"),
    ],
)
def test_bad_ros_args_name_the_argument(argv: list[str], match: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(match)):
        ra = parse_ros_args(argv)
        node_identity("x", "", ra)


def test_ignored_flags_are_accepted() -> None:
    ra = parse_ros_args(["--ros-args", "--disable-rosout-logs", "-e", "/enc", "--log-level", "DEBUG"])
    assert ra.log_level == "debug"


# ------------------------------------------------------------------ params files

PARAMS_YAML = """\
/**:
  ros__parameters:
    use_sim_time: true
    rate: 50
/cf1/controller:
  ros__parameters:
    rate: 100
    gains:
      kp: 0.05
      kv: 0.03
    frame: world
    limits: [1.0, 2.0]
cf1:
  planner:
    ros__parameters:
      alpha: 0.9
/*/monitor:
  ros__parameters:
    tolerance: 0.1
"""


def write(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_params_file_layouts_and_wildcards(tmp_path: Path) -> None:
    path = write(tmp_path, PARAMS_YAML)
    entries = dict(load_params_file(path))
    assert entries["/cf1/controller"]["gains.kp"] == 0.05  # nested maps become dotted names
    assert entries["/cf1/planner"] == {"alpha": 0.9}  # nested node keys form the namespace
    ra = parse_ros_args(["--ros-args", "--params-file", str(path)])
    ctl = ra.overrides_for("/cf1/controller")
    assert {k: v for k, (v, _) in ctl.items()} == {
        "use_sim_time": True,
        "rate": 100,  # the exact node key beats the /** wildcard
        "gains.kp": 0.05,
        "gains.kv": 0.03,
        "frame": "world",
        "limits": [1.0, 2.0],
    }
    assert {k: v for k, (v, _) in ra.overrides_for("/cf2/monitor").items()} == {
        "use_sim_time": True,
        "rate": 50,
        "tolerance": 0.1,
    }
    assert "tolerance" not in ra.overrides_for("/a/b/monitor")  # '*' is exactly one token


def test_later_arguments_override_earlier_ones(tmp_path: Path) -> None:
    a = write(tmp_path, "/**:\n  ros__parameters:\n    rate: 1\n    x: 1.0\n", "a.yaml")
    b = write(tmp_path, "/**:\n  ros__parameters:\n    rate: 2\n", "b.yaml")
    ra = parse_ros_args(["--ros-args", "--params-file", str(a), "-p", "rate:=3", "--params-file", str(b)])
    got = ra.overrides_for("/n")
    assert got["rate"][0] == 2 and got["x"][0] == 1.0
    ra = parse_ros_args(["--ros-args", "--params-file", str(a), "--params-file", str(b), "-p", "rate:=3"])
    assert ra.overrides_for("/n")["rate"] == (3, "-p rate")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("ros__parameters:\n  a: 1\n", "under a node name"),
        ("/n:\n  ros__parameters:\n    a: [1, x]\n", "one type"),
        ("/n:\n  ros__parameters:\n    a:\n", "no value"),
        ("/n: [1, 2]\n", "expected a mapping"),
        ("/n:\n  ros__parameters: 3\n", "must be a mapping"),
        ("/n:\n  ros__parameters:\n    a: [1\n", "invalid YAML"),
        # The walk visits every node as often as aliases repeat it: a billion laughs is refused first.
        (
            "/n:\n  ros__parameters:\n    a: &a0 [x, x, x, x, x, x, x, x, x]\n"
            + "".join(f"    a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]\n" for k in range(1, 9)),
            "expands to more than",
        ),
        ("/n:\n  ros__parameters:\n    a: " + "[" * 10_000 + "]" * 10_000 + "\n", "nested deeper"),
    ],
)
def test_malformed_params_files_are_clear_errors(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(match)):
        load_params_file(write(tmp_path, text))


@pytest.mark.parametrize(
    ("pattern", "fqn", "hit"),
    [
        ("/**", "/a/b/c", True),
        ("/**", "/c", True),
        ("/**/c", "/a/b/c", True),
        ("/**/c", "/c", True),
        ("/*/c", "/a/c", True),
        ("/*/c", "/c", False),
        ("/a/*", "/a/c", True),
        ("/c", "/a/c", False),
        ("/a/c", "/a/c", True),
    ],
)
def test_node_key_patterns(pattern: str, fqn: str, hit: bool) -> None:
    assert node_pattern_matches(pattern, fqn) is hit


# ------------------------------------------------------------------ the store


def test_declared_types_and_overrides() -> None:
    store = ParameterStore("/cf1/ctl", {"rate": (100, "-p rate"), "frame": ("map", "-p frame")})
    assert store.declare("rate", 50, "control rate [Hz]") == 100
    assert store.declare("frame", "world") == "map"
    assert store.declare("kp", 0.05) == 0.05
    assert store.declare("limits", (1.0, 2.0)) == [1.0, 2.0]
    assert store.get("rate") == 100
    assert store.describe()["rate"] == (100, "integer", "control rate [Hz]")
    store.check_unknown()


def test_wrong_type_names_parameter_node_source_and_types() -> None:
    store = ParameterStore("/cf1/ctl", {"kp": (1, "--params-file p.yaml (/cf1/ctl)")})
    with pytest.raises(ParameterError) as err:
        store.declare("kp", 0.05)
    text = str(err.value)
    assert "'kp'" in text and "/cf1/ctl" in text and "p.yaml" in text
    assert "double" in text and "integer" in text and "1.0" in text


def test_unknown_override_is_an_error_naming_it() -> None:
    store = ParameterStore("/cf1/ctl", {"kpp": (0.1, "-p kpp")})
    store.declare("kp", 0.05)
    with pytest.raises(ParameterError, match=r"'kpp' \(-p kpp\).*/cf1/ctl has no such parameter.*kp"):
        store.check_unknown()
    with pytest.raises(ParameterError, match="not declared"):
        store.get("kv")


@pytest.mark.parametrize("default", [None, [], {"a": 1}, [1, "a"], object()])
def test_untypable_defaults_are_rejected(default: object) -> None:
    with pytest.raises(ParameterError, match="'p' of /n"):
        ParameterStore("/n", {}).declare("p", default)


def test_param_type_names() -> None:
    assert [param_type(v) for v in (True, 1, 1.0, "s", [True], [1], [1.0], ["s"])] == [
        "bool",
        "integer",
        "double",
        "string",
        "bool_array",
        "integer_array",
        "double_array",
        "string_array",
    ]


# ------------------------------------------------------------------ names


@pytest.mark.parametrize(
    ("topic", "ns", "expected"),
    [
        ("pose", "/cf1", "/cf1/pose"),
        ("pose", "", "/pose"),
        ("/clock", "/cf1", "/clock"),
        ("~/status", "/cf1", "/cf1/ctl/status"),
        ("~", "/", "/ctl"),
        ("a/b", "cf1", "/cf1/a/b"),
    ],
)
def test_topic_expansion(topic: str, ns: str, expected: str) -> None:
    assert resolve_topic(topic, ns, "ctl") == expected
    assert dds_topic_name(expected) == "rt" + expected


@pytest.mark.parametrize("topic", ["", "a//b", "a/", "1abc", "a/2b", "a b", "~x", "a-b"])
def test_invalid_topics_are_rejected(topic: str) -> None:
    with pytest.raises(ParameterError, match="topic"):
        resolve_topic(topic, "/cf1", "ctl")


def test_node_names() -> None:
    assert fully_qualified_node_name("", "n") == "/n"
    assert fully_qualified_node_name("/a/b", "n") == "/a/b/n"
    for bad_ns in ("/a/", "/a//b", "/1a"):
        with pytest.raises(ParameterError, match="namespace"):
            fully_qualified_node_name(bad_ns, "n")
    for bad in ("", "a/b", "9n", "a-b"):
        with pytest.raises(ParameterError, match="node name"):
            fully_qualified_node_name("/", bad)


# ------------------------------------------------------------------ QoS vs. real publishers


def golden_profile(name: str) -> dict[str, str]:
    text = (GOLDEN_DIR / "qos" / name).read_text()
    fields = dict(re.findall(r"^\s+([A-Za-z ()]+?):\s+(.+)$", text, flags=re.M))
    return fields


@pytest.mark.parametrize(
    ("preset", "file"),
    [
        (qos.DEFAULT, "cf1_odom_default.txt"),
        (qos.SENSOR_DATA, "cf1_pose_sensor_data.txt"),
        (qos.LATCHED, "path_transient_local.txt"),
    ],
)
def test_presets_equal_what_real_rclpy_publishers_offer(preset: qos.QosProfile, file: str) -> None:
    g = golden_profile(file)
    assert g["Reliability"] == preset.reliability.upper()
    assert g["Durability"] == preset.durability.upper()
    assert g["History (Depth)"] == f"KEEP_LAST ({preset.depth})"
    # Everything else stays at ROS's defaults, which our DDS QoS sets explicitly.
    assert g["Lifespan"] == g["Deadline"] == g["Liveliness lease duration"] == "Infinite"
    assert g["Liveliness"] == "AUTOMATIC"


def test_qos_compatibility_rules() -> None:
    assert not qos.SENSOR_DATA.compatible_with(qos.DEFAULT)  # best-effort writer, reliable reader
    assert qos.DEFAULT.compatible_with(qos.SENSOR_DATA)
    assert not qos.DEFAULT.compatible_with(qos.LATCHED)  # volatile writer, transient-local reader
    assert qos.LATCHED.compatible_with(qos.DEFAULT)
    assert qos.DEFAULT.compatible_with(qos.CLOCK)  # a reliable /clock reaches rclpy's best-effort reader
    with pytest.raises(ParameterError, match=r"qos\.depth"):
        qos.QosProfile(depth=0)
    with pytest.raises(ParameterError, match=r"qos\.reliability"):
        qos.QosProfile(reliability="sometimes")  # type: ignore[arg-type]


# ------------------------------------------------------------------ clock and timers


@given(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_stamps_round_trip(sec: int, nanosec: int) -> None:
    t = stamp_to_seconds(sec, nanosec)
    s, n = seconds_to_stamp(t)
    # Exact up to the float64 resolution of t (about 240 ns at today's Unix time).
    assert abs((s * 1_000_000_000 + n) - (sec * 1_000_000_000 + nanosec)) <= 1 + math.ulp(t) * 1e9
    assert 0 <= n < 1_000_000_000


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, 2.0**31, "1", True])
def test_bad_times_are_rejected(bad: object) -> None:
    with pytest.raises(ParameterError, match="time"):
        seconds_to_stamp(bad)  # type: ignore[arg-type]


def test_timer_schedule_fires_per_period_and_skips_missed() -> None:
    s = TimerSchedule(0.5, start_ns=0)
    times = [t * 100_000_000 for t in range(0, 31)]  # 0 .. 3.0 s in 0.1 s steps
    fired = [t for t in times if s.due(t)]
    assert fired == [500_000_000, 1_000_000_000, 1_500_000_000, 2_000_000_000, 2_500_000_000, 3_000_000_000]
    s = TimerSchedule(0.5, start_ns=0)
    assert s.due(1_700_000_000)  # late: fires once...
    assert not s.due(1_800_000_000)
    assert s.due(2_000_000_000)  # ...and stays on the original grid
    assert not s.due(100)  # time went backwards (sim reset): re-armed, not fired
    assert s.due(500_000_100)


def test_sim_clock_waits_for_clock() -> None:
    c = RosClock(use_sim_time=True)
    assert c.now() == 0.0 and not c.timers_can_run()
    c.set_sim_time(42, 7)
    assert c.now_ns() == 42_000_000_007 and c.timers_can_run()
    wall = RosClock(use_sim_time=False)
    assert abs(wall.now() - __import__("time").time()) < 1.0 and wall.timers_can_run()


@pytest.mark.parametrize("period", [0.0, -1.0, math.nan, math.inf])
def test_bad_timer_periods(period: float) -> None:
    with pytest.raises(ParameterError, match="timer period"):
        TimerSchedule(period, 0)


# ------------------------------------------------------------------ finite guard


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def debug(self, m: str) -> None:
        self.lines.append(m)

    info = warning = error = debug


def test_finite_check_finds_the_field() -> None:
    name = "visualization_msgs/msg/MarkerArray"
    msg = idl_from_dict(name, {"markers": [{"pose": {"position": {"x": 1.0}}}, {"points": [{}, {"z": math.inf}]}]})
    assert finite_check(msg) == "markers[1].points[1].z"
    ok = idl_class("nav_msgs/msg/Odometry")()
    assert finite_check(ok) is None
    ok.pose.covariance[7] = math.nan
    assert finite_check(ok) == "pose.covariance[7]"


def test_non_finite_messages_are_dropped_with_a_rate_limited_log() -> None:
    log = _Log()
    drops = DropLog(log, interval_s=60.0)
    got: list[object] = []
    deliver = guarded_subscription_callback("/cf1/pose", got.append, log, drops)
    bad = idl_class("geometry_msgs/msg/PoseStamped")()
    bad.pose.position.y = math.nan
    for _ in range(5):
        deliver(bad)
    good = idl_class("geometry_msgs/msg/PoseStamped")()
    deliver(good)
    assert got == [good]
    assert drops.total == {"/cf1/pose": 5}
    assert len(log.lines) == 1 and "/cf1/pose" in log.lines[0] and "pose.position.y" in log.lines[0]
