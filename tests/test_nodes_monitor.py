"""monitor_node: errors and Lyapunov values against the certified bounds, violations reported loudly.

The MonitorNode runs on a DdsNode in this process, its tracking_status publisher tapped.
States are handed to its odom callback; the controller's status tells it when tracking
started, as over the wire.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from node_harness import (
    LAB,
    LogCapture,
    all_finite,
    in_process_domain,
    lab_bounds,
    line_trajectory,
    make_node,
    spin,
    tap,
)
from node_harness import trajectory_msg as make_trajectory_msg

from monitor_node.node import MonitorNode
from quadsafe_ros.bounds.lyapunov import V1, V2
from quadsafe_ros.control.geometric_controller import geometric_controller
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.transport import messages, qos

pytestmark = [pytest.mark.dds, pytest.mark.timeout(120)]

CURVE = line_trajectory(duration=3.0)
BOUNDS = lab_bounds()


@pytest.fixture
def log(capsys: pytest.CaptureFixture[str]) -> LogCapture:
    return LogCapture(capsys)


@pytest.fixture
def mon(log: LogCapture) -> Iterator[tuple[MonitorNode, Any]]:
    with in_process_domain():
        node = make_node("monitor")
        m = MonitorNode(node)
        out = tap(m, "pub")["pub"]
        yield m, out
        assert all_finite(out.sent)
        node.shutdown()


def odom(m: MonitorNode, t: float, p: Any, v: Any = (0.0, 0.0, 0.0)) -> Any:
    state = QuadState(np.asarray(p, float)[None], np.asarray(v, float)[None], np.eye(3)[None], np.zeros((1, 3)))
    return messages.odometry_msg(m.node, t, state, "world", "cf1")


def status(m: MonitorNode, t: float, mode: FlightMode, tt: float = -1.0, v1: float = 0.0, v2: float = 0.0) -> Any:
    return messages.tracking_status_msg(
        m.node, t, frame_id="world", state=int(mode), detail=mode.name, trajectory_time=tt, v1=v1, v2=v2
    )


def on_curve(t: float) -> np.ndarray:
    return CURVE.flat_output(t).p[0]


def start_tracking(m: MonitorNode, t0: float, offset: Any = (0.0, 0.0, 0.0)) -> None:
    """Trajectory, hover samples, then the controller's first TRACKING status (stamp t0, trajectory time 0)."""
    m.on_trajectory(make_trajectory_msg(m.node, CURVE, BOUNDS))
    for k in range(5):
        m.on_odom(odom(m, t0 - 0.05 + 0.01 * k, on_curve(0.0) + np.asarray(offset)))
    m.on_odom(odom(m, t0, on_curve(0.0) + np.asarray(offset)))
    m.on_controller_status(status(m, t0, FlightMode.TRACKING, 0.0))


def test_without_a_trajectory_it_reports_waiting(mon: tuple[MonitorNode, Any]) -> None:
    m, out = mon
    m.on_odom(odom(m, 100.0, LAB.start))
    assert out.sent[-1].state == FlightMode.WAITING and out.sent[-1].detail == "no trajectory yet"


def test_on_the_trajectory_nothing_is_violated_and_the_bound_decays(mon: tuple[MonitorNode, Any]) -> None:
    m, out = mon
    t0 = 100.0
    start_tracking(m, t0, offset=(0.02, 0.0, 0.0))
    # The errors decay: a state that closes half the initial offset, then exactly on the curve.
    times = np.arange(0.01, 4.0, 0.01)
    for k, tt in enumerate(times):
        frac = 0.5 if k < 100 else 0.0
        m.on_odom(odom(m, t0 + tt, on_curve(tt) + [0.02 * frac, 0.0, 0.0], CURVE.flat_output(tt).v[0]))
    tracking = [s for s in out.sent if s.trajectory_time >= 0.0]
    assert (
        len(tracking) == len(times)
        and all(s.state == FlightMode.TRACKING for s in tracking)
        and m.check.violations == 0
    )
    assert m.initial.value is not None
    x, _ = m.initial.value
    assert x == pytest.approx(0.5 * BOUNDS.gains.kp * 0.02**2, rel=1e-6)  # V1(0) of the 2 cm offset, at rest
    bounds = [s.bound for s in tracking]
    assert bounds[0] >= 0.02  # L(V1(0), V2(0), 0) covers ||e_p(0)||
    assert bounds[0] <= BOUNDS.L_p  # and is inside the uniform bound L_p = L(V1_bar, V2_bar, t_m)
    assert bounds[-1] < bounds[0]  # it decays (alpha_0 > 0)
    assert tracking[0].l_p == BOUNDS.L_p and tracking[0].l_v == BOUNDS.L_v
    assert "trajectory complete" in tracking[-1].detail


def test_errors_match_the_controller_and_lyapunov_functions(mon: tuple[MonitorNode, Any]) -> None:
    m, out = mon
    start_tracking(m, 50.0)
    p, v = on_curve(1.0) + [0.01, -0.02, 0.03], [0.05, 0.0, -0.01]
    m.on_odom(odom(m, 51.0, p, v))
    s = out.sent[-1]
    state = QuadState(np.asarray(p)[None], np.asarray(v)[None], np.eye(3)[None], np.zeros((1, 3)))
    e = geometric_controller(state, CURVE.flat_output(1.0), BOUNDS.gains, BOUNDS.vehicle).errors
    assert s.trajectory_time == pytest.approx(1.0)
    assert s.e_p == pytest.approx(np.linalg.norm(e.e_p[0]))
    assert s.e_v == pytest.approx(np.linalg.norm(e.e_v[0]))
    assert s.e_r == pytest.approx(np.linalg.norm(e.e_R[0])) and s.e_r > 0.0  # R = I is not R_d
    assert s.v1 == pytest.approx(float(V1(e, BOUNDS)[0])) and s.v2 == pytest.approx(float(V2(e, BOUNDS)[0]))


def test_a_violation_is_reported_logged_loudly_and_counted(mon: tuple[MonitorNode, Any], log: LogCapture) -> None:
    m, out = mon
    start_tracking(m, 10.0)
    far = on_curve(0.5) + [BOUNDS.L_p + 0.05, 0.0, 0.0]
    for k in range(3):
        m.on_odom(odom(m, 10.5 + 0.01 * k, far))
    s = out.sent[-1]
    assert s.state == FlightMode.VIOLATION and m.check.violations == 3
    assert f"> L_p = {BOUNDS.L_p:.4f} m (4.58)" in s.detail and "violation #3" in s.detail
    errors = [ln for ln in log.lines("ERROR") if "BOUND VIOLATION" in ln]
    assert len(errors) == 1  # the first sample of the episode (then once per second)
    assert "||e_p|| = " in errors[0] and "> L_p" in errors[0]
    m.on_odom(odom(m, 10.6, on_curve(0.6), CURVE.flat_output(0.6).v[0]))
    assert out.sent[-1].state == FlightMode.TRACKING
    assert any("back within the bounds" in ln for ln in log.lines("WARN"))


def test_the_time_varying_bound_alone_warns_unless_enforced(log: LogCapture) -> None:
    """Safety rests on L_p (the tube's margin): an error within L_p but beyond the
    continuous-time L(t) + slack is a warning by default, a VIOLATION when enforced."""
    for enforce in (False, True):
        with in_process_domain():
            node = make_node("monitor", "-p", f"enforce_time_varying_bound:={str(enforce).lower()}")
            m = MonitorNode(node)
            out = tap(m, "pub")["pub"]
            try:
                start_tracking(m, 10.0)
                off = on_curve(0.5) + [0.5 * BOUNDS.L_p, 0.0, 0.0]  # inside L_p, far beyond L(t) + 1 cm
                m.on_odom(odom(m, 10.5, off, CURVE.flat_output(0.5).v[0]))
                s = out.sent[-1]
                if enforce:
                    assert s.state == FlightMode.VIOLATION and "L(V1(0), V2(0), t)" in s.detail
                else:
                    assert (
                        s.state == FlightMode.TRACKING
                        and m.check.violations == 0
                        and m.check.time_varying_exceedances == 1
                    )
                    assert any("time-varying bound exceeded" in ln and "not enforced" in ln for ln in log.lines("WARN"))
            finally:
                node.shutdown()


def test_velocity_bound_is_checked_too(mon: tuple[MonitorNode, Any]) -> None:
    m, out = mon
    start_tracking(m, 10.0)
    m.on_odom(odom(m, 10.2, on_curve(0.2), CURVE.flat_output(0.2).v[0] + [0.0, BOUNDS.L_v * 1.5, 0.0]))
    assert out.sent[-1].state == FlightMode.VIOLATION and "L_v" in out.sent[-1].detail


def test_no_violation_before_tracking_starts(mon: tuple[MonitorNode, Any]) -> None:
    m, out = mon
    m.on_trajectory(make_trajectory_msg(m.node, CURVE, BOUNDS))
    m.on_controller_status(status(m, 5.0, FlightMode.ARMED))
    m.on_odom(odom(m, 5.0, on_curve(0.0) + [1.0, 0.0, 0.0]))  # far off, but the guarantee starts at arming
    assert out.sent[-1].state == FlightMode.ARMED and m.check.violations == 0


def test_late_arming_news_takes_v0_from_the_sample_at_the_tracking_start(mon: tuple[MonitorNode, Any]) -> None:
    m, _ = mon
    m.on_trajectory(make_trajectory_msg(m.node, CURVE, BOUNDS))
    m.on_odom(odom(m, 20.0, on_curve(0.0) + [0.03, 0.0, 0.0]))  # the arming instant
    m.on_odom(odom(m, 20.01, on_curve(0.01)))
    # The controller's status saying "tracking since 20.0 s" arrives after both samples.
    m.on_controller_status(status(m, 20.01, FlightMode.TRACKING, tt=0.01))
    assert m.tracking_start == pytest.approx(20.0)
    assert m.initial.value[0] == pytest.approx(0.5 * BOUNDS.gains.kp * 0.03**2, rel=1e-6)


def test_invalid_inputs_are_rejected_by_name(mon: tuple[MonitorNode, Any], log: LogCapture) -> None:
    m, out = mon
    bad = make_trajectory_msg(m.node, CURVE, BOUNDS)
    bad.num_segments = 3
    m.on_trajectory(bad)
    msg = odom(m, 1.0, LAB.start)
    msg.pose.pose.orientation.z = 0.3
    m.on_odom(msg)
    m.on_controller_status(status(m, 1.0, FlightMode.WAITING).__class__(state=9))
    errors = log.lines("ERROR")
    assert any("rejected trajectory: trajectory.durations" in ln for ln in errors)
    assert any("rejected odom: odom.pose.pose.orientation" in ln for ln in errors)
    assert any("rejected controller_status: unknown state 9" in ln for ln in errors)
    assert m.trajectory is None and out.sent == []


def test_publishes_tracking_status_over_dds(mon: tuple[MonitorNode, Any]) -> None:
    m, _ = mon
    probe = make_node("probe")
    try:
        got: list[Any] = []
        probe.create_subscription(messages.TRACKING_STATUS, "tracking_status", got.append, qos.DEFAULT)
        pub = probe.create_publisher(messages.ODOM, "odom", qos.DEFAULT)

        def delivered() -> bool:
            pub.publish(odom(m, probe.now(), LAB.start))
            return bool(got)

        assert spin([m.node, probe], delivered, timeout=10)
        assert got[-1].state == FlightMode.WAITING
    finally:
        probe.shutdown()
