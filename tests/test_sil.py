"""``quadsafe sil``: the lab mission flown by the node suite as separate processes over DDS.

The graph is the product's: ``quadsafe sil lab`` starts planner, sim, controller and
monitor as ``python -m quadsafe_ros node ...`` processes on loopback Cyclone DDS (a
private domain per test), records every topic and stops everything. What is checked:

- the loop flown is the hardware's default, the lab scenario's (onboard: full-state
  setpoints flown by the firmware's Lee on a gyro, poses 20 ms late with 0.5 mm / 2 mrad
  noise);
- the mission: the controller arms from the certified initial state (4.62), tracks with
  ||e_p|| <= L_p at every pose (recomputed here from the sim's ground truth against
  p_d, independently of the monitor), and the vehicle ends at rest in the target;
- the bag holds every message each node published: the sim publishes /clock and odom at
  every pose instant and the pose measured latency before each (contiguous grids of
  stamps, no gap), the controller answers every pose in lockstep with one command, one
  setpoint and one status stamped like it, the monitor's own count of tracked samples
  (logged at shutdown) equals the bag's, and the metadata's counts equal the messages
  actually in the file;
- Ctrl-C or SIGTERM on ``quadsafe sil`` mid-flight leaves a complete, readable bag
  ending with the controller's stop command;
- a node that cannot start is reported with its log lines, and bad input exits 2.
"""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dds_helpers import REPO_ROOT, dds_domain

from quadsafe_ros.cli import main as cli_main
from quadsafe_ros.control.supervisor import FlightMode
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.transport import messages
from quadsafe_ros.transport.bags import bag_info, read_bag

LAB = load_scenario("lab")
PERIOD = 0.01  # the lab's pose rate, 100 Hz
LATENCY = round(LAB.loop.latency / PERIOD)  # the lab's 20 ms: two pose periods


class Sil:
    """``quadsafe sil`` as a child process; its stdout lines are collected as they come."""

    def __init__(self, env: dict[str, str], *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "quadsafe_ros", "sil", *args],
            env=env,
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def wait_for_line(self, pattern: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"no line matching {pattern!r} within {timeout} s; output:\n" + "\n".join(self.lines))

    def finish(self, timeout: float) -> int:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # its children are stopped by the process group below
            raise
        while (line := self._queue.get(timeout=10)) is not None:
            self.lines.append(line)
        return code

    @property
    def output(self) -> str:
        return "\n".join(self.lines)


def stamp(msg: Any) -> float:
    return messages.stamp_seconds(msg.header.stamp)


def read_all(bag: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for m in read_bag(bag):
        out.setdefault(m.topic, []).append(m.message)
    return out


def ticks(times: list[float]) -> np.ndarray:
    """Times as integer pose periods (stamps are integer nanoseconds of k * 10 ms)."""
    k = np.rint(np.asarray(times) / PERIOD)
    np.testing.assert_allclose(np.asarray(times), k * PERIOD, atol=1e-6)
    return k.astype(np.int64)


def assert_complete_bag(bag: Path) -> dict[str, list[Any]]:
    """The metadata agrees with the file, every message decodes, and the sim's streams have no gap."""
    info = bag_info(bag)
    msgs = read_all(bag)
    assert {t.name: t.message_count for t in info.topics} == {t: len(v) for t, v in msgs.items()}
    assert info.message_count == sum(len(v) for v in msgs.values())
    pose = ticks([stamp(m) for m in msgs["/cf1/pose"]])
    assert np.array_equal(pose, np.arange(pose[0], pose[0] + len(pose))), "a pose is missing from the bag"
    odom = ticks([stamp(m) for m in msgs["/cf1/odom"]])
    assert np.array_equal(odom, np.arange(odom[0], odom[0] + len(odom))), "an odom is missing from the bag"
    # Each pose is published with the odometry of its instant, stamped the latency before it
    # (the first latency's instants measure nothing yet).
    assert np.array_equal(pose + LATENCY, odom[odom >= odom[0] + LATENCY]), "pose and odom instants disagree"
    assert np.array_equal(ticks([messages.stamp_seconds(m.clock) for m in msgs["/clock"]]), odom)
    return msgs


@pytest.fixture
def env() -> Any:
    with dds_domain() as e:
        yield e


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_the_lab_mission_arms_tracks_within_L_p_reaches_the_target_and_is_recorded_whole(
    env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "lab" / "bag"
    t0 = time.monotonic()
    sil = Sil(env, "lab", "--bag", str(bag), "--timeout", "300")
    code = sil.finish(timeout=360)
    wall = time.monotonic() - t0
    assert code == 0, sil.output
    assert "mission lab: OK" in sil.output
    logs = {n: (bag.parent / f"{n}.log").read_text() for n in ("planner", "sim", "controller", "monitor")}
    msgs = assert_complete_bag(bag)
    print(f"lab SIL mission: {wall:.1f} s wall in all\n{sil.output}")

    # The plan the planner published, validated as the controller does (bounds recomputed).
    traj = messages.trajectory_from_msg(msgs["/cf1/trajectory"][0], LAB.vehicle, LAB.limits.a_max, LAB.initial_set)
    L_p = traj.bounds.L_p
    assert [len(msgs[f"/cf1/{t}"]) for t in ("trajectory", "safe_tube", "path", "markers")] == [1, 1, 1, 1]

    # Arming: hover at p_d(0) (ARMED), then the certified gate admits the start (TRACKING).
    status = msgs["/cf1/controller_status"]
    modes = [FlightMode(s.state) for s in status]
    assert FlightMode.ARMED in modes and FlightMode.TRACKING in modes
    assert modes.index(FlightMode.ARMED) < modes.index(FlightMode.TRACKING)
    assert "certified initial state held" in logs["controller"]
    first = status[modes.index(FlightMode.TRACKING)]
    start = stamp(first) - first.trajectory_time
    assert FlightMode.FAILSAFE not in modes[:-1] and FlightMode.VIOLATION not in modes

    # Tracking within L_p, from the ground truth against p_d(t - start), at every pose of the flight.
    errors, final = [], None
    for m in msgs["/cf1/odom"]:
        t, state = messages.odometry_from_msg(m, expected_frame="world")
        if t >= start:
            tt = min(t - start, traj.duration)
            errors.append(float(np.linalg.norm(state.p[0] - traj.trajectory.flat_output(tt).p[0])))
        final = state
    assert len(errors) >= traj.duration / PERIOD
    assert max(errors) < L_p
    monitor = msgs["/cf1/tracking_status"]
    tracked = [
        s for s in monitor if s.trajectory_time >= 0.0 and s.state in (FlightMode.TRACKING, FlightMode.VIOLATION)
    ]
    assert tracked and all(s.state == FlightMode.TRACKING and s.e_p < L_p for s in tracked)
    assert max(s.trajectory_time for s in status) >= traj.duration  # flown to the end

    # Reached: at rest in the target (the real X_t).
    assert final is not None and bool(LAB.target.contains(final.p[0]))
    assert float(np.linalg.norm(final.v[0])) < 0.05

    # Every message each node published is in the bag.
    # The sim: a contiguous grid of poses (assert_complete_bag), and every one answered in time.
    assert "lockstep: no command" not in logs["sim"]
    poses = ticks([stamp(m) for m in msgs["/cf1/pose"]])
    # The controller: one status per pose it received (all of them once commands flow, in
    # lockstep), and from the first command on one ThrustTorque and one MotorPwm per pose;
    # the last command is its stop at shutdown (all motors 0), stamped at the last instant.
    pwm, tt_cmd = msgs["/cf1/cmd_pwm"], msgs["/cf1/cmd_thrust_torque"]
    assert list(pwm[-1].pwm) == [0, 0, 0, 0] and status[-1].detail.startswith("shutdown")
    cmd = ticks([stamp(m) for m in pwm[:-1]])
    assert np.array_equal(ticks([stamp(m) for m in tt_cmd]), ticks([stamp(m) for m in pwm]))
    # Onboard: what flies is the setpoint answering each pose (the last one the stop's idle setpoint).
    setpoints = msgs["/cf1/cmd_full_state"]
    assert np.array_equal(ticks([stamp(m) for m in setpoints]), ticks([stamp(m) for m in pwm]))
    assert setpoints[-1].acc.z == -LAB.vehicle.gravity and setpoints[-1].pose.position.z == 0.0
    assert "onboard firmware: ctrlLee from the certified gains" in logs["sim"]
    answered = poses[poses >= cmd[0]]
    assert np.array_equal(cmd, answered), "a command (or a pose) is missing from the bag"
    status_ticks = Counter(ticks([stamp(s) for s in status[:-1]]).tolist())
    assert all(status_ticks[k] == 1 for k in answered.tolist())
    # The monitor: one status per odom it got, and its own count of tracked samples equals the bag's.
    odom_ticks = ticks([stamp(m) for m in msgs["/cf1/odom"]])
    assert set(ticks([stamp(s) for s in monitor]).tolist()) <= set(odom_ticks.tolist())
    counted = re.search(r"monitor: (\d+) tracked samples", logs["monitor"])
    assert counted is not None, logs["monitor"]
    assert int(counted.group(1)) == len(tracked)


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_flight_leaves_a_complete_readable_bag(
    env: dict[str, str], tmp_path: Path, sig: signal.Signals
) -> None:
    bag = tmp_path / "bag"
    sil = Sil(env, "lab", "--bag", str(bag), "--timeout", "300", "--real-time-factor", "1.0")
    try:
        sil.wait_for_line(r"controller TRACKING", timeout=300)
        sil.proc.send_signal(sig)
        code = sil.finish(timeout=120)
    finally:
        if sil.proc.poll() is None:
            sil.proc.kill()
    assert code == 130, sil.output
    assert f"interrupted ({sig.name})" in sil.output and "mission lab: FAILED" in sil.output
    msgs = assert_complete_bag(bag)
    # Stopped mid-flight, and the last word is the controller's stop, recorded after the nodes left.
    status = msgs["/cf1/controller_status"]
    assert any(s.state == FlightMode.TRACKING for s in status)
    assert max(s.trajectory_time for s in status) < 9.0
    assert status[-1].detail.startswith("shutdown") and list(msgs["/cf1/cmd_pwm"][-1].pwm) == [0, 0, 0, 0]


@pytest.mark.dds
@pytest.mark.timeout(200)
def test_a_node_that_cannot_start_is_reported_with_its_log(env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    sil = Sil(env, "lab", "--bag", str(bag), "--timeout", "120", "-p", "controller:scenario:=no_such_room")
    code = sil.finish(timeout=180)
    assert code == 1, sil.output
    assert "controller exited by itself with code 2" in sil.output
    assert "no_such_room" in sil.output  # the node's own refusal, from its log
    assert (bag / "metadata.yaml").is_file()  # the recorder still closed its bag


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--noise", "a,b"], "--noise"),
        (["--noise", "0.1,0.2,0.3"], "--noise"),
        (["-p", "radio:x:=1"], "-p"),
        (["-p", "controller:arm_hold_s"], "-p"),
        (["--plan", "no/such/plan.json"], "--plan"),
        (["--real-time-factor", "-1"], "--real-time-factor"),
        (["--timeout", "0"], "--timeout"),
        (["--domain", "233"], "--domain"),
    ],
)
def test_bad_input_exits_2_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    assert cli_main(["sil", "lab", "--bag", str(tmp_path / "bag"), *args]) == 2
    assert field in capsys.readouterr().err
    assert not (tmp_path / "bag").exists()


def test_an_existing_bag_is_never_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("earlier flight")
    assert cli_main(["sil", "lab", "--bag", str(tmp_path / "bag")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (tmp_path / "bag" / "keep.txt").read_text() == "earlier flight"
    # --overwrite replaces a bag, never a folder holding anything else.
    assert cli_main(["sil", "lab", "--bag", str(tmp_path / "bag"), "--overwrite"]) == 2
    assert "holds more than a bag" in capsys.readouterr().err
    assert (tmp_path / "bag" / "keep.txt").read_text() == "earlier flight"
    assert cli_main(["sil", "no_such_scenario", "--bag", str(tmp_path / "b2")]) == 2


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_with_manual_go_nothing_flies_until_quadsafe_go(env: dict[str, str], tmp_path: Path) -> None:
    """issue 12: the vehicle took off on its own once a plan and a fresh pose existed."""
    bag = tmp_path / "bag"
    sil = Sil(env, "lab", "--bag", str(bag), "--timeout", "300", "--manual-go")
    try:
        hint = sil.wait_for_line(r"--manual-go: .*quadsafe go --namespace /cf1", timeout=60)
        assert f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}" in hint
        sil.wait_for_line(r"controller READY", timeout=300)
        time.sleep(3.0)  # a plan and fresh poses for seconds: still nothing
        before = sil.output
        go = subprocess.run(
            [sys.executable, "-m", "quadsafe_ros", "go", "--namespace", "/cf1", "--timeout", "60"],
            env=env,
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert go.returncode == 0 and "/cf1: accepted: go accepted: ARMED" in go.stdout, go.stdout + go.stderr
        sil.wait_for_line(r"controller ARMED", timeout=60)
        sil.wait_for_line(r"controller TRACKING", timeout=300)
        sil.proc.send_signal(signal.SIGINT)
        code = sil.finish(timeout=120)
    finally:
        if sil.proc.poll() is None:
            sil.proc.kill()
    assert code == 130, sil.output
    assert "controller ARMED" not in before and "controller TRACKING" not in before
    msgs = read_all(bag)
    status = msgs["/cf1/controller_status"]
    first_command = stamp(msgs["/cf1/cmd_full_state"][0])
    acked = [s for s in status if s.detail.startswith("operator go (nonce ")]
    assert len(acked) == 1 and "accepted" in acked[0].detail
    # READY (a plan, fresh poses) for seconds before the go, and not one command while READY.
    ready = [stamp(s) for s in status if s.state == FlightMode.READY]
    assert ready and max(ready) - min(ready) > 2.0 and max(ready) < stamp(acked[0])
    assert first_command > max(ready)
