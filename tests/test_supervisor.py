"""The supervisor's arming gate and every failsafe path (thesis 5.2's gate; issue 6/7)."""

from __future__ import annotations

import pytest

from quadsafe_ros.control.supervisor import FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.errors import ParameterError


def armed(config: SupervisorParams | None = None) -> Supervisor:
    s = Supervisor(config or SupervisorParams(pose_timeout_s=0.1, arm_hold_s=0.5))
    s.on_trajectory(0.0)
    s.on_pose(0.0)
    assert s.tick(0.0) == FlightMode.READY
    assert s.on_go(0.0).success
    assert s.mode == FlightMode.ARMED
    return s


def test_waits_for_trajectory_and_pose_then_for_the_operators_go() -> None:
    s = Supervisor()
    s.on_pose(0.0)
    assert s.tick(0.0) == FlightMode.WAITING
    assert not s.on_go(0.0).success  # no plan: go is refused
    s.on_trajectory(0.0)
    assert s.tick(0.01) == FlightMode.READY  # nothing arms on its own (issue 12)
    for k in range(100):
        s.on_pose(0.01 * k)
        assert s.tick(0.01 * k) == FlightMode.READY
    reply = s.on_go(1.0)
    assert reply.success and "ARMED" in reply.message and s.mode == FlightMode.ARMED


def test_without_require_go_it_arms_at_once() -> None:
    s = Supervisor(SupervisorParams(require_go=False))
    s.on_trajectory(0.0)
    s.on_pose(0.0)
    assert s.tick(0.0) == FlightMode.ARMED


def test_tracking_starts_only_after_the_gate_held_for_arm_hold() -> None:
    s = armed()
    t, last_break = 0.0, 0.0
    for k in range(100):
        t = 0.01 * k
        s.on_pose(t)
        certified = k % 10 != 5  # the gate breaks every 10 steps: never 0.5 s in a row
        last_break = last_break if certified else t
        s.on_gate(t, certified=certified)
        s.tick(t)
    assert s.mode == FlightMode.ARMED
    start = last_break + 0.01
    while s.mode == FlightMode.ARMED:
        t += 0.01
        s.on_pose(t)
        s.on_gate(t, certified=True)
        s.tick(t)
    assert s.mode == FlightMode.TRACKING
    assert s.tracking_start is not None and s.tracking_start - start >= 0.5 - 1e-9
    assert s.trajectory_time(s.tracking_start + 1.0) == pytest.approx(1.0)


def test_stale_pose_goes_to_failsafe_and_latches() -> None:
    s = armed()
    s.on_pose(1.0)
    assert s.tick(1.05) == FlightMode.ARMED
    assert s.tick(1.2) == FlightMode.FAILSAFE
    assert "stale pose" in s.reason
    s.on_pose(1.3)
    assert s.tick(1.3) == FlightMode.FAILSAFE  # latched: a returning pose does not re-arm


def test_violation_triggers_failsafe_by_default_and_is_reported_otherwise() -> None:
    s = armed()
    s.on_violation(0.2, "||e_p|| 0.3 > L_p 0.21")
    assert s.mode == FlightMode.FAILSAFE and "bound violation" in s.reason
    s2 = armed(SupervisorParams(failsafe_on_violation=False, arm_hold_s=0.0))
    s2.on_pose(0.0)
    s2.on_gate(0.0, True)
    assert s2.mode == FlightMode.TRACKING
    s2.on_violation(0.1, "x")
    assert s2.mode == FlightMode.VIOLATION and s2.violation_seen
    assert s2.trajectory_time(0.1) is not None


def test_failsafe_command_descends_then_stops() -> None:
    s = armed(SupervisorParams(failsafe_descent_s=2.0, failsafe_thrust_ratio=0.8))
    s.trigger_failsafe(10.0, "operator stop")
    assert s.failsafe_thrust(10.5, hover_thrust=0.3) == pytest.approx(0.24)
    assert s.failsafe_thrust(12.0, hover_thrust=0.3) == 0.0


def test_arm_timeout() -> None:
    s = armed(SupervisorParams(arm_timeout_s=1.0))
    for k in range(120):
        s.on_pose(0.01 * k)
        s.on_gate(0.01 * k, certified=False)
        s.tick(0.01 * k)
    assert s.mode == FlightMode.FAILSAFE and "arm_timeout" in s.reason


def test_new_trajectory_ignored_while_tracking() -> None:
    s = armed(SupervisorParams(arm_hold_s=0.0))
    s.on_gate(0.0, True)
    start = s.tracking_start
    s.on_trajectory(0.5)
    assert s.mode == FlightMode.TRACKING and s.tracking_start == start


def test_bad_config_names_the_field() -> None:
    with pytest.raises(ParameterError, match="supervisor.failsafe_thrust_ratio"):
        SupervisorParams(failsafe_thrust_ratio=1.5)


def test_arm_timeout_lands_instead_of_hovering_forever() -> None:
    s = armed(SupervisorParams(arm_timeout_s=2.0, failsafe_descent_s=1.0, failsafe_thrust_ratio=0.8))
    t = 0.0
    while s.mode == FlightMode.ARMED and t < 5.0:
        t += 0.01
        s.on_pose(t)
        s.on_gate(t, certified=False)
        s.tick(t)
    assert s.mode == FlightMode.FAILSAFE and t == pytest.approx(2.01, abs=0.011)
    assert "arm_timeout_s = 2 s: landing" in s.reason
    # The failsafe is the descent, then motors off (what the controller commands).
    assert s.failsafe_thrust(t + 0.5, hover_thrust=0.3) == pytest.approx(0.24)
    assert s.failsafe_thrust(t + 1.0, hover_thrust=0.3) == 0.0
    assert s.trajectory_time(t) is None


def hover(s: Supervisor, t: float, e_p: float, psi: float) -> None:
    s.on_pose(t)
    s.on_hover(t, e_p, psi, position_bound=0.2, psi_bound=0.005)
    s.tick(t)


def test_a_diverging_hover_is_a_failsafe() -> None:
    s = armed()
    # Coming from afar (a real vehicle's approach to p_d(0)): errors beyond the bounds are no divergence yet.
    for k, e in enumerate([1.0, 0.6, 0.3, 0.25]):
        hover(s, 0.01 * k, e, 0.0)
    assert s.mode == FlightMode.ARMED and not s.hover_reached
    hover(s, 0.05, 0.01, 0.001)  # established
    assert s.hover_reached and s.mode == FlightMode.ARMED
    hover(s, 0.06, 0.19, 0.004)  # within both bounds: fine
    assert s.mode == FlightMode.ARMED
    hover(s, 0.07, 0.21, 0.0)  # drifting away: ||e_p|| > L_p
    assert s.mode == FlightMode.FAILSAFE
    assert s.reason == "hover diverged before tracking: ||e_p|| = 0.2100 m > 0.2000 m"
    assert s.failsafe_start == 0.07


def test_a_tilting_hover_is_a_failsafe_and_nan_counts_as_beyond() -> None:
    s = armed()
    hover(s, 0.0, 0.0, 0.0)
    hover(s, 0.01, 0.0, 0.006)  # Psi beyond Psi_bar
    assert s.mode == FlightMode.FAILSAFE and "Psi = 0.006 > 0.005" in s.reason
    s2 = armed()
    hover(s2, 0.0, 0.0, 0.0)
    hover(s2, 0.01, float("nan"), 0.0)
    assert s2.mode == FlightMode.FAILSAFE


def test_the_hover_check_is_for_the_hover_only() -> None:
    s = armed(SupervisorParams(arm_hold_s=0.0))
    hover(s, 0.0, 0.0, 0.0)
    s.on_gate(0.0, True)
    assert s.mode == FlightMode.TRACKING
    hover(s, 0.01, 5.0, 1.0)  # tracking: the monitor's bounds apply, not the hover's
    assert s.mode == FlightMode.TRACKING
    w = Supervisor()
    w.on_hover(0.0, 0.0, 0.0, position_bound=0.2, psi_bound=0.005)
    w.on_hover(0.01, 5.0, 0.0, position_bound=0.2, psi_bound=0.005)
    assert w.mode == FlightMode.WAITING and not w.hover_reached
    # A new trajectory while ARMED: its hover point is another, so the hover is established anew.
    a = armed()
    hover(a, 0.0, 0.0, 0.0)
    a.on_trajectory(0.01)
    assert not a.hover_reached
    hover(a, 0.02, 1.0, 0.0)
    assert a.mode == FlightMode.ARMED
