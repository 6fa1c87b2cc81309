"""Closed loop over DDS: sim_node, controller_node and monitor_node as separate processes, in lockstep.

The test process plays the planner (a latched BezierTrajectory with the lab scenario's
bounds) and watches the graph. Every node runs with its defaults on the harness's test scenario
(tests/data/lab_line.yaml: the lab's vehicle and loop, a target the test's line ends in, so that
the controller and the monitor verify and accept it), i.e. the lab scenario's loop, the hardware's: the controller streams full-state setpoints (cmd_full_state) and the
sim flies them with the firmware's Lee at 500 Hz on a gyro and poses 20 ms late with
0.5 mm / 2 mrad noise. The guarantee checked is the thesis's: once armed from a certified
initial state, the vehicle tracks the trajectory with ||e_p|| <= L_p at every pose (checked
from the sim's ground-truth odometry against p_d, independently of the monitor), and the
monitor reports no violation.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from dds_helpers import REPO_ROOT
from node_harness import (
    NS,
    SCENARIO_FILE,
    all_finite,
    in_process_domain,
    lab_bounds,
    line_trajectory,
    make_node,
    spin,
    trajectory_msg,
)

from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.transport import messages, qos

pytestmark = [pytest.mark.dds, pytest.mark.slow, pytest.mark.timeout(240)]

CURVE = line_trajectory(p0=(-0.5, -0.5, 1.0), p1=(-0.2, -0.6, 1.1), duration=3.0)


SIL_LIVENESS = ("monitor_timeout_s:=5.0", "wall_pose_timeout_min_s:=5.0")


def start(env: dict[str, str], name: str, *params: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-m", "quadsafe_ros", "node", name, "--ros-args", "-r", f"__ns:={NS}"]
    for p in (f"scenario:={SCENARIO_FILE}", *params):
        args += ["-p", p]
    return subprocess.Popen(args, env=env, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_sim_and_controller_in_lockstep_track_within_L_p() -> None:
    bounds = lab_bounds()
    with in_process_domain() as env:
        probe = make_node("planner")
        got: dict[str, list[Any]] = {"odom": [], "status": [], "monitor": [], "pwm": [], "setpoints": []}
        # The graph runs faster than real time: a deep reader history keeps a loaded test
        # process from losing samples it has not taken yet (keep-last overwrites).
        deep = qos.DEFAULT.with_depth(100_000)
        probe.create_subscription(messages.ODOM, "odom", got["odom"].append, deep)
        probe.create_subscription(messages.TRACKING_STATUS, "controller_status", got["status"].append, deep)
        probe.create_subscription(messages.TRACKING_STATUS, "tracking_status", got["monitor"].append, deep)
        probe.create_subscription(messages.MOTOR_PWM, "cmd_pwm", got["pwm"].append, deep)
        messages.ensure_message_type(probe, messages.FULL_STATE)
        probe.create_subscription(messages.FULL_STATE, "cmd_full_state", got["setpoints"].append, deep)
        traj = probe.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        traj.publish(trajectory_msg(probe, CURVE, bounds))
        sim_time = "use_sim_time:=true"
        procs = {
            "sim": start(env, "sim", "publish_clock:=true", "lockstep:=true", "real_time_factor:=0.0", "seed:=1"),
            # The go is automatic in simulation (as quadsafe sil and backend:=sim give it); the liveness
            # timeouts are the SIL's (a loaded machine may starve a process for seconds).
            "controller": start(env, "controller", sim_time, "auto_go:=true", *SIL_LIVENESS),
            "monitor": start(env, "monitor", sim_time, "controller_timeout_s:=5.0"),
        }
        try:

            def complete() -> bool:
                s = got["status"]
                return (
                    bool(s) and "trajectory complete" in s[-1].detail and s[-1].trajectory_time > CURVE.duration + 0.5
                )

            assert spin([probe], complete, timeout=150), f"no completion; last status: {got['status'][-1:]}"
            for p in procs.values():
                p.send_signal(signal.SIGTERM)
            codes = {n: p.wait(timeout=30) for n, p in procs.items()}
            spin([probe], timeout=0.3)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
            probe.shutdown()
        logs = {n: p.stderr.read() for n, p in procs.items()}
    assert codes == {"sim": 0, "controller": 0, "monitor": 0}, logs
    assert "lockstep: no command" not in logs["sim"]  # every pose was answered in time
    # The loop flown: onboard, the lab's (the nodes' defaults).
    assert "commands from 'full_state'" in logs["sim"] and "latency 20 ms, noise 0.5 mm / 2 mrad" in logs["sim"]
    assert "onboard firmware: ctrlLee from the certified gains" in logs["sim"] and "mode onboard" in logs["controller"]
    assert len(got["setpoints"]) >= 300 and all_finite(got["setpoints"])

    tracking = [s for s in got["status"] if s.state == FlightMode.TRACKING]
    assert tracking and all(s.state != FlightMode.FAILSAFE for s in got["status"][:-1])
    t0 = messages.stamp_seconds(tracking[0].header.stamp) - tracking[0].trajectory_time
    # The ground truth against p_d(t - t0), at every pose from the arming instant on.
    errors = []
    for m in got["odom"]:
        t, state = messages.odometry_from_msg(m)
        if t0 <= t <= t0 + CURVE.duration + 0.5:
            errors.append(float(np.linalg.norm(state.p[0] - CURVE.flat_output(t - t0).p[0])))
    assert len(errors) >= 300
    assert max(errors) < bounds.L_p
    # ... and the monitor, on the same truth, saw the same and no violation.
    mon = [s for s in got["monitor"] if s.trajectory_time >= 0.0]
    assert mon and all(s.state == FlightMode.TRACKING for s in mon)
    assert max(s.e_p for s in mon) < bounds.L_p
    # The continuous-time L(V1(0), V2(0), t) (4.48) is for the ideal loop: the sampled, delayed,
    # noisy onboard loop exceeds it by about a millimetre in the first 0.5 s (and by about 5 cm on
    # this brisk curve later): the monitor's time_varying_slack (1 cm) covers the start.
    assert all(s.e_p <= s.bound + 0.01 for s in mon[:50])
    assert all_finite(got["pwm"]) and all(0 <= int(x) <= 65535 for m in got["pwm"] for x in m.pwm)
    # The shutdown of the controller ends with motors off.
    assert list(got["pwm"][-1].pwm) == [0, 0, 0, 0]
