"""``quadsafe sil --roster ROSTER``: fly every vehicle of a roster in one software-in-the-loop run.

    quadsafe sil --roster lab_pair --bag DIR [--domain N] [--real-time-factor X] [--timeout S]
                 [--seed S] [--mode onboard|offboard] [--noise POS[,ATT]] [--latency S]
                 [--dropout P] [--pose-rate HZ] [--hold S] [--log-dir DIR] [--gains GAINS.json]
                 [-p NODE:NAME:=VALUE ...]

The graph (each node a process, Cyclone DDS on loopback, as ``quadsafe sil``):

- one sim_node in ``/`` with ``roster``: every vehicle simulated there, on the one ``/clock``,
  in lockstep with all the controllers (``sim_node/fleet.py``);
- per vehicle ``/<name>``: controller_node and monitor_node, each given the vehicle's
  scenario ``ROSTER#<name>`` (its start, target, vehicle and loop);
- one planner_node in ``/`` with ``roster``: the fleet planned once (planning.plan_fleet, the
  tubes kept apart by the summed margins), each vehicle's latched plan in ``/<name>``;
- the bag recorder (every topic, one bag) and a status listener per vehicle.

The run ends when every vehicle has flown its whole trajectory and held its end ``--hold`` s,
or ``FAILSAFE_RECORD_S`` after any vehicle's failsafe, a crash, the timeout or Ctrl-C; the
sim stops first, the bag closes last. Then every vehicle is judged on its own from the bag and
the recorded tubes and ground-truth tracks of every two vehicles are compared
(:func:`quadsafe_ros.cli.report.judge_fleet`, as ``quadsafe report`` does). ``-p`` applies to
the sim (``sim:cf2.seed:=3``: one vehicle), the planner, and every controller or monitor.
Exit status as ``quadsafe sil``: 0 only if every vehicle's mission holds and the tubes are apart.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import quadsafe_ros.cli.sil as sil
from quadsafe_ros.cli.sil import (
    FAILSAFE_RECORD_S,
    LIVENESS_TIMEOUT_S,
    LOCKSTEP_TIMEOUT_S,
    NEVER_ARMED_S,
    STATE_NAMES,
    SUBSCRIBE_TIMEOUT_S,
    _abs,
    _check_positive,
    _extra_params,
    _noise,
    _RecorderThread,
    _remove_old_bag,
    _say,
    _StatusListener,
    _Stop,
)
from quadsafe_ros.errors import ParameterError, QuadsafeError

__all__ = ["add_arguments", "run", "run_fleet"]

VEHICLE_TOPICS = ("pose", "odom", "controller_status", "tracking_status")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``quadsafe sil``'s arguments (cli/sil.py) and ``--roster``."""
    sil.add_arguments(parser)
    parser.add_argument(
        "--roster", default=None, help="fly every vehicle of a roster file or shipped roster (lab_pair) instead"
    )


def run(args: argparse.Namespace) -> int:
    """``quadsafe sil``: a roster's vehicles with ``--roster``, else one vehicle (cli/sil.py)."""
    if getattr(args, "roster", None) is None:
        return sil.run(args)
    return run_fleet(args)


def run_fleet(args: argparse.Namespace) -> int:
    from quadsafe_ros.cli._processes import NodeProcess, loopback_environment, node_command
    from quadsafe_ros.files.outputs import check_output_folder
    from quadsafe_ros.files.roster import load_roster, resolve_roster
    from quadsafe_ros.transport import domain_id_from_env

    if args.scenario is not None:
        raise ParameterError("--roster", "flies the roster's scenarios: give no SCENARIO with it")
    if args.plan:
        raise ParameterError("--plan", "a roster is planned as a fleet by the planner (no --plan with --roster)")
    path = resolve_roster(args.roster)
    roster = load_roster(path)
    first = roster.vehicles[0].scenario
    loop = first.loop
    args.latency = loop.latency if args.latency is None else args.latency
    args.pose_rate = loop.pose_rate if args.pose_rate is None else args.pose_rate
    args.mode = loop.mode if args.mode is None else args.mode
    for name in ("real_time_factor", "latency", "dropout", "hold"):
        _check_positive(f"--{name.replace('_', '-')}", getattr(args, name), zero=True)
    for name in ("timeout", "pose_rate"):
        _check_positive(f"--{name.replace('_', '-')}", getattr(args, name))
    pos_noise, att_noise = _noise(args.noise, (loop.position_noise, loop.attitude_noise))
    extra = _extra_params(args.param)
    if args.gains and not Path(args.gains).is_file():
        raise ParameterError("--gains", f"{args.gains}: no such file")
    domain = args.domain if args.domain is not None else domain_id_from_env()
    if not 0 <= domain <= 232:
        raise ParameterError("--domain", f"must be a DDS domain id in 0..232, got {domain}")
    bag = Path(args.bag)
    if bag.exists() and not args.overwrite:
        raise ParameterError("--bag", f"{bag} already exists (choose another directory, or --overwrite)")
    if not bag.exists():
        check_output_folder(bag, "--bag")
    log_dir = Path(args.log_dir) if args.log_dir else bag.resolve().parent
    check_output_folder(log_dir, "--log-dir")
    if bag.exists():
        _remove_old_bag(bag)
    log_dir.mkdir(parents=True, exist_ok=True)
    env, dds_where = loopback_environment(domain, args.discovery_range)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "QUADSAFE_TRANSPORT"):
        os.environ[key] = env[key]

    sim_time = {"use_sim_time": True}
    roster_arg = str(path)
    procs: dict[str, Any] = {}
    sim_params = {
        "roster": roster_arg,
        "command_source": "full_state" if args.mode == "onboard" else "thrust_torque",
        "publish_clock": True,
        "lockstep": True,
        "real_time_factor": float(args.real_time_factor),
        "lockstep_timeout_s": LOCKSTEP_TIMEOUT_S,
        "pose_rate": float(args.pose_rate),
        "position_noise_std": pos_noise,
        "attitude_noise_std": att_noise,
        "latency_s": float(args.latency),
        "dropout_probability": float(args.dropout),
        "seed": int(args.seed),
    }
    procs["sim"] = NodeProcess("sim", node_command("sim", "/", sim_params, extra.get("sim", ())), log_dir / "sim.log")
    for v in roster.vehicles:
        ref = v.scenario.source
        ctl = {
            **sim_time,
            "scenario": ref,
            "mode": args.mode,
            "auto_go": not args.manual_go,
            "real_time_factor": float(args.real_time_factor),
            "wall_pose_timeout_min_s": LIVENESS_TIMEOUT_S,
            "monitor_timeout_s": LIVENESS_TIMEOUT_S,
        }
        mon = {**sim_time, "scenario": ref, "controller_timeout_s": LIVENESS_TIMEOUT_S}
        for role, params in (("controller", ctl), ("monitor", mon)):
            key = f"{role}_{v.name}"
            cmd = node_command(role, v.namespace, params, extra.get(role, ()))
            procs[key] = NodeProcess(key, cmd, log_dir / f"{key}.log")
    planner = {**sim_time, "roster": roster_arg, "gains_file": _abs(args.gains)}
    procs["planner"] = NodeProcess(
        "planner", node_command("planner", "/", planner, extra.get("planner", ())), log_dir / "planner.log"
    )
    _say(
        f"roster {roster.name} ({path}): {', '.join(roster.names)}; DDS domain {domain}, {dds_where}; "
        f"loop {args.mode}, pose {args.pose_rate:g} Hz, latency {args.latency * 1e3:g} ms"
    )
    _say(f"bag {bag}, node logs {log_dir}/<node>.log")
    if args.manual_go:
        uri = f"CYCLONEDDS_URI={env['CYCLONEDDS_URI']} " if env.get("CYCLONEDDS_URI") else ""
        _say(f"--manual-go: the controllers wait for it: {uri}ROS_DOMAIN_ID={domain} quadsafe go --all")
    with _Stop() as stop:
        return _fly(args, roster, bag, env, procs, stop)


def _fly(
    args: argparse.Namespace, roster: Any, bag: Path, env: dict[str, str], procs: dict[str, Any], stop: _Stop
) -> int:
    from quadsafe_ros.cli._processes import stop_all

    wall0 = time.monotonic()
    recorder = _RecorderThread(bag, int(env["ROS_DOMAIN_ID"]))
    recorder.start()
    listeners = {v.name: _StatusListener(v.namespace) for v in roster.vehicles}
    outcome = ""
    crashed: list[str] = []
    try:
        group = 0
        for name, p in procs.items():
            if name != "planner":
                p.start(env, process_group=group)
                group = group or p.pid
        topics = [*VEHICLE_TOPICS, "cmd_full_state" if args.mode == "onboard" else "cmd_thrust_torque"]
        needed = {f"{v.namespace}/{t}" for v in roster.vehicles for t in topics} | {"/clock"}
        deadline = time.monotonic() + SUBSCRIBE_TIMEOUT_S
        while not recorder.has(needed):
            for ls in listeners.values():
                ls.spin_once(0.02)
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
                _say(f"sim, controllers and monitors up ({time.monotonic() - wall0:.1f} s); planner started")
                outcome, crashed = _wait(args, listeners, procs, recorder, stop, wall0)
    finally:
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
    return _report(args, roster, bag, procs, codes, crashed, outcome, recorder, time.monotonic() - wall0)


def _wait(
    args: argparse.Namespace,
    listeners: dict[str, _StatusListener],
    procs: dict[str, Any],
    recorder: _RecorderThread,
    stop: _Stop,
    wall0: float,
) -> tuple[str, list[str]]:
    """Until every vehicle is done (or one fails safe, a node crashes, the timeout, Ctrl-C)."""
    hold = float(args.hold)
    last: dict[str, int | None] = dict.fromkeys(listeners)
    while True:
        for ls in listeners.values():
            ls.spin_once(0.01)
        crashed = [n for n, p in procs.items() if p.proc is not None and p.poll() is not None]
        if crashed:
            return "a node exited by itself", crashed
        if recorder.error is not None:
            return f"the recorder failed: {recorder.error}", []
        if stop.requested.is_set():
            return f"interrupted ({stop.signal_name})", []
        now = time.monotonic()
        if now - wall0 > args.timeout:
            return f"wall-clock timeout ({args.timeout:g} s)", []
        done = 0
        for name, ls in listeners.items():
            if ls.state != last[name] and ls.state is not None:
                last[name] = ls.state
                _say(f"{name}: controller {STATE_NAMES.get(ls.state, ls.state)} at sim time {ls.stamp:.2f} s")
            if ls.failsafe_at is not None and ls.stamp is not None:
                if ls.stamp >= ls.failsafe_at + FAILSAFE_RECORD_S:
                    return f"{name}: failsafe: {ls.failsafe_detail}", []
            elif ls.duration is not None and ls.trajectory_time >= ls.duration + hold:
                done += 1
            elif ls.duration is not None and _never_armed(ls):
                return f"{name}: never armed within {NEVER_ARMED_S:g} s + T of sim time", []
        if done == len(listeners):
            return "", []


def _never_armed(ls: _StatusListener) -> bool:
    """The certified initial-state gate did not hold within NEVER_ARMED_S + T of sim time."""
    if ls.duration is None or ls.stamp is None or ls.first_stamp is None or ls.tracking_since is not None:
        return False
    return ls.stamp - ls.first_stamp > NEVER_ARMED_S + ls.duration


def _report(
    args: argparse.Namespace,
    roster: Any,
    bag: Path,
    procs: dict[str, Any],
    codes: dict[str, int | None],
    crashed: list[str],
    outcome: str,
    recorder: _RecorderThread,
    wall: float,
) -> int:
    from quadsafe_ros.cli.report import judge_fleet

    for name in crashed:
        p = procs[name]
        _say(f"{name} exited by itself with code {p.poll()}; last lines of {p.log_path}:")
        for line in p.tail(15):
            print(f"    {line}", flush=True)
    unclean = {n: c for n, c in codes.items() if procs[n].proc is not None and c not in (0, None) and n not in crashed}
    if unclean:
        _say(f"nodes that did not stop cleanly (exit codes): {unclean}")
    if not (bag / "metadata.yaml").exists():
        _say(f"no complete bag at {bag}")
        return 1
    total = recorder.stats.total if recorder.stats else "?"
    _say(f"bag closed: {bag} ({total} messages), total wall time {wall:.1f} s")
    try:
        ok, lines, _ = judge_fleet(
            bag,
            [v.namespace for v in roster.vehicles],
            scenarios={v.name: v.scenario for v in roster.vehicles},
            clearance=roster.clearance,
        )
    except QuadsafeError as exc:
        _say(f"cannot summarise the bag: {exc}")
        return 1
    print("\n".join(lines), flush=True)
    if outcome:
        _say(f"the run ended early: {outcome}")
    if outcome.startswith("interrupted"):
        return 130
    return 0 if ok and not outcome and not crashed and not unclean else 1
