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

__all__ = ["PlannerNode", "PlanRefused", "main"]


class PlanRefused(QuadsafeError):  # noqa: N818 - reads as what happened
    """The plan failed the independent verification; it is not published."""

    def __init__(self, report: VerificationReport) -> None:
        self.report = report
        failed = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
        super().__init__(f"plan failed verification ({len(report.failed)} claims): {failed}")


class PlannerNode:
    """Plans (or loads), verifies and publishes the mission."""

    def __init__(self, node: Node) -> None:
        self.node = node
        param = ParameterReader(node)
        self.params = param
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
        self.pub_tube = node.create_publisher(messages.SAFE_TUBE, "safe_tube", qos.LATCHED)
        self.pub_traj = node.create_publisher(messages.TRAJECTORY, "trajectory", qos.LATCHED)
        self.pub_path = node.create_publisher(messages.PATH, "path", qos.LATCHED)
        self.pub_markers = node.create_publisher(messages.MARKER_ARRAY, "markers", qos.LATCHED)
        self.publish()

    def publish(self) -> None:
        node, plan, frame = self.node, self.plan, self.frame_id
        stamp = node.now()
        start = stamp + self.start_delay if self.start_delay > 0 else 0.0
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
        self.pub_path.publish(
            messages.path_msg(node, curve, stamp=stamp, start_time=start, frame_id=frame, per_segment=self.per_segment)
        )
        _, points = curve.sample(self.per_segment)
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
        node.logger.info("published safe_tube, trajectory, path and markers (latched)")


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
