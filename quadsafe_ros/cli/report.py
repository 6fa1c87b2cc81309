"""``quadsafe report``: the figures and the reach-avoid verdict of a recorded flight.

    quadsafe report BAG --out DIR [--namespace /cf1] [--scenario SCENARIO | --roster ROSTER] [--t-show S]

Reads a rosbag2 bag (``quadsafe sil``'s, ``quadsafe bag record``'s or ``ros2 bag
record``'s) with the vehicle's ``odom``, the monitor's ``tracking_status``, the
controller's ``controller_status`` and ``cmd_pwm``, and the planner's latched
``trajectory``, ``safe_tube`` and ``markers``; writes into DIR

- ``flight_3d.png``: the flown path (ground truth) inside the safe tube, with the
  obstacles, their inflation by p_safe, the target and the desired trajectory;
- ``errors.png``: ||e_p|| against L_p and the time-varying bound norm_p L(t), and
  ||e_v|| against L_v, over the trajectory time (thesis figure 5.8);
- ``pwm.png``: the four motor PWM commands over time;

and prints the same summary as ``quadsafe sil`` (exit 1 when the mission failed).

The obstacles, target and domain come from ``--scenario`` when given, else from the
planner's markers in the bag (a zero-width obstacle is drawn 5 mm wide there, so its
distances are then up to 2.5 mm short). The namespace is found from the bag's
``.../trajectory`` topic when there is only one.

Several vehicles (a fleet's bag, ``quadsafe sil --roster``): without ``--namespace`` each
vehicle with a ``.../trajectory`` topic is judged on its own, its figures named after it
(``cf1_flight_3d.png``, ``cf1_errors.png``, ...), its summary printed under its name, all of
them in ``fleet.png`` (every tube, its margin and path, top and side views), then
the closest approach of every two vehicles (ground truth, :mod:`quadsafe_ros.validation.fleet_verdict`)
against the roster's clearance; ``--roster`` gives each vehicle's exact scenario and the
clearance. Exit 0 only when every vehicle's mission holds.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.geometry.boxes import Box
from quadsafe_ros.trajectories.bezier import PiecewiseBezier
from quadsafe_ros.validation.flight_verdict import FlightLog, Mission

__all__ = ["RecordedFlight", "add_arguments", "load_flight", "run"]

TRAJECTORY_TYPE = "quadsafe_msgs/msg/BezierTrajectory"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="rosbag2 bag directory")
    parser.add_argument("--out", "-o", required=True, help="directory for the figures (created if needed)")
    parser.add_argument("--namespace", default=None, help="the vehicle's namespace (default: found in the bag)")
    parser.add_argument(
        "--scenario", default=None, help="scenario file or shipped name (default: obstacles from the bag's markers)"
    )
    parser.add_argument(
        "--roster",
        default=None,
        help="a fleet's roster: each vehicle's scenario and the clearance (default: the markers)",
    )
    parser.add_argument(
        "--t-show", type=float, default=None, help="errors figure: only the first S seconds (thesis 5.8 shows 13 s)"
    )


@dataclass(frozen=True)
class RecordedFlight:
    """What a bag holds of one vehicle's mission, as plain data."""

    log: FlightLog
    mission: Mission
    trajectory: PiecewiseBezier
    tube_lower: np.ndarray
    tube_upper: np.ndarray
    start_time: float  # sim time tracking started (None-free: NaN if it never did)


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def vehicle_namespaces(bag: str | Path) -> list[str]:
    """The namespaces of the bag's vehicles (each with a quadsafe_msgs/BezierTrajectory ``.../trajectory``)."""
    from quadsafe_ros.transport.bags import bag_info

    topics = {t.name: t.type for t in bag_info(bag).topics}
    return sorted(t[: -len("/trajectory")] for t, ty in topics.items() if ty == TRAJECTORY_TYPE)


def _namespace(topics: dict[str, str], given: str | None, bag: str | Path = "") -> str:
    if given is not None:
        ns = "/" + given.strip("/")
        return "" if ns == "/" else ns
    found = sorted(t[: -len("/trajectory")] for t, ty in topics.items() if ty == TRAJECTORY_TYPE)
    if len(found) == 1:
        return found[0]
    if not found:
        raise QuadsafeError(f"bag {bag}: no quadsafe_msgs/BezierTrajectory topic (was the planner recorded?)")
    raise QuadsafeError(f"bag {bag}: several vehicles {found}: choose one with --namespace")


def _boxes_from_markers(msg: Any) -> dict[str, list[Box]]:
    """Cube markers per namespace -> boxes (centre +- scale / 2); the domain from its line list."""
    out: dict[str, list[Box]] = {}
    for m in msg.markers:
        ns = str(m.ns)
        if ns == "domain" and len(m.points):
            pts = np.array([[p.x, p.y, p.z] for p in m.points], dtype=float)
            out.setdefault(ns, []).append(Box(tuple(pts.min(axis=0)), tuple(pts.max(axis=0))))  # type: ignore[arg-type]
        elif int(m.type) == 1 and int(m.action) == 0:  # CUBE, ADD
            c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z], dtype=float)
            h = 0.5 * np.array([m.scale.x, m.scale.y, m.scale.z], dtype=float)
            out.setdefault(ns, []).append(Box.from_center_radius(c, h))
    return out


def _trajectory(msg: Any) -> PiecewiseBezier:
    """The curve of a BezierTrajectory (control points (S, Np, D), constant yaw as a 4th row)."""
    S, Np, D = int(msg.num_segments), int(msg.points_per_segment), int(msg.dimension)
    cp = np.asarray(msg.control_points, dtype=float)
    if cp.size != S * Np * D or D not in (3, 4):
        raise QuadsafeError(f"bag: trajectory has {cp.size} control values for {S} x {Np} x {D}")
    c = cp.reshape(S, Np, D)
    psi = float(c[0, 0, 3]) if D == 4 else 0.0
    return PiecewiseBezier(c[:, :, :3], np.asarray(msg.durations, dtype=float), psi=psi)


def load_flight(
    bag: str | Path, *, namespace: str | None = None, scenario: Any = None, counts: dict[str, int] | None = None
) -> RecordedFlight:
    """Read one vehicle's mission from a bag into a :class:`RecordedFlight`.

    ``scenario`` (a loaded Scenario) gives the exact obstacles, target and domain; else they
    come from the planner's markers. ``counts`` overrides the messages per topic (default:
    the bag's metadata).
    """
    from quadsafe_ros.transport.bags import bag_info, mcap_content, read_bag

    info = bag_info(bag)
    mcap_content(info)  # metadata.yaml is not trusted: a missing or corrupt MCAP file is named here
    topics = {t.name: t.type for t in info.topics}
    ns = _namespace(topics, namespace, bag)
    names = {
        k: f"{ns}/{k}"
        for k in ("odom", "tracking_status", "controller_status", "cmd_pwm", "trajectory", "safe_tube", "markers")
    }
    for key in ("odom", "trajectory"):
        if names[key] not in topics:
            raise QuadsafeError(f"bag {bag}: no {names[key]} topic (it has {sorted(topics)})")
    wanted = [t for t in names.values() if t in topics]
    odom: list[tuple[float, Any, Any, int]] = []
    mon: list[Any] = []
    ctl: list[Any] = []
    pwm: list[Any] = []
    latest: dict[str, Any] = {}
    for m in read_bag(bag, wanted):
        msg = m.message
        if m.topic == names["odom"]:
            pp, tw = msg.pose.pose.position, msg.twist.twist.linear
            odom.append((_stamp(msg.header), (pp.x, pp.y, pp.z), (tw.x, tw.y, tw.z), m.timestamp))
        elif m.topic == names["tracking_status"]:
            mon.append(msg)
        elif m.topic == names["controller_status"]:
            ctl.append(msg)
        elif m.topic == names["cmd_pwm"]:
            pwm.append(msg)
        else:
            latest[m.topic] = msg  # latched: the last one is the plan in force
    if names["trajectory"] not in latest:
        raise QuadsafeError(f"bag {bag}: {names['trajectory']} holds no message")
    traj_msg = latest[names["trajectory"]]
    curve = _trajectory(traj_msg)

    if scenario is not None:
        target, obstacles, domain, name = scenario.target, tuple(scenario.obstacles), scenario.domain, scenario.name
    elif names["markers"] in latest:
        boxes = _boxes_from_markers(latest[names["markers"]])
        if not boxes.get("target"):
            raise QuadsafeError(f"bag {bag}: the markers hold no target; pass --scenario")
        target, obstacles = boxes["target"][0], tuple(boxes.get("obstacles", ()))
        domain = boxes["domain"][0] if boxes.get("domain") else None
        name = ns.strip("/") or "vehicle"
    else:
        raise QuadsafeError(f"bag {bag}: no {names['markers']} (obstacles, target); pass --scenario")
    margin = None
    tube_lo = tube_hi = np.zeros((0, 3))
    if names["safe_tube"] in latest:
        tube = latest[names["safe_tube"]]
        c = np.array([[p.x, p.y, p.z] for p in tube.centers], dtype=float).reshape(-1, 3)
        h = np.array([[v.x, v.y, v.z] for v in tube.half_sizes], dtype=float).reshape(-1, 3)
        tube_lo, tube_hi, margin = c - h, c + h, float(tube.margin)

    def status_arrays(rows: Iterable[Any]) -> dict[str, Any]:
        rows = list(rows)
        return {
            "t": [_stamp(r.header) for r in rows],
            "state": [int(r.state) for r in rows],
            "tt": [float(r.trajectory_time) for r in rows],
            **{k: [float(getattr(r, k)) for r in rows] for k in ("e_p", "e_v", "l_p", "l_v", "bound")},
            "detail": tuple(str(r.detail) for r in rows),
        }

    ms, cs = status_arrays(mon), status_arrays(ctl)
    recv = [o[3] for o in odom]
    log = FlightLog(
        odom_t=np.array([o[0] for o in odom]),
        position=np.array([o[1] for o in odom]).reshape(-1, 3),
        speed=np.linalg.norm(np.array([o[2] for o in odom]).reshape(-1, 3), axis=1),
        monitor_t=np.array(ms["t"]),
        monitor_state=np.array(ms["state"], dtype=np.int64),
        e_p=np.array(ms["e_p"]),
        e_v=np.array(ms["e_v"]),
        l_p=np.array(ms["l_p"]),
        l_v=np.array(ms["l_v"]),
        bound=np.array(ms["bound"]),
        monitor_tt=np.array(ms["tt"]),
        controller_t=np.array(cs["t"]),
        controller_state=np.array(cs["state"], dtype=np.int64),
        controller_tt=np.array(cs["tt"]),
        controller_detail=cs["detail"],
        pwm_t=np.array([_stamp(p.header) for p in pwm]),
        pwm=np.array([np.asarray(p.pwm, dtype=np.int64) for p in pwm], dtype=np.int64).reshape(-1, 4),
        pwm_saturated=np.array([bool(p.saturated) for p in pwm], dtype=bool),
        counts=counts if counts is not None else {t.name: t.message_count for t in info.topics},
        wall_duration=(recv[-1] - recv[0]) / 1e9 if len(recv) > 1 else None,
    )
    mission = Mission(
        target=target,
        obstacles=obstacles,
        duration=curve.duration,
        L_p=float(traj_msg.l_p),
        L_v=float(traj_msg.l_v),
        domain=domain,
        margin=margin,
        name=name,
    )
    tracking = log.controller_tt >= 0.0
    start = float(log.controller_t[tracking][0] - log.controller_tt[tracking][0]) if tracking.any() else float("nan")
    return RecordedFlight(log, mission, curve, tube_lo, tube_hi, start)


def draw(flight: RecordedFlight, out: str | Path, *, t_show: float | None = None) -> list[Path]:
    """Write the report's figures into ``out``; returns their paths."""
    from quadsafe_ros.plots.flight_report import save_flight_report

    return save_flight_report(
        out, flight.log, flight.mission, flight.trajectory, flight.tube_lower, flight.tube_upper, t_show=t_show
    )


def judge_fleet(
    bag: str | Path,
    namespaces: list[str],
    *,
    scenarios: dict[str, Any] | None = None,
    clearance: float = 0.0,
    out: str | Path | None = None,
    t_show: float | None = None,
) -> tuple[bool, list[str], list[Path]]:
    """Each vehicle's verdict and every pair's closest approach: (all missions hold, summary lines, figures).

    ``scenarios`` maps a vehicle name to its scenario (default: its markers); ``out`` is where
    the figures go, each named after its vehicle (None: no figures).
    """
    from quadsafe_ros.validation.fleet_verdict import closest_approach, format_approach
    from quadsafe_ros.validation.flight_verdict import format_summary, summarize

    ok = True
    lines: list[str] = []
    paths: list[Path] = []
    flights: dict[str, RecordedFlight] = {}
    from quadsafe_ros.transport.bags import bag_info

    all_counts = {t.name: t.message_count for t in bag_info(bag).topics}
    vehicle_ns = tuple(f"{ns}/" for ns in namespaces)
    for ns in namespaces:
        name = ns.strip("/")
        # this vehicle's topics and the shared ones (/clock, /tf), not the other vehicles'
        counts = {t: n for t, n in all_counts.items() if t.startswith(f"{ns}/") or not t.startswith(vehicle_ns)}
        flight = load_flight(bag, namespace=ns, scenario=(scenarios or {}).get(name), counts=counts)
        summary = summarize(flight.log, flight.mission)
        ok = ok and summary.ok
        flights[name] = flight
        lines.append(f"vehicle {name}:")
        lines.append(format_summary(summary))
        if out is not None:
            from quadsafe_ros.plots.flight_report import save_flight_report

            paths += save_flight_report(
                out,
                flight.log,
                flight.mission,
                flight.trajectory,
                flight.tube_lower,
                flight.tube_upper,
                t_show=t_show,
                prefix=f"{name}_",
            )
    names = list(flights)
    if out is not None and len(names) > 1:
        from quadsafe_ros.plots.fleet_report import FleetMemberView, save_fleet_figure

        views = [FleetMemberView(n, f.log, f.mission, f.tube_lower, f.tube_upper) for n, f in flights.items()]
        paths.append(save_fleet_figure(out, views, f"fleet: {', '.join(names)} (clearance {clearance:g} m)"))
    if len(names) > 1:
        lines.append("between vehicles (the recorded tubes; the ground truth):")
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                tube_line, apart = tube_separation(flights[a], flights[b], a, b, clearance)
                ok = ok and apart
                lines.append(tube_line)
                fa, fb = flights[a].log, flights[b].log
                lines.append(
                    format_approach(closest_approach(a, fa.odom_t, fa.position, b, fb.odom_t, fb.position, clearance))
                )
    return ok, lines, paths


def tube_separation(fa: RecordedFlight, fb: RecordedFlight, a: str, b: str, clearance: float) -> tuple[str, bool]:
    """Whether two recorded tubes (safe_tube) are apart by m_a + m_b + clearance (planning.fleet_verifier's test)."""
    from quadsafe_ros.planning.fleet_verifier import pair_gaps
    from quadsafe_ros.planning.verifier import POSITION_TOL

    ma, mb = fa.mission.margin, fb.mission.margin
    if ma is None or mb is None or not len(fa.tube_lower) or not len(fb.tube_lower):
        return f"  {a}-{b:<14} tubes: not recorded (no safe_tube in the bag): separation not checked", False
    gap = float(pair_gaps(fa.tube_lower, fa.tube_upper, fb.tube_lower, fb.tube_upper).min())
    need = ma + mb + clearance
    apart = gap >= need - POSITION_TOL
    verdict = "disjoint" if apart else "NOT SEPARATED"
    return (
        f"  {a}-{b:<14} tubes {gap:.3f} m apart (closest boxes), needed m_{a} + m_{b} + clearance = "
        f"{ma:.3f} + {mb:.3f} + {clearance:g} = {need:.3f} m: {verdict}",
        apart,
    )


def _run_fleet(args: argparse.Namespace, namespaces: list[str]) -> int:
    from quadsafe_ros.files.outputs import RunOutputs
    from quadsafe_ros.files.roster import load_roster

    roster = load_roster(args.roster) if args.roster else None
    scenarios = {v.name: v.scenario for v in roster.vehicles} if roster else None
    with RunOutputs() as outputs:
        staged = outputs.folder(args.out, "--out", figures=True)
        ok, lines, paths = judge_fleet(
            args.bag,
            namespaces,
            scenarios=scenarios,
            clearance=roster.clearance if roster else 0.0,
            out=staged,
            t_show=args.t_show,
        )
        outputs.commit()
    for path in paths:
        print(f"wrote {Path(args.out) / path.name}")
    print("\n".join(lines))
    return 0 if ok else 1


def run(args: argparse.Namespace) -> int:
    from quadsafe_ros.files.outputs import RunOutputs
    from quadsafe_ros.files.scenario import load_scenario
    from quadsafe_ros.validation.flight_verdict import format_summary, summarize

    if args.namespace is None and args.scenario is None:
        found = vehicle_namespaces(args.bag)
        if len(found) > 1 or args.roster:
            return _run_fleet(args, found)
    elif args.roster:
        from quadsafe_ros.errors import ParameterError

        raise ParameterError("--roster", "judges every vehicle of the bag: give it without --namespace and --scenario")
    with RunOutputs() as outputs:
        staged = outputs.folder(args.out, "--out", figures=True)  # checked before the bag is read
        scenario = load_scenario(args.scenario) if args.scenario else None
        flight = load_flight(args.bag, namespace=args.namespace, scenario=scenario)
        summary = summarize(flight.log, flight.mission)
        paths = draw(flight, staged, t_show=args.t_show)
        outputs.commit()  # the figures of a failed mission are the report too: written whatever the verdict
    for path in paths:
        print(f"wrote {Path(args.out) / path.name}")
    print(format_summary(summary))
    return 0 if summary.ok else 1
