"""The node graph over DDS: pose-in to PWM-out latency through controller_node, and each node's CPU in SIL.

    python -m benchmarks.bench_graph [--quick] [--duration S] [--rates 100 500] [--profile]
                                     [--sil SCENARIO | --no-sil] [--domain N]

1. **Latency** (goal: p99 under 2 ms at 500 Hz). controller_node runs as its own process
   (``python -m quadsafe_ros node controller``, wall-clock time, the lab scenario). This
   process plays mocap and planner: it publishes a latched BezierTrajectory (the lab's
   bounds, the seed's gains) and PoseStamped at the given rate (reliable keep-last 10, as
   sim_node writes it), following p_d once the controller tracks, so the controller runs
   its full path: pose conversion and checks, velocity estimate, supervisor, geometric
   controller (2.23), motor mixing and PWM, three publications. The latency of a pose is
   its MotorPwm's receive time minus the pose's publish time, both on this process's
   monotonic clock (the controller stamps each command with its pose's stamp). Poses
   without an answer are counted as lost (the controller reads pose best-effort).
   ``--profile`` reruns the fastest rate with the controller under cProfile and prints
   where its time goes.
2. **CPU per node in SIL**: ``quadsafe sil SCENARIO`` runs as a child; every 0.25 s the
   user+system CPU seconds of each of its processes are read from /proc. Printed per
   process: CPU seconds over its life and over the flight (from the controller's
   TRACKING to the sim's exit), and CPU / wall (1.0 = one core busy), plus the lockstep
   cycle split from the bag (receive times of pose, command and next pose).

Cyclone is pinned to loopback (127.0.0.1, no multicast) unless CYCLONEDDS_URI is set.
"""

from __future__ import annotations

import argparse
import os
import pstats
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._machine import describe_run

# Clear of the test suite's domains (30..99), bench_dds (29) and a user's default graph (0).
DEFAULT_DOMAIN = 28
NAMESPACE = "/bench"
ARM_TIMEOUT_S = 60.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


# --------------------------------------------------------------------------- latency


def role_echo() -> int:
    """The DDS floor: answer every pose with a MotorPwm stamped like it, computing nothing.

    Same reader and writer QoS as controller_node (pose best-effort, commands reliable),
    so the difference to the controller case is the controller's own work.
    """
    from quadsafe_ros.transport import create_node, messages, qos

    node = create_node("bench_echo", namespace=NAMESPACE, argv=["bench_echo"], backend="dds")
    pub = node.create_publisher(messages.MOTOR_PWM, "cmd_pwm", qos.DEFAULT)
    zero = np.zeros(4, dtype=np.int64)

    def on_pose(msg: Any) -> None:
        pub.publish(messages.motor_pwm_msg(node, messages.stamp_seconds(msg.header.stamp), zero, False, "bench"))

    node.create_subscription(messages.POSE, "pose", on_pose, qos.SENSOR_DATA)
    node.spin()
    return 0


def _line_trajectory(p0: np.ndarray, p1: np.ndarray, duration: float) -> Any:
    from quadsafe_ros.trajectories.bezier import PiecewiseBezier

    # At rest at both ends (five equal control points: zero velocity to snap), as a plan starts.
    return PiecewiseBezier(np.array([[p0] * 5 + [p1] * 5], dtype=float), [duration])


def latency_case(
    rate: float, duration: float, env: dict[str, str], log_dir: Path, profile: Path | None, *, echo: bool = False
) -> dict[str, Any]:
    """One rate: start the controller (or the echo), arm it, stream poses for ``duration`` s, match commands."""
    from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
    from quadsafe_ros.cli._processes import NodeProcess, node_command
    from quadsafe_ros.control.gains import ControlGains
    from quadsafe_ros.files.scenario import load_scenario
    from quadsafe_ros.geometry.so3 import rotation_from_euler_zyx
    from quadsafe_ros.transport import create_node, messages, qos

    lab = load_scenario("lab")
    bounds = uniform_bounds(
        lab.vehicle,
        ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001),
        0.5468,
        0.6124,
        lab.limits.a_max,
        lab.initial_set,
    )
    # Slow enough not to end during the run (p_d holds its end afterwards anyway).
    curve = _line_trajectory(np.array(lab.start), np.array([0.5, -0.5, 1.0]), 4.0 * duration + 30.0)
    cmd = node_command("controller", NAMESPACE, {"scenario": "lab"})
    if echo:
        cmd = [sys.executable, "-m", "benchmarks.bench_graph", "--role", "echo"]
    if profile is not None:
        cmd = [cmd[0], "-m", "cProfile", "-o", str(profile), *cmd[1:]]
    name = "echo" if echo else "controller"
    ctl = NodeProcess(name, cmd, log_dir / f"{name}_{rate:g}Hz{'_profile' if profile else ''}.log")
    ctl.start(env, cwd=str(Path(__file__).resolve().parent.parent))
    node = create_node("bench_mocap", namespace=NAMESPACE, argv=["bench_graph"], backend="dds")
    sent: dict[int, int] = {}  # pose stamp (10 us units) -> monotonic ns at publish
    latencies: list[int] = []
    status: dict[str, float] = {}

    def on_pwm(msg: Any) -> None:
        now = time.monotonic_ns()
        t0 = sent.pop(round(messages.stamp_seconds(msg.header.stamp) * 1e5), None)
        if t0 is not None:
            latencies.append(now - t0)

    def on_status(msg: Any) -> None:
        if msg.trajectory_time >= 0.0 and "tracking_start" not in status:
            status["tracking_start"] = messages.stamp_seconds(msg.header.stamp) - float(msg.trajectory_time)

    try:
        pose_pub = node.create_publisher(messages.POSE, "pose", qos.DEFAULT)
        traj_pub = node.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        node.create_subscription(messages.MOTOR_PWM, "cmd_pwm", on_pwm, qos.DEFAULT)
        node.create_subscription(messages.TRACKING_STATUS, "controller_status", on_status, qos.DEFAULT)
        traj_pub.publish(
            messages.trajectory_msg(node, curve, bounds, stamp=node.now(), start_time=0.0, frame_id="world")
        )
        R = rotation_from_euler_zyx(np.zeros(3))
        p0 = curve.flat_output(0.0).p[0]
        period = 1.0 / rate
        deadline = time.monotonic() + ARM_TIMEOUT_S
        measuring_from: float | None = None
        end: float | None = None
        n_sent = 0
        next_t = time.monotonic()
        while True:
            # Wait for the next tick on the WaitSet: commands are taken the moment they arrive.
            while (wait := next_t - time.monotonic()) > 0:
                node.spin_once(wait)
            now_mono = time.monotonic()
            if not ctl.running:
                raise RuntimeError(f"the {name} exited ({ctl.poll()}): {ctl.tail(10)}")
            if measuring_from is None:
                if "tracking_start" in status or (echo and len(latencies) >= 50):
                    measuring_from, end = now_mono, now_mono + duration
                    latencies.clear()
                    sent.clear()
                elif now_mono > deadline:
                    raise RuntimeError(f"the {name} did not answer/arm within {ARM_TIMEOUT_S:g} s: {ctl.tail(10)}")
            elif end is not None and now_mono >= end:
                break
            t = node.now()
            tt = t - status["tracking_start"] if "tracking_start" in status else None
            p = p0 if tt is None or tt < 0 else curve.flat_output(tt).p[0]
            msg = messages.pose_stamped_msg(node, t, p, R, "world")
            sent[round(t * 1e5)] = time.monotonic_ns()
            pose_pub.publish(msg)
            if measuring_from is not None:
                n_sent += 1
            # Like a ROS timer: a late tick fires once, no catch-up burst.
            next_t = max(next_t + period, time.monotonic())
        # The last answers.
        settle = time.monotonic() + 0.2
        while time.monotonic() < settle:
            node.spin_once(0.02)
        achieved = n_sent / duration
    finally:
        node.shutdown()
        ctl.stop(10.0)
    lat = np.asarray(latencies, dtype=float) / 1e6
    return {
        "case": name,
        "rate": rate,
        "achieved": achieved,
        "sent": n_sent,
        "answered": int(lat.size),
        "median": float(np.median(lat)) if lat.size else float("nan"),
        "p90": float(np.percentile(lat, 90)) if lat.size else float("nan"),
        "p99": float(np.percentile(lat, 99)) if lat.size else float("nan"),
        "max": float(lat.max()) if lat.size else float("nan"),
    }


def print_profile(path: Path, top: int = 22) -> None:
    stats = pstats.Stats(str(path))
    total = stats.total_tt  # type: ignore[attr-defined]
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append((tt, ct, nc, f"{Path(file).name}:{line}({func})"))
    print(f"  controller under cProfile: {total:.2f} s profiled (start-up, arming and idle waits included)")
    print(f"  {'own s':>7} {'cum s':>7} {'calls':>8}  function (by own time)")
    for tt, ct, nc, name in sorted(rows, reverse=True)[:top]:
        print(f"  {tt:7.3f} {ct:7.3f} {nc:8d}  {name}")
    print(f"  {'cum s':>7} {'calls':>8}  function (by cumulative time, callbacks and below)")
    keys = (
        "on_pose",
        "_control",
        "geometric_controller",
        "update",
        "pose_stamped_from_msg",
        "_publish_command",
        "_publish_status",
        "publish",
        "finite_check",
        "deserialize",
        "dispatch",
        "flat_output",
        "pwm_command",
        "pwm_to_wrench",
        "serialize",
        "tracking_status_msg",
        "thrust_torque_msg",
        "motor_pwm_msg",
    )
    cum = [(ct, nc, name) for _tt, ct, nc, name in rows if name.split("(")[-1].rstrip(")") in keys]
    for ct, nc, name in sorted(cum, reverse=True)[:top]:
        print(f"  {ct:7.3f} {nc:8d}  {name}")


# --------------------------------------------------------------------------- CPU in SIL


def _proc_cpu(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime (fields 14, 15)


def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _role(pid: int) -> str:
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    words = [a.decode(errors="replace") for a in args]
    return words[words.index("node") + 1] if "node" in words else Path(words[0]).name


def sil_cpu(scenario: str, env: dict[str, str], work: Path) -> dict[str, Any]:
    bag = work / f"sil_{scenario}" / "bag"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadsafe_ros", "sil", scenario, "--bag", str(bag)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    marks: dict[str, float] = {}

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))
            if "controller TRACKING" in line:
                marks.setdefault("tracking", time.monotonic())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    seen: dict[int, dict[str, Any]] = {}
    at_tracking: dict[int, float] = {}
    sim_end: float | None = None
    while proc.poll() is None:
        now = time.monotonic()
        for pid in [proc.pid, *_children(proc.pid)]:
            cpu = _proc_cpu(pid)
            if cpu is None:
                continue
            row = seen.setdefault(pid, {"role": "sil (recorder, listener)" if pid == proc.pid else "?", "first": now})
            if row["role"] == "?":
                # Right after fork the child's cmdline is still the parent's: resolve it once exec'd.
                role = _role(pid)
                row["role"] = role if role in ("planner", "sim", "controller", "monitor") else "?"
            row["cpu"], row["last"] = cpu, now
            if "tracking" in marks and pid not in at_tracking:
                at_tracking[pid] = cpu
        sim = [r for r in seen.values() if r["role"] == "sim"]
        if sim and sim_end is None and now - sim[0]["last"] > 0.3:
            sim_end = sim[0]["last"]  # the sil stops the sim first: the flight ends here
            flight_cpu = {pid: r["cpu"] for pid, r in seen.items()}
        time.sleep(0.25)
    reader.join(timeout=10)
    if sim_end is None:
        sim_end = max(r["last"] for r in seen.values())
        flight_cpu = {pid: r["cpu"] for pid, r in seen.items()}
    t_track = marks.get("tracking")
    rows = []
    for pid, r in seen.items():
        life = r["last"] - r["first"]
        flight = None
        if t_track is not None and pid in at_tracking:
            span = sim_end - t_track
            flight = ((flight_cpu.get(pid, r["cpu"]) - at_tracking[pid]), span)
        rows.append({"role": r["role"], "cpu": r["cpu"], "life": life, "flight": flight})
    return {"rows": rows, "code": proc.returncode, "output": lines, "bag": bag}


def lockstep_split(bag: Path) -> dict[str, np.ndarray] | None:
    """Receive-time gaps in the recorder: pose -> command (controller), command -> next pose (sim)."""
    from quadsafe_ros.transport.bags import read_bag

    recv: dict[str, dict[int, int]] = {"pose": {}, "cmd": {}}
    topic = {f"{NS_SIL}/pose": "pose", f"{NS_SIL}/cmd_pwm": "cmd"}
    try:
        for m in read_bag(bag, list(topic)):
            k = round((m.message.header.stamp.sec + m.message.header.stamp.nanosec * 1e-9) * 1000)
            recv[topic[m.topic]].setdefault(k, m.timestamp)
    except Exception:
        return None
    P, C = recv["pose"], recv["cmd"]
    keys = sorted(k for k in P if k in C)
    if len(keys) < 10:
        return None
    step = int(np.median(np.diff(keys)))
    ctl = np.array([C[k] - P[k] for k in keys]) / 1e6
    sim = np.array([P[k + step] - C[k] for k in keys if k + step in P]) / 1e6
    return {"controller": ctl, "sim": sim}


NS_SIL = "/cf1"


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_graph", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 s per rate instead of 10")
    p.add_argument("--duration", type=float, default=None, help="seconds of poses per rate (default 10)")
    p.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0])
    p.add_argument("--profile", action="store_true", help="also profile the controller at the fastest rate")
    p.add_argument("--sil", default="lab", help="scenario of the CPU run (default lab)")
    p.add_argument("--no-sil", action="store_true", help="skip the CPU-per-node SIL run")
    p.add_argument("--domain", type=int, default=None, help=f"DDS domain (default $ROS_DOMAIN_ID or {DEFAULT_DOMAIN})")
    p.add_argument("--role", choices=["echo"], help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.role == "echo":
        return role_echo()
    from quadsafe_ros.cli._processes import loopback_environment

    duration = a.duration if a.duration is not None else (3.0 if a.quick else 10.0)
    domain = a.domain if a.domain is not None else int(os.environ.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN))
    with tempfile.TemporaryDirectory(prefix="bench-graph-") as tmp:
        work = Path(tmp)
        env, where = loopback_environment(domain)
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "QUADSAFE_TRANSPORT"):
            os.environ[key] = env[key]  # this process is the mocap/planner end of the graph
        print("Node graph over DDS: pose -> controller_node (own process) -> MotorPwm, and CPU per node in SIL")
        print(f"  {describe_run(env, where)}")
        print(f"\n1. pose-in to PWM-out latency, {duration:g} s per rate (publish() to the MotorPwm callback)")
        rows = []
        for rate in a.rates:
            for echo in (True, False):
                r = latency_case(rate, duration, env, work, None, echo=echo)
                rows.append(r)
                print(
                    f"  done: {r['case']} {rate:g} Hz: median {r['median']:.3f} ms, p99 {r['p99']:.3f} ms", flush=True
                )
        head = f"  {'through':<11} {'rate Hz':>8} {'sent Hz':>8} {'poses':>6} {'answered':>9} {'median ms':>10} {'p90 ms':>7} {'p99 ms':>7} {'max ms':>7}"
        print(head)
        for r in rows:
            print(
                f"  {r['case']:<11} {r['rate']:>8g} {r['achieved']:>8.1f} {r['sent']:>6} {r['answered']:>9} {r['median']:>10.3f}"
                f" {r['p90']:>7.3f} {r['p99']:>7.3f} {r['max']:>7.3f}"
            )
        print("  echo: a process answering each pose at once (the DDS round trip, nothing computed)")
        ctl_rows = [r for r in rows if r["case"] == "controller"]
        for r in ctl_rows:
            e = next(x for x in rows if x["case"] == "echo" and x["rate"] == r["rate"])
            print(
                f"  controller at {r['rate']:g} Hz adds {r['median'] - e['median']:.3f} ms (median) and "
                f"{r['p99'] - e['p99']:.3f} ms (p99) to the round trip; ratio of medians {r['median'] / e['median']:.2f}"
            )
        fastest = max(ctl_rows, key=lambda r: r["rate"])
        verdict = "met" if fastest["p99"] < 2.0 else "MISSED"
        print(f"  goal p99 < 2 ms at {fastest['rate']:g} Hz: {verdict} ({fastest['p99']:.3f} ms)")
        if a.profile:
            prof = work / "controller.prof"
            latency_case(fastest["rate"], duration, env, work, prof)
            print(f"\n  profile of the controller process at {fastest['rate']:g} Hz ({duration:g} s):")
            print_profile(prof)
        if not a.no_sil:
            print(f"\n2. CPU per process during `quadsafe sil {a.sil}` (user+system s from /proc; 1.0 = one core)")
            res = sil_cpu(a.sil, env, work)
            speed = next((ln.strip() for ln in res["output"] if ln.strip().startswith("duration")), "")
            print(f"  sil exit code {res['code']}; {speed}")
            print(
                f"  {'process':<26} {'CPU s':>7} {'life s':>7} {'CPU/wall':>9} {'flight CPU s':>13} {'flight s':>9} {'CPU/wall':>9}"
            )
            for r in sorted(res["rows"], key=lambda r: r["role"]):
                fl = r["flight"]
                flight = (
                    f"{fl[0]:>13.2f} {fl[1]:>9.2f} {fl[0] / fl[1]:>9.2f}"
                    if fl and fl[1] > 0
                    else f"{'-':>13} {'-':>9} {'-':>9}"
                )
                print(
                    f"  {r['role']:<26} {r['cpu']:>7.2f} {r['life']:>7.2f} {r['cpu'] / max(r['life'], 1e-9):>9.2f} {flight}"
                )
            split = lockstep_split(res["bag"])
            if split is not None:
                print("  lockstep cycle, from the recorder's receive times (ms): median / p90 / p99")
                for name, what in (("controller", "pose -> its command"), ("sim", "command -> next pose")):
                    q = np.percentile(split[name], [50, 90, 99])
                    print(f"    {what:<22} ({name}): {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f}")
            if res["code"] != 0:
                print("\n".join(res["output"][-20:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
