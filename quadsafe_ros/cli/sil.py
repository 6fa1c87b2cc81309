"""``quadsafe sil``: fly a scenario in software-in-the-loop, the node suite as separate processes over DDS.

    quadsafe sil SCENARIO.yaml|NAME --bag DIR [--namespace /cf1] [--domain N]
    quadsafe sil --roster ROSTER.yaml|NAME --bag DIR ...   (several vehicles: cli/sil_fleet.py)
                 [--gains GAINS.json] [--plan PLAN.json] [--real-time-factor X]
                 [--timeout S] [--seed S] [--mode onboard|offboard] [--noise POS[,ATT]]
                 [--latency S] [--dropout P] [--pose-rate HZ] [--hold S] [--log-dir DIR]
                 [--manual-go] [-p NODE:NAME:=VALUE ...]
                 [--rclpy NODE[,NODE...] [--rclpy-setup SCRIPT ...] [--rclpy-python PYTHON]]

The loop flown is the scenario's (``loop:``, LoopParams; the defaults describe the lab):
by default the hardware's own, ``onboard``: the controller streams full-state setpoints
(cmd_full_state) and the sim flies the Crazyflie firmware's Lee controller at the firmware
rate on a gyro and an estimate from the mocap poses, which come at the loop's pose rate,
latency and noise. ``--mode``, ``--noise``, ``--latency`` and ``--pose-rate`` override
the scenario's values.

What runs (each node a process ``python -m quadsafe_ros node <name> --ros-args ...``, the
command ``ros2 run`` takes, on Cyclone DDS pinned to loopback):

1. the bag recorder (in this process: every topic, as ``ros2 bag record -a``, into an
   MCAP rosbag2 at ``--bag``), and a small status listener;
2. sim_node (publishes /clock, lockstep: each pose waits for the command answering it;
   ``-p sim:lockstep:=false`` with ``--real-time-factor 1`` runs it free, in real time),
   controller_node and monitor_node, all on sim time (``use_sim_time``); the planner
   is started once the recorder has subscribed to their topics, so the bag holds the
   flight from the first pose;
3. planner_node: plans the scenario (or loads ``--plan``), verifies and publishes the
   latched tube and trajectory; the sim places the vehicle at p_d(0), the controller
   hovers there until the certified initial-state gate (4.62) holds, then tracks.

A mixed graph: ``--rclpy controller,monitor`` runs those nodes under real rclpy (the
interpreter and environment that ``--rclpy-setup`` scripts, e.g. /opt/ros/jazzy/setup.bash,
give), the rest on the DDS backend, over Cyclone DDS on the one domain (cli/sil_rclpy.py).
An interpreter that cannot import rclpy there is refused before anything starts.

Operator control (issue 12): the controller arms only on the operator's go. The SIL sends
it (the controller's ``auto_go``) unless ``--manual-go``: then run ``quadsafe go
--namespace NS`` (printed, with the DDS environment it needs) once the plan is up.
Liveness timeouts (the controller's wall-clock pose watchdog floor, its monitor heartbeat
timeout, the monitor's controller timeout) are LIVENESS_TIMEOUT_S here, as long as the
sim's lockstep wait: a loaded machine may starve a process that long.

Time: the graph runs on sim time as fast as the lockstep loop goes
(``--real-time-factor 0``, the default) or paced at X sim seconds per wall second.
Nothing of the mission is shortened: the whole trajectory is flown, then the final
point is held for ``--hold`` sim seconds (the vehicle rests in the target).

The end: when the controller's trajectory time reaches T + hold; after a failsafe,
once its descent is over; when a node exits by itself (a crash: its last log lines are
printed); on ``--timeout`` wall seconds; or on Ctrl-C / SIGTERM. Then the sim is stopped
first (the flight record ends at rest), the other nodes next (SIGTERM; the controller
publishes its stop command), stragglers killed, and the recorder closes the bag last,
once every message the nodes sent has arrived. The summary (``quadsafe report`` prints
the same) is computed from the bag.

DDS: the processes talk over Cyclone DDS with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(``--discovery-range``; whatever the environment says: every node runs on this machine),
configured as rmw_cyclonedds does plus a loopback pin (no multicast, unicast to localhost,
advertised and sent from 127.0.0.1; docs/lab_network.md), on ``--domain`` (default
$ROS_DOMAIN_ID or 0). A CYCLONEDDS_URI set is combined after that, as rmw_cyclonedds
combines it; ``--discovery-range SUBNET`` lets ``ros2 topic echo`` on another machine
watch the flight.

Exit status: 0 mission accomplished; 1 target not reached, a bound violated, a failsafe,
a node crashed or the timeout; 2 bad input; 130 interrupted (the bag is complete).
Node logs go to ``--log-dir`` (default: the bag's parent folder) as ``<node>.log``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadsafe_ros.cli import sil_rclpy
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
from quadsafe_ros.transport.discovery_options import DISCOVERY_RANGES

ROLES = ("sim", "controller", "monitor")  # started before the planner


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", default=None, help="scenario YAML file, or a shipped scenario name (seed_5m, lab)"
    )
    parser.add_argument("--bag", required=True, help="bag directory to create (must not exist)")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace an existing bag directory (only one holding just a bag)"
    )
    parser.add_argument("--namespace", default="/cf1", help="the vehicle's namespace (default /cf1)")
    parser.add_argument("--domain", type=int, default=None, help="DDS domain id (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument(
        "--discovery-range",
        choices=DISCOVERY_RANGES,
        default="LOCALHOST",
        help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST: the graph stays on this host)",
    )
    parser.add_argument("--gains", default=None, help="GAINS.json to plan with (default: the planner tunes, 4.63)")
    parser.add_argument("--plan", default=None, help="PLAN.json to fly (default: the planner plans now)")
    parser.add_argument(
        "--real-time-factor",
        type=float,
        default=0.0,
        help="sim seconds per wall second (default 0: as fast as the lockstep loop goes)",
    )
    parser.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit of the run, s (default 600)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sim's noise and dropouts (default 0)")
    parser.add_argument(
        "--mode",
        choices=("onboard", "offboard"),
        default=None,
        help="onboard: full-state setpoints, the firmware's Lee flies (the hardware default); offboard: "
        "thrust/torque from the ground (default: the scenario's loop.mode)",
    )
    parser.add_argument(
        "--link",
        choices=("direct", "crazyswarm2"),
        default="direct",
        help="direct: the sim takes the controller's commands; crazyswarm2: the sim also plays crazyflie_server "
        "and the controller runs in client mode (parameters, arm, /poses, notify_setpoints_stop + land; onboard)",
    )
    parser.add_argument(
        "--noise",
        default=None,
        metavar="POS[,ATT]",
        help="mocap noise bounds: position per axis [m] and attitude angle [rad], e.g. 0.0005,0.001, drawn inside "
        "them (-p sim:noise_distribution:=gaussian: standard deviations instead) "
        "(default: the scenario's loop.position_noise, loop.attitude_noise)",
    )
    parser.add_argument(
        "--latency", type=float, default=None, help="pose latency, s (default: the scenario's loop.latency)"
    )
    parser.add_argument("--dropout", type=float, default=0.0, help="probability a pose is lost (default 0)")
    parser.add_argument(
        "--pose-rate", type=float, default=None, help="pose (mocap) rate, Hz (default: the scenario's loop.pose_rate)"
    )
    parser.add_argument(
        "--hold", type=float, default=1.0, help="sim seconds to hold the final point after T (default 1)"
    )
    parser.add_argument("--log-dir", default=None, help="node logs (default: the bag's parent folder)")
    parser.add_argument(
        "--manual-go",
        action="store_true",
        help="wait for the operator's go (quadsafe go --namespace NS) instead of sending it automatically",
    )
    parser.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="extra node parameter, e.g. controller:arm_hold_s:=1.0 (repeatable)",
    )
    sil_rclpy.add_arguments(parser)


def _noise(text: str | None, default: tuple[float, float]) -> tuple[float, float]:
    if text is None:
        return default
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ParameterError("--noise", f"expected POS or POS,ATT (numbers), got {text!r}") from None
    if len(values) not in (1, 2) or any(not (v >= 0.0 and v < 1.0) for v in values):
        raise ParameterError("--noise", f"expected 1 or 2 noise bounds in [0, 1), got {text!r}")
    return values[0], values[1] if len(values) == 2 else 0.0


def _extra_params(items: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for item in items:
        node, sep, rest = item.partition(":")
        if not sep or node not in (*ROLES, "planner") or ":=" not in rest:
            raise ParameterError(
                "-p", f"expected NODE:NAME:=VALUE with NODE in planner, sim, controller, monitor; got {item!r}"
            )
        out.setdefault(node, []).extend(["-p", rest])
    return out


def _remove_old_bag(bag: Path) -> None:
    """Delete ``bag`` if it holds a rosbag2 bag and nothing else (never a folder of other files)."""
    import shutil

    if not bag.is_dir():
        raise ParameterError("--bag", f"{bag} exists and is not a bag directory: not overwriting it")
    files = list(bag.iterdir())
    others = sorted(f.name for f in files if not (f.is_file() and (f.name == "metadata.yaml" or f.suffix == ".mcap")))
    if others:
        raise ParameterError("--bag", f"{bag} holds more than a bag ({others[:3]}): not overwriting it")
    shutil.rmtree(bag)


def _abs(path: str | None) -> str:
    return "" if not path else str(Path(path).resolve())


def _check_positive(name: str, value: float, *, zero: bool = False) -> None:
    if not (value == value and value != float("inf")) or value < 0.0 or (value == 0.0 and not zero):
        raise ParameterError(name, f"must be {'>= 0' if zero else '> 0'} and finite, got {value!r}")


class RunSetup(NamedTuple):
    """The checked options of a SIL run and the graph's environment (:func:`prepare_run`), unpacked by its callers."""

    position_noise: float
    attitude_noise: float
    extra: dict[str, list[str]]
    domain: int
    bag: Path
    log_dir: Path
    env: dict[str, str]
    dds_where: str


def prepare_run(args: argparse.Namespace, loop: Any, files: tuple[tuple[str, str | None], ...]) -> RunSetup:
    """Check the options shared by ``quadsafe sil`` and ``--roster`` (every check before anything is
    created or removed), then prepare the bag and log folders and this process's DDS environment."""
    from quadsafe_ros.cli._processes import loopback_environment
    from quadsafe_ros.files.outputs import check_output_folder
    from quadsafe_ros.transport import domain_id_from_env

    for name in ("real_time_factor", "latency", "dropout", "hold"):
        _check_positive(f"--{name.replace('_', '-')}", getattr(args, name), zero=True)
    for name in ("timeout", "pose_rate"):
        _check_positive(f"--{name.replace('_', '-')}", getattr(args, name))
    pos_noise, att_noise = _noise(args.noise, (loop.position_noise, loop.attitude_noise))
    extra = _extra_params(args.param)
    for flag, path in files:
        if path and not Path(path).is_file():
            raise ParameterError(flag, f"{path}: no such file")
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
        _remove_old_bag(bag)  # --overwrite: only a folder that holds just a bag
    log_dir.mkdir(parents=True, exist_ok=True)
    env, dds_where = loopback_environment(domain, args.discovery_range)
    # This process records and listens on the same graph: the same configuration and domain.
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "QUADSAFE_TRANSPORT"):
        os.environ[key] = env[key]
    return RunSetup(pos_noise, att_noise, extra, domain, bag, log_dir, env, dds_where)


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.cli._processes import NodeProcess, node_command
    from quadsafe_ros.files.scenario import load_scenario

    if args.scenario is None:
        raise ParameterError("scenario", "give a scenario file or shipped name (or --roster for several vehicles)")
    scenario = load_scenario(args.scenario)
    loop = scenario.loop
    if args.latency is None:
        args.latency = loop.latency
    if args.pose_rate is None:
        args.pose_rate = loop.pose_rate
    if args.mode is None:
        args.mode = loop.mode
    if args.link == "crazyswarm2" and args.mode != "onboard":
        raise ParameterError("--link", "crazyswarm2 streams full-state setpoints: it needs --mode onboard")
    v = scenario.vehicle
    J = np.asarray(v.J, dtype=float)
    if np.any(np.diag(np.diag(J)) != J):
        raise ParameterError(
            "scenario.vehicle.inertia", "sim_node simulates a diagonal inertia only (its inertia_diagonal)"
        )
    rclpy_nodes, rcl = sil_rclpy.prepare_rclpy(args, (*ROLES, "planner"))
    pos_noise, att_noise, extra, domain, bag, log_dir, env, dds_where = prepare_run(
        args, loop, (("--gains", args.gains), ("--plan", args.plan))
    )
    ns = "/" + args.namespace.strip("/")
    scenario_arg = scenario.source if Path(scenario.source).is_file() else args.scenario
    sim_time = {"use_sim_time": True}
    params: dict[str, dict[str, Any]] = {
        "planner": {**sim_time, "scenario": scenario_arg, "gains_file": _abs(args.gains), "plan_file": _abs(args.plan)},
        "sim": {
            "scenario": scenario_arg,
            "command_source": "full_state" if args.mode == "onboard" else "thrust_torque",
            "publish_clock": True,
            "lockstep": True,
            "real_time_factor": float(args.real_time_factor),
            # Sim time stands still while the sim waits, so a long wait costs nothing but wall
            # time; a short one would let a starved controller (a loaded machine) miss poses.
            "lockstep_timeout_s": LOCKSTEP_TIMEOUT_S,
            "pose_rate": float(args.pose_rate),
            "mass": v.mass,
            "inertia_diagonal": [float(x) for x in J.diagonal()],
            "gravity": v.gravity,
            "arm_length": v.arm_length,
            "torque_to_thrust": v.torque_to_thrust,
            "kappa_pwm": v.kappa_pwm,
            "position_noise": pos_noise,
            "attitude_noise": att_noise,
            "latency_s": float(args.latency),
            "dropout_probability": float(args.dropout),
            "seed": int(args.seed),
        },
        "controller": {
            **sim_time,
            "scenario": scenario_arg,
            "mode": args.mode,
            "auto_go": not args.manual_go,
            "real_time_factor": float(args.real_time_factor),
            "wall_pose_timeout_min_s": LIVENESS_TIMEOUT_S,
            "monitor_timeout_s": LIVENESS_TIMEOUT_S,
        },
        "monitor": {**sim_time, "scenario": scenario_arg, "controller_timeout_s": LIVENESS_TIMEOUT_S},
    }
    if args.link == "crazyswarm2":  # the stand-in server and the client mode (issue 13)
        params["sim"]["server"] = "crazyswarm2"
        params["controller"].update(server="crazyswarm2", pose_source="named_pose_array")
    procs = {
        name: NodeProcess(name, node_command(name, ns, params[name], extra.get(name, ())), log_dir / f"{name}.log")
        for name in (*ROLES, "planner")
    }
    sil_rclpy.use_rclpy(procs, rclpy_nodes, rcl, env)
    _say(f"scenario {scenario.name} ({scenario.source}), namespace {ns}, DDS domain {domain}, {dds_where}")
    _say(
        f"loop: {args.mode}"
        + (
            f" (firmware Lee at {loop.firmware_rate:g} Hz, gyro error <= {loop.gyro_noise:g} rad/s)"
            if args.mode == "onboard"
            else ""
        )
        + f", pose {args.pose_rate:g} Hz, latency {args.latency * 1e3:g} ms, mocap noise {pos_noise * 1e3:g} mm / "
        f"{att_noise * 1e3:g} mrad, dropout {args.dropout:g}"
    )
    if rcl is not None:
        _say(rcl.describe(rclpy_nodes) + "; the other nodes on the DDS backend")
    _say(f"bag {bag}, node logs {log_dir}/<node>.log")
    if args.manual_go:
        uri = f"CYCLONEDDS_URI={env['CYCLONEDDS_URI']} " if env.get("CYCLONEDDS_URI") else ""
        _say(f"--manual-go: the controller waits for it: {uri}ROS_DOMAIN_ID={domain} quadsafe go --namespace {ns}")
    topics = ["pose", "odom", "cmd_thrust_torque", "cmd_pwm", "controller_status", "tracking_status"]
    if args.mode == "onboard":
        topics.append("cmd_full_state")
    if args.link == "crazyswarm2":
        topics.append("status")
    needed = {f"{ns}/{t}" for t in topics} | {"/clock"}
    with _Stop() as stop:
        listener = _StatusListener(ns)
        run = fly_graph(args, env, procs, stop, {ns: listener}, needed, bag)
        return _report(args, scenario, bag, ns, procs, run, listener)


def _report(
    args: argparse.Namespace,
    scenario: Any,
    bag: Path,
    ns: str,
    procs: dict[str, Any],
    run: GraphRun,
    listener: _StatusListener,
) -> int:
    from quadsafe_ros.cli.report import load_flight
    from quadsafe_ros.validation.flight_verdict import format_summary, summarize

    complete, unclean = report_processes(procs, run, bag)
    if not complete:
        return 1
    outcome, crashed = run.outcome, run.crashed
    try:
        flight = load_flight(bag, namespace=ns, scenario=scenario)
    except QuadsafeError as exc:
        _say(f"cannot summarise the bag: {exc}")
        return 1
    summary = summarize(flight.log, flight.mission)
    print(format_summary(summary), flush=True)
    T = flight.mission.duration
    pace = "as fast as the lockstep loop goes" if args.real_time_factor == 0 else f"paced at {args.real_time_factor:g}x"
    if summary.speedup is not None:
        pace += f", {summary.speedup:.2f}x real time over the recorded flight"
    if outcome:
        what = f"the run ended early ({outcome}) at trajectory time {max(listener.trajectory_time, 0.0):.2f} s of T = {T:.2f} s"
    else:
        what = f"nothing shortened: the whole trajectory (T = {T:.2f} s) was flown and its end held {args.hold:g} s"
    print(f"  time                sim time ({pace}); {what}", flush=True)
    if outcome.startswith("interrupted"):
        return 130
    return 0 if summary.ok and not outcome and not crashed and not unclean else 1
