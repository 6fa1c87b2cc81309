"""planner_node: plans the reach-avoid mission and publishes it, latched.

At start-up it loads the ``scenario`` (a file or a shipped name), then either loads a
``plan_file`` (PLAN.json from ``quadsafe plan``) or plans now (planning.plan_mission:
gains from ``gains_file``, or tuned (4.63) when it is empty; obstacles inflated by L_p,
safe tube by the modified RRT, Bezier trajectory by LP). Every plan is re-checked by the
independent verifier (plan_verification.verify_plan) against the scenario; an unverified
plan is never published (the failed claims are logged and the node exits with code 3).

Publishes, once, with QoS LATCHED (reliable, transient-local, depth 1) so RViz, Foxglove,
late joiners and bags all get them:

- ``safe_tube`` (quadsafe_msgs/SafeTube): the boxes p_i +- r_i (3.7) and the margin;
- ``trajectory`` (quadsafe_msgs/BezierTrajectory): the curve (3.11), the gains, gammas and
  bounds it was planned for, and ``start_time`` (0: as soon as the controller's arming gate
  holds; ``start_delay_s`` > 0: not before now + that delay);
- ``path`` (nav_msgs/Path): the trajectory sampled ``path_samples_per_segment`` per segment;
- ``markers`` (visualization_msgs/MarkerArray): tube, obstacles, inflated obstacles,
  target, domain and the trajectory as a line strip.

With ``roster`` (a roster file or shipped name, quadsafe_ros.files.roster) the node plans every
vehicle of the roster once, as a fleet (planning.plan_fleet: each tube kept apart from the
others by the summed margins, a static separation, checked independently by
planning.verify_fleet), and publishes each vehicle's four topics in its namespace:
``/<name>/safe_tube``, ``/<name>/trajectory``, ... (the node itself runs in ``/``; a relative
name ``cf1/trajectory``). ``scenario`` and ``plan_file`` are not used then (each vehicle's
scenario is the roster's ``ROSTER#NAME``); ``gains_file`` is used for every vehicle.
A fleet that cannot be separated is refused with the vehicles and what to relax (exit code 2).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.files.gains_file import load_gains
from quadsafe_ros.files.plan_file import Plan, load_plan
from quadsafe_ros.files.scenario import Scenario, load_scenario
from quadsafe_ros.planning.pipeline import plan_mission
from quadsafe_ros.planning.verifier import VerificationReport, verify_plan
from quadsafe_ros.transport import Node, ParameterReader, messages, qos, run_node

__all__ = ["PlanPublication", "PlannerNode", "PlanRefused", "main"]


class PlanRefused(QuadsafeError):  # noqa: N818 - reads as what happened
    """The plan failed the independent verification; it is not published."""

    def __init__(self, report: VerificationReport) -> None:
        self.report = report
        failed = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
        super().__init__(f"plan failed verification ({len(report.failed)} claims): {failed}")


class PlannerNode:
    """Plans (or loads), verifies and publishes the mission: one vehicle, or (``roster``) a fleet."""

    def __init__(self, node: Node) -> None:
        self.node = node
        param = ParameterReader(node)
        self.params = param
        roster: str = param(
            "roster",
            "",
            "roster file or shipped name: plan its vehicles as a fleet and publish each in /<name> ('' = one)",
        )
        scenario_name: str = param(
            "scenario", "lab", "scenario file or shipped name (the room the plan is verified against)"
        )
        gains_file: str = param("gains_file", "", "GAINS.json to plan with ('' = tune now, 4.63)")
        plan_file: str = param("plan_file", "", "PLAN.json to publish ('' = plan now)")
        self.frame_id: str = param("frame_id", "world", "world frame (ENU) of everything published")
        self.per_segment: int = param(
            "path_samples_per_segment", 20, "nav_msgs/Path samples per Bezier segment", minimum=1
        )
        self.start_delay: float = param(
            "start_delay_s", 0.0, "earliest tracking start after publishing [s] (0: when armed)", minimum=0.0
        )
        self.publications: list[PlanPublication] = []
        if roster:
            self._plan_fleet(roster, gains_file, plan_file)
            return

        log = node.logger
        self.scenario: Scenario = load_scenario(scenario_name)
        t0 = time.perf_counter()
        if plan_file:
            self.plan: Plan = load_plan(plan_file)
            log.info(f"loaded {plan_file}: {self.plan.n_segments} segments, T = {self.plan.duration:.2f} s")
        else:
            gains = load_gains(gains_file, self.scenario.vehicle) if gains_file else None
            log.info(
                f"planning scenario {self.scenario.name} "
                + (f"with the gains of {gains_file}" if gains_file else "(tuning the gains first, 4.63)")
            )
            self.plan = plan_mission(self.scenario, gains)
        report = verify_plan(self.plan, self.scenario)
        if not report.ok:
            for claim in report.failed:
                log.error(f"plan claim failed: {claim}")
            raise PlanRefused(report)
        self.bounds: UniformBounds = self.plan.gains_file(self.scenario.vehicle).bounds
        log.info(
            f"plan verified ({len(report.claims)} claims) in {time.perf_counter() - t0:.2f} s: "
            f"{self.plan.n_boxes} boxes, {self.plan.n_segments} segments, T = {self.plan.duration:.2f} s, "
            f"margin {self.plan.margin:.4f} m, L_p = {self.bounds.L_p:.4f} m"
        )
        self.publications.append(PlanPublication(self, node, self.plan, self.scenario, self.bounds))
        self.publish()

    def _plan_fleet(self, roster_name: str, gains_file: str, plan_file: str) -> None:
        """Every vehicle of the roster, planned once as a fleet (planning.fleet), each published in /<name>."""
        from quadsafe_ros.files.roster import load_roster, resolve_roster
        from quadsafe_ros.planning.fleet import plan_fleet
        from quadsafe_ros.transport.vehicle_view import vehicle_views

        log = self.node.logger
        if plan_file:
            raise QuadsafeError("plan_file: a roster is planned as a fleet here (give no plan_file with a roster)")
        roster = load_roster(resolve_roster(roster_name))
        first = roster.vehicles[0].scenario.vehicle
        gains = load_gains(gains_file, first) if gains_file else None
        log.info(f"planning the fleet of roster {roster.name}: {', '.join(roster.names)} (in roster order)")
        fleet = plan_fleet(roster, gains)
        for claim in fleet.report.claims:
            log.info(f"fleet claim holds: {claim}")
        views = vehicle_views(self.node, fleet.names)
        for view, m in zip(views, fleet.members, strict=True):
            report = verify_plan(m.plan, m.scenario)
            if not report.ok:  # plan_fleet verified it; a node never publishes what it did not check
                raise PlanRefused(report)
            bounds = m.plan.gains_file(m.scenario.vehicle).bounds
            log.info(
                f"{m.name}: plan verified ({len(report.claims)} claims): {m.plan.n_boxes} boxes, "
                f"T = {m.plan.duration:.2f} s, margin {m.plan.margin:.4f} m"
            )
            self.publications.append(PlanPublication(self, view, m.plan, m.scenario, bounds))
        log.info(f"fleet planned and verified in {fleet.planning_s:.2f} s: {fleet.report}")
        self.publish()

    def publish(self) -> None:
        for pub in self.publications:
            pub.publish()
        self.node.logger.info("published safe_tube, trajectory, path and markers (latched)")


class PlanPublication:
    """One vehicle's latched plan topics (in the node's namespace, or the vehicle's for a fleet)."""

    def __init__(self, owner: PlannerNode, node: Node, plan: Plan, scenario: Scenario, bounds: UniformBounds) -> None:
        self.owner, self.node, self.plan, self.scenario, self.bounds = owner, node, plan, scenario, bounds
        self.pub_tube = node.create_publisher(messages.SAFE_TUBE, "safe_tube", qos.LATCHED)
        self.pub_traj = node.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        self.pub_path = node.create_publisher(messages.PATH, "path", qos.LATCHED)
        self.pub_markers = node.create_publisher(messages.MARKER_ARRAY, "markers", qos.LATCHED)

    def publish(self) -> None:
        node, plan, frame = self.node, self.plan, self.owner.frame_id
        stamp = node.now()
        delay = self.owner.start_delay
        start = stamp + delay if delay > 0 else 0.0
        curve = plan.trajectory
        lo, hi = plan.tube_bounds()
        sc = self.scenario
        olo, ohi = sc.obstacle_bounds()
        self.pub_tube.publish(
            messages.safe_tube_msg(node, plan.tube_centers, plan.tube_radii, plan.margin, stamp=stamp, frame_id=frame)
        )
        self.pub_traj.publish(
            messages.trajectory_msg(node, curve, self.bounds, stamp=stamp, start_time=start, frame_id=frame)
        )
        per_segment = self.owner.per_segment
        self.pub_path.publish(
            messages.path_msg(node, curve, stamp=stamp, start_time=start, frame_id=frame, per_segment=per_segment)
        )
        _, points = curve.sample(per_segment)
        self.pub_markers.publish(
            messages.plan_markers_msg(
                node,
                stamp=stamp,
                frame_id=frame,
                tube_lower=lo,
                tube_upper=hi,
                obstacles_lower=olo,
                obstacles_upper=ohi,
                margin=plan.margin,
                target_lower=np.asarray(sc.target.lower),
                target_upper=np.asarray(sc.target.upper),
                trajectory_points=points,
                domain_lower=np.asarray(sc.domain.lower),
                domain_upper=np.asarray(sc.domain.upper),
            )
        )


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run quadsafe_ros planner_node [--ros-args ...]`` / ``quadsafe node planner``."""
    return run_node(
        "planner",
        PlannerNode,
        argv,
        refusals=((PlanRefused, 3, "refusing to publish"), (QuadsafeError, 2, "cannot plan")),
    )


if __name__ == "__main__":
    sys.exit(main())
