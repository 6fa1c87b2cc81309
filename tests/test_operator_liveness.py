"""Operator control and liveness in the core (issue 12): go / abort / emergency, AbortPlan, heartbeats, the wall watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.abort import LANDING_SPEED, AbortPlan
from quadsafe_ros.control.liveness import (
    LIVENESS_RULES,
    Reaction,
    Role,
    SilenceWatch,
    reaction,
    wall_timeout,
)
from quadsafe_ros.control.supervisor import FLYING, FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.errors import ParameterError


def ready(config: SupervisorParams | None = None) -> Supervisor:
    s = Supervisor(config or SupervisorParams(pose_timeout_s=0.1, arm_hold_s=0.0))
    s.on_trajectory(0.0)
    s.on_pose(0.0)
    assert s.tick(0.0) == FlightMode.READY
    return s


def tracking() -> Supervisor:
    s = ready()
    assert s.on_go(0.0).success
    s.on_gate(0.0, True)
    assert s.mode == FlightMode.TRACKING
    return s


def test_abort_while_flying_hovers_then_lands_and_latches() -> None:
    s = tracking()
    reply = s.on_abort(1.0)
    assert reply.success and s.mode == FlightMode.ABORTING and s.abort_start == 1.0
    assert s.trajectory_time(1.1) is None  # no longer tracking
    assert not s.on_go(1.2).success  # a go cannot resume a landing
    s.on_violation(1.3, "forged or real, while landing")
    assert s.mode == FlightMode.ABORTING  # the landing goes on
    s.on_pose(1.4)
    s.tick(1.4)
    s.on_landed(1.5)
    assert s.mode == FlightMode.LANDED
    s.tick(10.0)  # no pose for long: landed is latched, no failsafe
    assert s.mode == FlightMode.LANDED and not s.on_go(10.0).success


def test_abort_before_take_off_disarms() -> None:
    s = ready()
    assert s.on_abort(0.0).success and s.mode == FlightMode.WAITING
    s.on_pose(0.05)
    assert s.tick(0.05) == FlightMode.WAITING  # the plan is gone: a new one is needed


def test_stale_pose_while_aborting_is_the_failsafe() -> None:
    s = tracking()
    s.on_abort(0.05)
    assert s.tick(0.5) == FlightMode.FAILSAFE


@pytest.mark.parametrize("mode", ["waiting", "ready", "tracking", "aborting", "failsafe"])
def test_emergency_from_any_state_is_motors_off_and_latched(mode: str) -> None:
    s = Supervisor()
    if mode != "waiting":
        s = ready()
    if mode in ("tracking", "aborting", "failsafe"):
        s = tracking()
    if mode == "aborting":
        s.on_abort(0.0)
    if mode == "failsafe":
        s.trigger_failsafe(0.0, "test")
    assert s.on_emergency(0.5).success and s.mode == FlightMode.EMERGENCY
    assert s.failsafe_thrust(0.5, 1.0) == 0.0
    s.trigger_failsafe(0.6, "later")
    s.on_pose(0.7)
    s.tick(0.7)
    assert s.mode == FlightMode.EMERGENCY
    assert not s.on_go(0.8).success and not s.on_abort(0.8).success


def test_a_silent_monitor_aborts_a_flight_and_blocks_go() -> None:
    s = tracking()
    s.on_monitor_alive(1.0, False, "no heartbeat for 1.2 s")
    assert s.mode == FlightMode.ABORTING and "monitor silent" in s.reason
    r = ready()
    r.on_monitor_alive(0.0, False)
    reply = r.on_go(0.0)
    assert not reply.success and "monitor" in reply.message and r.mode == FlightMode.READY
    r.on_monitor_alive(0.1, True)
    assert r.on_go(0.1).success
    auto = Supervisor(SupervisorParams(require_go=False))
    auto.on_monitor_alive(0.0, False)
    auto.on_trajectory(0.0)
    auto.on_pose(0.0)
    assert auto.tick(0.0) == FlightMode.WAITING  # the automatic go waits for the monitor too


def test_the_wall_clock_watchdog_fails_safe_while_ros_time_stands_still() -> None:
    """/clock stopped: ROS time frozen at 5.0, so tick() never sees the pose age; the wall watch does."""
    s = tracking()
    s.on_pose(5.0)
    for _ in range(10):
        assert s.tick(5.0) == FlightMode.TRACKING  # frozen sim time: the old watchdog never fires
    s.on_pose_silence(5.0, 0.3, 0.5)
    assert s.mode == FlightMode.TRACKING
    s.on_pose_silence(5.0, 0.6, 0.5)
    assert s.mode == FlightMode.FAILSAFE and "wall time" in s.reason
    r = ready()
    r.on_pose_silence(0.0, 1.0, 0.5)
    assert r.mode == FlightMode.WAITING


def test_wall_timeout_scales_by_the_real_time_factor() -> None:
    assert wall_timeout(0.1, 1.0) == pytest.approx(0.1)
    assert wall_timeout(0.1, 0.25) == pytest.approx(0.4)  # sim 4x slower than real time
    assert wall_timeout(0.1, 10.0) == pytest.approx(0.1)  # never shorter than the ROS-time timeout
    assert wall_timeout(0.1, 0.0, 0.5) == pytest.approx(0.5)  # unpaced lockstep: the floor
    with pytest.raises(ParameterError, match="real_time_factor"):
        wall_timeout(0.1, math.nan)


def test_silence_watch_reports_each_transition_once() -> None:
    w = SilenceWatch(1.0)
    assert not w.alive(0.0) and w.changed(0.0) is None  # never heard: silent from the start
    w.heard(0.5)
    assert w.changed(0.6) is True and w.changed(0.7) is None
    assert w.changed(1.4) is None
    assert w.changed(1.6) is False and w.silent_for(1.6) == pytest.approx(1.1)
    with pytest.raises(ParameterError, match="timeout_s"):
        SilenceWatch(0.0)


def test_every_pair_has_a_rule() -> None:
    pairs = {(r.observer, r.silent) for r in LIVENESS_RULES}
    assert {(Role.SIM, Role.CONTROLLER), (Role.MONITOR, Role.CONTROLLER), (Role.CONTROLLER, Role.MONITOR)} <= pairs
    assert (Role.CONTROLLER, Role.SIM) in pairs and (Role.LINK, Role.CONTROLLER) in pairs
    assert reaction(Role.CONTROLLER, Role.MONITOR, FlightMode.TRACKING) == Reaction.ABORT
    assert reaction(Role.CONTROLLER, Role.MONITOR, FlightMode.READY) == Reaction.REFUSE_GO
    assert reaction(Role.CONTROLLER, Role.SIM, FlightMode.ABORTING) == Reaction.FAILSAFE


@settings(max_examples=60, deadline=None)
@given(
    z0=st.floats(0.0, 3.0),
    floor=st.floats(-0.5, 0.5),
    hover=st.floats(0.0, 2.0),
    descent=st.floats(0.0, 5.0),
)
def test_abort_plan_hovers_then_descends_straight_down_at_a_bounded_speed(
    z0: float, floor: float, hover: float, descent: float
) -> None:
    start = np.array([0.3, -0.2, z0])
    plan = AbortPlan(start, 0.4, floor, hover_s=hover, descent_s=descent)
    t = np.linspace(0.0, plan.duration + 1.0, 400)
    f = plan.flat_output(t)
    assert np.all(np.isfinite(f.p)) and np.all(np.isfinite(f.v))
    np.testing.assert_allclose(f.p[:, :2], np.broadcast_to(start[:2], (t.size, 2)))  # straight down
    assert np.all(np.linalg.norm(f.v, axis=1) <= LANDING_SPEED + 1e-9)
    assert np.all(f.p[:, 2] <= z0 + 1e-12) and np.all(f.p[:, 2] >= min(z0, floor))  # never below the floor
    np.testing.assert_allclose(f.p[t < hover], np.broadcast_to(start, (int(np.sum(t < hover)), 3)))
    np.testing.assert_allclose(f.p[-1], [0.3, -0.2, min(z0, floor)], atol=2e-6)
    assert np.all(np.diff(f.p[:, 2]) <= 1e-12)  # never climbs
    assert plan.done(plan.duration) and (plan.duration == 0.0 or not plan.done(0.0))
    assert plan.duration >= hover + descent - 1e-12


def test_flying_modes() -> None:
    assert FlightMode.ABORTING not in FLYING and FlightMode.READY not in FLYING
