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
from pathlib import Path
from typing import Any

import quadsafe_ros.cli.sil as sil
from quadsafe_ros.cli import sil_rclpy
from quadsafe_ros.cli.sil import _abs, prepare_run
from quadsafe_ros.cli.sil_graph import (
    LIVENESS_TIMEOUT_S,
    LOCKSTEP_TIMEOUT_S,
    GraphRun,
    _say,
    _StatusListener,
    _Stop,
    fly_graph,
    report_processes,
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
    from quadsafe_ros.cli._processes import NodeProcess, node_command
    from quadsafe_ros.files.roster import load_roster, resolve_roster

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
    rclpy_nodes, rcl = sil_rclpy.prepare_rclpy(args, (*sil.ROLES, "planner"))
    pos_noise, att_noise, extra, domain, bag, log_dir, env, dds_where = prepare_run(
        args, loop, (("--gains", args.gains),)
    )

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
        "position_noise": pos_noise,
        "attitude_noise": att_noise,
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
    sil_rclpy.use_rclpy(procs, rclpy_nodes, rcl, env)
    if rcl is not None:
        _say(rcl.describe(rclpy_nodes) + "; the other nodes on the DDS backend")
    _say(
        f"roster {roster.name} ({path}): {', '.join(roster.names)}; DDS domain {domain}, {dds_where}; "
        f"loop {args.mode}, pose {args.pose_rate:g} Hz, latency {args.latency * 1e3:g} ms"
    )
    _say(f"bag {bag}, node logs {log_dir}/<node>.log")
    if args.manual_go:
        uri = f"CYCLONEDDS_URI={env['CYCLONEDDS_URI']} " if env.get("CYCLONEDDS_URI") else ""
        _say(f"--manual-go: the controllers wait for it: {uri}ROS_DOMAIN_ID={domain} quadsafe go --all")
    topics = [*VEHICLE_TOPICS, "cmd_full_state" if args.mode == "onboard" else "cmd_thrust_torque"]
    needed = {f"{v.namespace}/{t}" for v in roster.vehicles for t in topics} | {"/clock"}
    with _Stop() as stop:
        listeners = {v.name: _StatusListener(v.namespace) for v in roster.vehicles}
        run = fly_graph(args, env, procs, stop, listeners, needed, bag)
        return _report(roster, bag, procs, run)


def _report(roster: Any, bag: Path, procs: dict[str, Any], run: GraphRun) -> int:
    from quadsafe_ros.cli.report import judge_fleet

    complete, unclean = report_processes(procs, run, bag)
    if not complete:
        return 1
    outcome, crashed = run.outcome, run.crashed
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
