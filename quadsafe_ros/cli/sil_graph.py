"""The SIL node graph in flight, for one vehicle (``quadsafe sil``) or a roster (cli/sil_fleet.py).

Shared by both: the signal handling (:class:`_Stop`: a first Ctrl-C ends the flight and stops the
graph in order, a second hurries), the controller-status listener per vehicle, the bag recorder
thread, and :func:`fly_graph`: start the nodes (the planner last, once the recorder sees every
topic), fly until every vehicle is done or the run must end, stop the graph (the sim first), and
:func:`report_processes`: what went wrong with the processes and whether the bag is complete.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

__all__ = [
    "FAILSAFE_RECORD_S",
    "GraphRun",
    "LIVENESS_TIMEOUT_S",
    "LOCKSTEP_TIMEOUT_S",
    "NEVER_ARMED_S",
    "STATE_NAMES",
    "SUBSCRIBE_TIMEOUT_S",
    "fly_graph",
    "report_processes",
]

STATE_NAMES = {
    0: "WAITING",
    1: "ARMED",
    2: "TRACKING",
    3: "VIOLATION",
    4: "FAILSAFE",
    5: "READY",
    6: "ABORTING",
    7: "LANDED",
    8: "EMERGENCY",
}
FAILSAFE = 4
ENDS = (FAILSAFE, 7, 8)  # FAILSAFE, LANDED (after an abort), EMERGENCY: latched, the run ends after them
FAILSAFE_RECORD_S = 6.0  # sim seconds recorded after a failsafe (the descent or landing, and resting)
NEVER_ARMED_S = 60.0  # sim seconds (beyond T) to wait for the arming gate before giving up
SUBSCRIBE_TIMEOUT_S = 60.0
LIVENESS_TIMEOUT_S = 5.0  # wall: see the module docstring ("Operator control")
LOCKSTEP_TIMEOUT_S = 5.0  # wall seconds the sim waits for the command answering a pose  # wall: node start-up (imports) and discovery on a loaded machine


class _Stop:
    """SIGINT/SIGTERM on ``quadsafe sil``: the first asks for a clean stop, the next hurries it."""

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.hurry = threading.Event()
        self.signal_name = ""
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _Stop:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.requested.is_set():
            self.hurry.set()
        self.signal_name = signal.Signals(signum).name
        self.requested.set()


class _StatusListener:
    """Follows the controller's status and the trajectory over DDS to decide when the mission ends."""

    def __init__(self, namespace: str) -> None:
        from quadsafe_ros.transport import create_node, qos

        self.node = create_node("sil_status", namespace=namespace, argv=["quadsafe-sil"], backend="dds")
        self.duration: float | None = None
        self.stamp: float | None = None  # latest controller status stamp (sim time)
        self.state: int | None = None
        self.trajectory_time = -1.0
        self.tracking_since: float | None = None
        self.failsafe_at: float | None = None
        self.failsafe_detail = ""
        self.first_stamp: float | None = None
        self.transitions: list[tuple[float, int, str]] = []
        # Best effort: this listener must never slow the graph down (no acknowledgements).
        self.node.create_subscription(
            "quadsafe_msgs/msg/TrackingStatus", "controller_status", self._on_status, qos.SENSOR_DATA
        )
        self.node.create_subscription(
            "quadsafe_msgs/msg/BezierTrajectory", "trajectory", self._on_trajectory, qos.LATCHED
        )

    def _on_trajectory(self, msg: Any) -> None:
        self.duration = float(sum(float(d) for d in msg.durations))

    def _on_status(self, msg: Any) -> None:
        stamp = float(msg.header.stamp.sec) + float(msg.header.stamp.nanosec) * 1e-9
        state = int(msg.state)
        if self.first_stamp is None:
            self.first_stamp = stamp
        if state != self.state:
            self.transitions.append((stamp, state, str(msg.detail)))
        self.stamp, self.state = stamp, state
        self.trajectory_time = float(msg.trajectory_time)
        if self.tracking_since is None and self.trajectory_time >= 0.0:
            self.tracking_since = stamp - self.trajectory_time
        if state in ENDS and self.failsafe_at is None:
            self.failsafe_at, self.failsafe_detail = stamp, str(msg.detail)

    def spin_once(self, timeout_s: float) -> None:
        self.node.spin_once(timeout_s)

    def shutdown(self) -> None:
        self.node.shutdown()


class _RecorderThread:
    """The BagRecorder (every topic) in a thread of this process; knows which topics it subscribed."""

    def __init__(self, bag: Path, domain_id: int) -> None:
        from quadsafe_ros.transport.bags.recorder import BagRecorder

        self.subscribed: set[str] = set()
        self._lock = threading.Lock()
        self.recorder = BagRecorder(bag, all_topics=True, domain_id=domain_id, on_subscribed=self._on_subscribed)
        self.error: BaseException | None = None
        self.stats: Any = None
        self.thread = threading.Thread(target=self._run, name="bag-recorder", daemon=True)

    def _on_subscribed(self, topic: str, _type: str) -> None:
        with self._lock:
            self.subscribed.add(topic)

    def _run(self) -> None:
        try:
            self.stats = self.recorder.run()
        except BaseException as exc:  # reported by the main thread; the bag is closed by run()'s finally
            self.error = exc

    def start(self) -> None:
        self.thread.start()

    def has(self, topics: set[str]) -> bool:
        with self._lock:
            return topics <= self.subscribed

    def message_count(self) -> int | None:
        return self.recorder.message_count

    def settle_and_stop(self, quiet_s: float = 0.5, limit_s: float = 5.0) -> None:
        """Stop once no message arrived for ``quiet_s`` (at most ``limit_s``), then join (bag closed)."""
        deadline = time.monotonic() + limit_s
        last = self.message_count()
        if last is None:
            time.sleep(1.0)  # no count to watch: give in-flight samples a second on loopback
        else:
            since = time.monotonic()
            while time.monotonic() < deadline and self.thread.is_alive():
                time.sleep(0.05)
                now = self.message_count()
                if now != last:
                    last, since = now, time.monotonic()
                elif time.monotonic() - since >= quiet_s:
                    break
        self.recorder.stop()
        self.thread.join(timeout=60.0)


def _say(text: str) -> None:
    print(f"[quadsafe sil] {text}", flush=True)


@dataclass
class GraphRun:
    """How a SIL flight of the node graph ended (:func:`fly_graph`)."""

    outcome: str  # why it ended early ("" when every vehicle completed)
    crashed: list[str]  # nodes that exited by themselves
    codes: dict[str, int | None]  # every node's exit code
    recorder: _RecorderThread
    wall: float  # s


def fly_graph(
    args: argparse.Namespace,
    env: dict[str, str],
    procs: dict[str, Any],
    stop: _Stop,
    listeners: dict[str, _StatusListener],
    needed: set[str],
    bag: Path,
) -> GraphRun:
    """Start every node but the planner, wait until the recorder sees ``needed``, start the planner,
    fly until every vehicle of ``listeners`` is done (or one fails safe, a node crashes, the
    timeout, Ctrl-C), then stop the graph: one vehicle (``quadsafe sil``) or a roster (sil_fleet)."""
    from quadsafe_ros.cli._processes import stop_all

    wall0 = time.monotonic()
    recorder = _RecorderThread(bag, int(env["ROS_DOMAIN_ID"]))
    recorder.start()
    crashed: list[str] = []
    outcome = ""
    try:
        group = 0
        for name, p in procs.items():
            if name != "planner":
                p.start(env, process_group=group)
                group = group or p.pid
        deadline = time.monotonic() + SUBSCRIBE_TIMEOUT_S
        while not recorder.has(needed):
            for ls in listeners.values():
                ls.spin_once(0.05 / len(listeners))
            crashed = [n for n, p in procs.items() if p.proc is not None and p.poll() is not None]
            if crashed or stop.requested.is_set() or time.monotonic() > deadline or recorder.error is not None:
                break
        if crashed:
            outcome = "a node exited during start-up"
        elif recorder.error is not None:
            outcome = f"the recorder failed: {recorder.error}"
        elif not stop.requested.is_set():
            if not recorder.has(needed):
                outcome = f"the recorder did not see every node's topics within {SUBSCRIBE_TIMEOUT_S:g} s"
            else:
                procs["planner"].start(env, process_group=group)
                up = ", ".join(n for n in procs if n != "planner")
                _say(f"{up} up, recorder subscribed ({time.monotonic() - wall0:.1f} s); planner started")
                outcome, crashed = _wait_for_mission(args, listeners, procs, recorder, stop, wall0)
    finally:
        # Stop order: the sim first (the record ends with the vehicle at rest and the other
        # nodes' clocks stop), then the rest (the controller publishes its stop command).
        if stop.hurry.is_set():
            codes = stop_all(list(procs.values()), timeout=2.0)
        else:
            codes = {"sim": procs["sim"].stop(10.0)}
            codes.update(stop_all([p for n, p in procs.items() if n != "sim"], timeout=10.0))
        for ls in listeners.values():
            ls.shutdown()
        recorder.settle_and_stop()
    if stop.requested.is_set() and not outcome:
        outcome = f"interrupted ({stop.signal_name})"
    return GraphRun(outcome, crashed, codes, recorder, time.monotonic() - wall0)


def _wait_for_mission(
    args: argparse.Namespace,
    listeners: dict[str, _StatusListener],
    procs: dict[str, Any],
    recorder: _RecorderThread,
    stop: _Stop,
    wall0: float,
) -> tuple[str, list[str]]:
    """Spin the listeners until the mission ends; returns (why it ended, "" when every vehicle
    completed; crashed nodes). Lines name the vehicle when there are several."""
    hold = float(args.hold)
    last: dict[str, int | None] = dict.fromkeys(listeners)
    while True:
        for ls in listeners.values():
            ls.spin_once(0.05 / len(listeners))
        now = time.monotonic()
        crashed = [n for n, p in procs.items() if p.proc is not None and p.poll() is not None]
        if crashed:
            return "a node exited by itself", crashed
        if recorder.error is not None:
            return f"the recorder failed: {recorder.error}", []
        if stop.requested.is_set():
            return f"interrupted ({stop.signal_name})", []
        if now - wall0 > args.timeout:
            return f"wall-clock timeout ({args.timeout:g} s)", []
        done = 0
        for name, ls in listeners.items():
            who = f"{name}: " if len(listeners) > 1 else ""
            if ls.state != last[name] and ls.state is not None:
                last[name] = ls.state
                _say(
                    f"{who}controller {STATE_NAMES.get(ls.state, ls.state)} at sim time {ls.stamp:.2f} s"
                    f" (wall {now - wall0:.1f} s)"
                )
            T = ls.duration
            if ls.failsafe_at is not None and ls.stamp is not None:
                if ls.stamp >= ls.failsafe_at + FAILSAFE_RECORD_S:
                    return f"{who}failsafe: {ls.failsafe_detail}", []
            elif T is not None and ls.trajectory_time >= T + hold:
                done += 1
            # A gate that never admits the start would otherwise run at full speed until the timeout.
            elif T is not None and ls.tracking_since is None and _waited_too_long(ls, T):
                return (
                    f"{who}never armed: the certified initial-state gate did not hold within "
                    f"{NEVER_ARMED_S:g} s + T of sim time",
                    [],
                )
        if done == len(listeners):
            return "", []


def _waited_too_long(ls: _StatusListener, T: float) -> bool:
    return ls.stamp is not None and ls.first_stamp is not None and ls.stamp - ls.first_stamp > NEVER_ARMED_S + T


def report_processes(procs: dict[str, Any], run: GraphRun, bag: Path) -> tuple[bool, dict[str, int | None]]:
    """Say which nodes crashed (with their logs' last lines) or did not stop cleanly, and whether
    the bag is complete; returns (bag complete, the unclean exits)."""
    for name in run.crashed:
        p = procs[name]
        _say(f"{name} exited by itself with code {p.poll()}; last lines of {p.log_path}:")
        for line in p.tail(15):
            print(f"    {line}", flush=True)
    unclean: dict[str, int | None] = {
        n: c for n, c in run.codes.items() if procs[n].proc is not None and c not in (0, None) and n not in run.crashed
    }
    if unclean:
        _say(f"nodes that did not stop cleanly (exit codes): {unclean}")
    if run.recorder.error is not None:
        _say(f"the recorder failed: {run.recorder.error}")
    if not (bag / "metadata.yaml").exists():
        _say(f"no complete bag at {bag}")
        return False, unclean
    total = run.recorder.stats.total if run.recorder.stats else "?"
    _say(f"bag closed: {bag} ({total} messages), total wall time {run.wall:.1f} s")
    return True, unclean
