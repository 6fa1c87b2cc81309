"""The reach-avoid verdict of a recorded flight (sil_summary) and ``quadsafe report`` on bags.

No DDS here: the summary is checked on flight logs built in the test, and the report
on bags written with BagWriter from messages built by the same converters the nodes
publish with (transport.messages), so the bag layout is the nodes' own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.cli import main as cli_main
from quadsafe_ros.cli.report import load_flight
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.transport import messages
from quadsafe_ros.transport.bags import BagWriter
from quadsafe_ros.transport.messages.types import from_dict, normalize_type_name, serialize, typestore
from quadsafe_ros.validation.flight_verdict import FlightLog, Mission, box_distances, format_summary, summarize

LAB = load_scenario("lab")
BOUNDS = uniform_bounds(
    LAB.vehicle, ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001), 0.5468, 0.6124, LAB.limits.a_max, LAB.initial_set
)
# Around the pillar [-0.2, 0] x [-0.2, 0]: along y = -0.5, then up x = 0.5 into the target.
CORNERS = [(-0.5, -0.5, 1.0), (0.5, -0.5, 1.0), (0.5, 0.5, 1.2)]
TRAJ = PiecewiseBezier(
    np.array([[CORNERS[0]] * 5 + [CORNERS[1]] * 5, [CORNERS[1]] * 5 + [CORNERS[2]] * 5], dtype=float), [4.0, 4.0]
)
RATE = 100.0
ARM_S = 0.5  # hover before tracking
HOLD_S = 1.0  # after T


# ----------------------------------------------------------------------------- a synthetic flight


def flight(
    error: Callable[[np.ndarray], np.ndarray] | None = None,
    *,
    failsafe_at: float | None = None,
    end: tuple[float, float, float] | None = None,
) -> dict[str, Any]:
    """Arrays of a flight along TRAJ: hover ARM_S at the start, track, hold HOLD_S, then the shutdown stop.

    ``error(tt)`` (tt: trajectory times, (N,)) -> position error (N, 3) added to p_d;
    default a 2 mm wobble. ``failsafe_at``: the controller reports FAILSAFE from that
    trajectory time on. ``end``: override the final position (the vehicle elsewhere).
    """
    t = np.arange(0.0, ARM_S + TRAJ.duration + HOLD_S + 1e-9, 1.0 / RATE)
    tt = np.where(t >= ARM_S, t - ARM_S, -1.0)
    pd = TRAJ.flat_output(np.clip(tt, 0.0, TRAJ.duration)).p
    err = error(np.maximum(tt, 0.0)) if error else 0.002 * np.sin(np.maximum(tt, 0.0))[:, None] * np.array([1, 0, 0])
    p = pd + err
    if end is not None:
        p[-1] = end
    speed = np.r_[np.linalg.norm(np.diff(p, axis=0), axis=1) * RATE, 0.0]
    state = np.where(tt >= 0.0, int(FlightMode.TRACKING), int(FlightMode.ARMED))
    detail = ["tracking"] * len(t)
    if failsafe_at is not None:
        fs = tt >= failsafe_at
        state = np.where(fs, int(FlightMode.FAILSAFE), state)
        detail = ["stale pose" if f else d for f, d in zip(fs, detail, strict=True)]
    e_p = np.linalg.norm(err, axis=1)
    pwm = np.full((len(t), 4), 39000, dtype=np.int64) + (np.arange(len(t)) % 7)[:, None]
    # The controller's stop at shutdown: one more status (FAILSAFE "shutdown") and PWM all 0.
    return {
        "t": t,
        "tt": tt,
        "p": p,
        "speed": speed,
        "e_p": e_p,
        "e_v": 0.5 * e_p,
        "bound": np.full(len(t), BOUNDS.L_p),
        "state": state,
        "c_t": np.r_[t, t[-1]],
        "c_state": np.r_[state, int(FlightMode.FAILSAFE)],
        "c_tt": np.r_[tt, tt[-1]],
        "c_detail": [*detail, "shutdown: motors stopped"],
        "pwm": np.vstack([pwm, np.zeros((1, 4), dtype=np.int64)]),
    }


def as_log(f: dict[str, Any], **overrides: Any) -> FlightLog:
    n = len(f["t"])
    fields: dict[str, Any] = {
        "odom_t": f["t"],
        "position": f["p"],
        "speed": f["speed"],
        "monitor_t": f["t"],
        "monitor_state": f["state"],
        "e_p": f["e_p"],
        "e_v": f["e_v"],
        "l_p": np.full(n, BOUNDS.L_p),
        "l_v": np.full(n, BOUNDS.L_v),
        "bound": f["bound"],
        "monitor_tt": f["tt"],
        "controller_t": f["c_t"],
        "controller_state": f["c_state"],
        "controller_tt": f["c_tt"],
        "controller_detail": tuple(f["c_detail"]),
        "pwm_t": f["c_t"],
        "pwm": f["pwm"],
        "pwm_saturated": np.zeros(n + 1, dtype=bool),
        "counts": {"/cf1/odom": n},
        "wall_duration": 2.0,
    }
    fields.update(overrides)
    return FlightLog(**fields)


MISSION = Mission(
    target=LAB.target,
    obstacles=LAB.obstacles,
    duration=TRAJ.duration,
    L_p=BOUNDS.L_p,
    L_v=BOUNDS.L_v,
    domain=LAB.domain,
    margin=BOUNDS.L_p,
    name="lab",
)


# ----------------------------------------------------------------------------- geometry


coord = st.floats(-3.0, 3.0, allow_nan=False)
points = st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=20)
boxes = st.lists(
    st.tuples(st.tuples(coord, coord, coord), st.tuples(*[st.floats(0.0, 2.0)] * 3)).map(
        lambda b: Box(b[0], tuple(np.add(b[0], b[1])))  # type: ignore[arg-type]
    ),
    min_size=1,
    max_size=5,
)


@given(points, boxes)
def test_box_distance_is_the_distance_to_the_nearest_point_of_the_box(pts: list[Any], bxs: list[Box]) -> None:
    p = np.array(pts, dtype=float)
    d = box_distances(p, bxs)
    assert d.shape == (len(p), len(bxs))
    for k, b in enumerate(bxs):
        nearest = np.clip(p, b.lo, b.hi)  # the closest point of a box, axis by axis
        np.testing.assert_allclose(d[:, k], np.linalg.norm(p - nearest, axis=1), rtol=1e-12, atol=1e-12)
        assert np.array_equal(d[:, k] == 0.0, b.contains(p))
        # ... and no point of the box is nearer (a few random points of it).
        inner = b.lo + np.random.default_rng(k).random((16, 3)) * (b.hi - b.lo)
        assert np.all(d[:, k][:, None] <= np.linalg.norm(p[:, None] - inner[None], axis=2) + 1e-12)


@given(points, boxes, st.tuples(coord, coord, coord))
def test_box_distance_is_translation_invariant(pts: list[Any], bxs: list[Box], shift: tuple[float, ...]) -> None:
    s = np.array(shift)
    moved = [Box(tuple(b.lo + s), tuple(b.hi + s)) for b in bxs]  # type: ignore[arg-type]
    np.testing.assert_allclose(box_distances(np.array(pts) + s, moved), box_distances(pts, bxs), atol=1e-9)


# ----------------------------------------------------------------------------- the verdict


def test_a_good_flight_reaches_the_target_within_the_bounds() -> None:
    f = flight()
    s = summarize(as_log(f), MISSION)
    assert s.ok, s.problems
    assert s.reached and s.tracked and s.completed and s.failsafe is None
    tracking = f["tt"] >= 0
    assert s.max_e_p == pytest.approx(f["e_p"][tracking].max())
    assert s.ratio_p == pytest.approx(f["e_p"][tracking].max() / BOUNDS.L_p)
    assert s.tracked_samples == int(tracking.sum())
    # The nearest approach to the pillar, computed independently from the flown points.
    pillar = LAB.obstacles[0]
    assert s.min_obstacle_distance == pytest.approx(
        np.min(np.linalg.norm(f["p"] - np.clip(f["p"], pillar.lo, pillar.hi), axis=1))
    )
    # The final stop at shutdown (all motors 0) is not part of the flight's PWM range.
    assert s.pwm_min is not None and s.pwm_min.min() >= 39000 and s.pwm_commands == len(f["t"])
    assert s.speedup == pytest.approx(s.sim_duration / 2.0)
    assert s.odom_period == pytest.approx(1.0 / RATE) and s.odom_max_gap == pytest.approx(1.0 / RATE)
    text = format_summary(s)
    assert "mission lab: OK" in text and f"(ratio {s.ratio_p:.3f})" in text


def test_an_error_beyond_L_p_fails_even_if_the_target_is_reached() -> None:
    spike = BOUNDS.L_p * 1.2
    s = summarize(as_log(flight(lambda tt: np.where((tt > 3) & (tt < 3.05), spike, 0.0)[:, None] * [0, 0, 1])), MISSION)
    assert s.reached and not s.ok
    assert s.max_e_p == pytest.approx(spike)
    assert any("L_p" in p for p in s.problems)


def test_a_monitor_violation_is_a_failure() -> None:
    f = flight()
    state = f["state"].copy()
    state[300] = int(FlightMode.VIOLATION)
    s = summarize(as_log(f, monitor_state=state), MISSION)
    assert s.monitor_violations == 1 and not s.ok


@pytest.mark.parametrize(
    ("end", "why"), [((0.0, -0.5, 1.0), "outside"), (None, "moving")], ids=["elsewhere", "not at rest"]
)
def test_the_target_counts_only_at_rest_inside_it(end: tuple[float, float, float] | None, why: str) -> None:
    f = flight(end=end)
    if end is None:
        f["speed"][-1] = 0.2
    s = summarize(as_log(f), MISSION)
    assert not s.reached and any(why in p for p in s.problems)


def test_flying_through_the_pillar_is_a_collision() -> None:
    # The straight line from the start to the target crosses the pillar.
    straight = PiecewiseBezier(np.array([[CORNERS[0]] * 5 + [CORNERS[2]] * 5], dtype=float), [TRAJ.duration])

    def off_course(tt: np.ndarray) -> np.ndarray:
        return straight.flat_output(tt).p - TRAJ.flat_output(tt).p

    s = summarize(as_log(flight(off_course)), MISSION)
    assert s.collided and s.min_obstacle_distance == 0.0 and any("collision" in p for p in s.problems)


def test_a_failsafe_fails_the_mission_but_the_shutdown_stop_does_not() -> None:
    assert summarize(as_log(flight()), MISSION).failsafe is None
    s = summarize(as_log(flight(failsafe_at=5.0)), MISSION)
    assert s.failsafe == "stale pose" and not s.ok


def test_a_lost_state_sample_shows_as_a_gap() -> None:
    f = flight()
    keep = np.ones(len(f["t"]), dtype=bool)
    keep[[400, 401, 402]] = False  # three samples lost in a row: a 40 ms hole
    log = as_log(f, odom_t=f["t"][keep], position=f["p"][keep], speed=f["speed"][keep])
    s = summarize(log, MISSION)
    assert s.odom_max_gap == pytest.approx(4.0 / RATE) and s.odom_period == pytest.approx(1.0 / RATE)
    assert "largest gap 0.040 s" in format_summary(s)


def test_never_tracking_is_a_failure() -> None:
    f = flight()
    never = np.full_like(f["tt"], -1.0)
    s = summarize(as_log(f, monitor_tt=never, controller_tt=np.r_[never, -1.0]), MISSION)
    assert not s.tracked and not s.ok and any("never tracked" in p for p in s.problems)


def test_a_broken_log_is_refused_naming_the_field() -> None:
    f = flight()
    bad = f["e_p"].copy()
    bad[3] = np.nan
    with pytest.raises(ParameterError, match="flight_log.e_p"):
        as_log(f, e_p=bad)
    with pytest.raises(ParameterError, match="flight_log.monitor"):
        as_log(f, e_v=f["e_v"][:-1])
    with pytest.raises(ParameterError, match="flight_log.position"):
        as_log(f, position=f["p"][:, :2])
    with pytest.raises(ParameterError, match="mission.L_p"):
        replace(MISSION, L_p=0.0)


# ----------------------------------------------------------------------------- bags


class _Type:
    """A rosbags message type behaving like a node's message class: ``cls()`` is a zero message."""

    def __init__(self, name: str) -> None:
        self.name = normalize_type_name(name)
        self.cls = typestore().types[self.name]

    def __call__(self) -> Any:
        return from_dict(self.name)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self.cls, attr)  # constants: Marker.CUBE, ...


class Messages:
    """The MessageFactory the messages builders need, on rosbags messages."""

    def message(self, name: str) -> Any:
        return _Type(name)

    def time_msg(self, t: float) -> Any:
        ns = round(t * 1e9)
        return from_dict("builtin_interfaces/msg/Time", {"sec": ns // 10**9, "nanosec": ns % 10**9})


def write_bag(path: Path, f: dict[str, Any], namespaces: tuple[str, ...] = ("/cf1",), trajectory: bool = True) -> Path:
    """A bag as `quadsafe sil` records it: the planner's latched topics, then the flight's streams."""
    m = Messages()
    wall0 = 1_800_000_000 * 10**9
    olo, ohi = LAB.obstacle_bounds()
    tube_lo = np.array([[-0.7, -0.7, 0.8], [0.3, -0.7, 0.8]])
    tube_hi = np.array([[0.7, -0.3, 1.4], [0.7, 0.7, 1.4]])
    with BagWriter(path) as bag:
        for ns in namespaces:
            msgs: list[tuple[str, str, float, Any]] = []
            if trajectory:
                traj = messages.trajectory_msg(m, TRAJ, BOUNDS, stamp=0.0, start_time=0.0, frame_id="world")
                traj.durations = np.asarray(traj.durations, dtype=float)
                traj.control_points = np.asarray(traj.control_points, dtype=float)
                msgs.append(("trajectory", messages.TRAJECTORY, 0.0, traj))
            c, h = 0.5 * (tube_lo + tube_hi), 0.5 * (tube_hi - tube_lo)
            msgs.append(
                (
                    "safe_tube",
                    messages.SAFE_TUBE,
                    0.0,
                    messages.safe_tube_msg(m, c, h, BOUNDS.L_p, stamp=0.0, frame_id="world"),
                )
            )
            markers = messages.plan_markers_msg(
                m,
                stamp=0.0,
                frame_id="world",
                tube_lower=tube_lo,
                tube_upper=tube_hi,
                obstacles_lower=olo,
                obstacles_upper=ohi,
                margin=BOUNDS.L_p,
                target_lower=LAB.target.lo,
                target_upper=LAB.target.hi,
                trajectory_points=TRAJ.sample(10)[1],
                domain_lower=LAB.domain.lo,
                domain_upper=LAB.domain.hi,
            )
            msgs.append(("markers", messages.MARKER_ARRAY, 0.0, markers))
            for k, t in enumerate(f["t"]):
                state = QuadState(f["p"][k][None], np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, 3)))
                odom = messages.odometry_msg(m, t, state, "world", ns.strip("/"))
                odom.twist.twist.linear.x = float(f["speed"][k])
                msgs.append(("odom", messages.ODOM, t, odom))
                msgs.append(
                    (
                        "tracking_status",
                        messages.TRACKING_STATUS,
                        t,
                        messages.tracking_status_msg(
                            m,
                            t,
                            frame_id="world",
                            state=int(f["state"][k]),
                            detail="",
                            trajectory_time=float(f["tt"][k]),
                            e_p=float(f["e_p"][k]),
                            e_v=float(f["e_v"][k]),
                            l_p=BOUNDS.L_p,
                            l_v=BOUNDS.L_v,
                            bound=float(f["bound"][k]),
                        ),
                    )
                )
            for k, t in enumerate(f["c_t"]):
                msgs.append(
                    (
                        "controller_status",
                        messages.TRACKING_STATUS,
                        t,
                        messages.tracking_status_msg(
                            m,
                            t,
                            frame_id="world",
                            state=int(f["c_state"][k]),
                            detail=f["c_detail"][k],
                            trajectory_time=float(f["c_tt"][k]),
                        ),
                    )
                )
                pwm = messages.motor_pwm_msg(m, t, f["pwm"][k], False, ns.strip("/"))
                pwm.pwm = np.asarray(pwm.pwm, dtype=np.uint16)
                msgs.append(("cmd_pwm", messages.MOTOR_PWM, t, pwm))
            conns: dict[str, Any] = {}
            for topic, type_name, t, msg in msgs:
                name = f"{ns}/{topic}"
                if name not in conns:
                    conns[name] = bag.add_topic(name, type_name)
                # Recorded at 4x real time: receive time = start + t / 4.
                bag.write(conns[name], wall0 + int(t / 4 * 1e9), serialize(msg, type_name))
    return path


def test_report_draws_the_figures_and_prints_the_verdict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = flight()
    bag = write_bag(tmp_path / "bag", f)
    code = cli_main(["report", str(bag), "--out", str(tmp_path / "report"), "--scenario", "lab"])
    out = capsys.readouterr().out
    assert code == 0, out
    for name in ("flight_3d.png", "errors.png", "pwm.png"):
        data = (tmp_path / "report" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    expected = summarize(as_log(f), MISSION)
    assert f"(ratio {expected.ratio_p:.3f})" in out and "mission lab: OK" in out
    # Recorded at 4x real time: the receive times say so.
    assert "4.00x real time" in out
    assert "/cf1/cmd_pwm" in out and f"{len(f['c_t'])}" in out


def test_the_bag_alone_gives_the_scenario_obstacles_target_and_domain(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", flight())
    from_markers = load_flight(bag)
    exact = load_flight(bag, scenario=LAB)
    for a, b in zip(from_markers.mission.obstacles, LAB.obstacles, strict=True):
        np.testing.assert_allclose([a.lo, a.hi], [b.lo, b.hi], atol=1e-12)
    np.testing.assert_allclose(
        [from_markers.mission.target.lo, from_markers.mission.target.hi], [LAB.target.lo, LAB.target.hi]
    )
    assert from_markers.mission.domain is not None
    np.testing.assert_allclose(from_markers.mission.domain.lo, LAB.domain.lo)
    s1, s2 = summarize(from_markers.log, from_markers.mission), summarize(exact.log, exact.mission)
    assert s1.min_obstacle_distance == pytest.approx(s2.min_obstacle_distance) and s1.ok and s2.ok
    # What the bag holds of the trajectory and the bounds is what was published.
    assert exact.mission.L_p == BOUNDS.L_p and exact.mission.duration == pytest.approx(TRAJ.duration)
    np.testing.assert_allclose(exact.trajectory.flat_output(3.3).p, TRAJ.flat_output(3.3).p)
    assert exact.start_time == pytest.approx(ARM_S)


def test_report_exits_1_on_a_failed_mission(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "bag", flight(failsafe_at=4.0))
    assert cli_main(["report", str(bag), "--out", str(tmp_path / "r")]) == 1
    assert "failsafe: stale pose" in capsys.readouterr().out


def test_bags_the_report_cannot_read_are_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    no_traj = write_bag(tmp_path / "a", flight(), trajectory=False)
    assert cli_main(["report", str(no_traj), "--out", str(tmp_path / "r")]) == 2
    assert "BezierTrajectory" in capsys.readouterr().err
    two = write_bag(tmp_path / "b", flight(), namespaces=("/cf1", "/cf2"))
    with pytest.raises(QuadsafeError, match="--namespace"):
        load_flight(two)
    assert load_flight(two, namespace="cf2").log.position.shape[0] == len(flight()["t"])
    assert cli_main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "r")]) == 2
