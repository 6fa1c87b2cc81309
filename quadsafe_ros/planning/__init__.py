"""Reach-avoid planning of thesis chapter 3: a safe tube, a trajectory through it, a check.

The modified RRT builds a tube of boxes from the start to the target that keeps the
certified margin p_safe = L_p from every obstacle (3.1)-(3.7, Algorithm 1); an LP over
the control points of a piecewise Bezier curve finds a C^4 desired trajectory inside
the tube that meets the derivative bounds (thesis 3.2, Algorithm 2), with a search for a
shorter total time; the verifier re-derives every claim from the plan file alone. The
trajectory modules (bezier_lp, time_search, pipeline) need cvxpy, which takes seconds to
import: their names are imported on first use, so that the nodes that only check a plan
(verifier, safe_tube) never pay for it.

safe_tube: the safe tube of boxes (thesis 3.1.2, Algorithm 1)
    safe_tube               the modified RRT and a shortest path through its boxes (3.1)-(3.7)
    SafeTube                waypoints p_i and radii r_i meeting (3.7)
    NoPathFound             the RRT found no vertex in the shrunk target (3.4)
    grow_tree, tree_tube, RRTTree   Algorithm 1's tree (optionally grown on), and a path over it
    closest_point           ClosestPoint(x, [[a, b]]) (3.8)
    safe_radius             the safe box R(y) sampled by Algorithm 1
    tube_invariants         every claim of (3.7) a tube violates, exactly
tube_diagnosis: why no tube was found (no cvxpy)
    NoSafeTube, diagnose_no_tube   "no safe tube" with what to relax (margin, domain, obstacles near start/target)
verifier: the independent certificate check of a plan
    verify_plan             (3.7), the constraints of thesis 3.2 and Corollary 3, re-derived
    verify_curve            the same claims for a curve without its tube (a received trajectory)
    RECEIVED_EPS            eps of Corollary 3 for a received curve
    VerificationReport, Claim   its verdict, one claim at a time
fleet: several vehicles (a roster), tubes kept apart by their summed margins (no cvxpy until it plans)
    plan_fleet              each vehicle planned around the earlier tubes and the later starts/targets
    FleetPlan, FleetMember, FleetPlanningError, reserved_obstacles
fleet_verifier: the independent check of a fleet's (static) separation
    verify_fleet, FleetReport, pair_gaps
motion_limits: the derivative bounds of the LP (no cvxpy)
    DerivativeBounds, derivative_bounds   v_max - L_v, (4.34), Corollary 3's m p_dd_3 >= L_f - m g + eps,
                            and the optional limits.jerk_max / limits.snap_max
    WELL_DEFINED_EPS        eps of Corollary 3
    stop_and_go_times       rest-to-rest time of each segment per axis (the tubes' cheap ranking)
    TrajectoryInfeasibleError   no trajectory meets the constraints of thesis 3.2
bezier_lp: the LP of Algorithm 2 (imported on first use)
    BezierLP                the LP for one tube (built once, cvxpy DPP), and the minimum-time SOCP
    MinimumTime             the exact minimum total time of one allocation
time_search: the total time (imported on first use)
    synthesize_trajectory   Algorithm 2's growth of T, then the shorter-time search
    exact_time_scale        a tube's LP and the exact minimum T of the thesis's allocation
    TrajectoryResult        the curve, the growth rule's curve and the times found
    allocation_weights      q_i of Algorithm 2, step 1
    segment_usage           how much of the derivative bounds each segment uses (re-allocation)
    TubeLike                what the synthesis reads from a tube: waypoints and radii (3.7)
axis_problems: the compiled cvxpy problems of one tube shape, cached per process (imported on first use)
    axis_problems, clear_shape_cache, AxisProblems   (a tube of fewer segments padded onto a larger shape)
    equality_projector, EqualityProjector             the equality rows of a tube, to polish an answer
tube_search: candidate tubes ranked by their exact minimum time (imported on first use)
    plan_trajectory         several RRTs, ordered by stop-and-go time, ranked by the SOCP's minimum time,
                            the time search on the best
    PlanSearch, candidate_seed
pipeline: scenario -> bounds -> tube -> trajectory -> plan (imported on first use)
    plan_mission            the whole pipeline, tuning the gains (4.63) when none are given
    bounds_for              the certified bounds (Corollary 3) and GAINS.json for a scenario
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from quadsafe_ros.lazy import lazy_exports
from quadsafe_ros.planning.fleet import FleetMember, FleetPlan, FleetPlanningError, plan_fleet, reserved_obstacles
from quadsafe_ros.planning.fleet_verifier import FleetReport, pair_gaps, verify_fleet
from quadsafe_ros.planning.motion_limits import (
    WELL_DEFINED_EPS,
    DerivativeBounds,
    TrajectoryInfeasibleError,
    derivative_bounds,
    stop_and_go_times,
)
from quadsafe_ros.planning.safe_tube import (
    NoPathFound,
    RRTTree,
    SafeTube,
    closest_point,
    grow_tree,
    safe_radius,
    safe_tube,
    tree_tube,
    tube_invariants,
)
from quadsafe_ros.planning.tube_diagnosis import NoSafeTube, diagnose_no_tube
from quadsafe_ros.planning.verifier import RECEIVED_EPS, Claim, VerificationReport, verify_curve, verify_plan

if TYPE_CHECKING:
    from quadsafe_ros.planning.axis_problems import (
        AxisProblems,
        EqualityProjector,
        axis_problems,
        clear_shape_cache,
        equality_projector,
    )
    from quadsafe_ros.planning.bezier_lp import BezierLP, MinimumTime
    from quadsafe_ros.planning.pipeline import bounds_for, plan_mission
    from quadsafe_ros.planning.time_search import (
        TrajectoryResult,
        TubeLike,
        allocation_weights,
        exact_time_scale,
        segment_usage,
        synthesize_trajectory,
    )
    from quadsafe_ros.planning.tube_search import PlanSearch, candidate_seed, plan_trajectory

# Names re-exported on first access (PEP 562): these modules import cvxpy.
_LAZY = {
    **dict.fromkeys(("BezierLP", "MinimumTime"), "quadsafe_ros.planning.bezier_lp"),
    **dict.fromkeys(
        (
            "TrajectoryResult",
            "TubeLike",
            "allocation_weights",
            "exact_time_scale",
            "segment_usage",
            "synthesize_trajectory",
        ),
        "quadsafe_ros.planning.time_search",
    ),
    **dict.fromkeys(
        ("AxisProblems", "EqualityProjector", "axis_problems", "clear_shape_cache", "equality_projector"),
        "quadsafe_ros.planning.axis_problems",
    ),
    **dict.fromkeys(("PlanSearch", "candidate_seed", "plan_trajectory"), "quadsafe_ros.planning.tube_search"),
    **dict.fromkeys(("bounds_for", "plan_mission"), "quadsafe_ros.planning.pipeline"),
}

__all__ = [
    # safe_tube
    "safe_tube",
    "SafeTube",
    "NoPathFound",
    "closest_point",
    "safe_radius",
    "tube_invariants",
    "grow_tree",
    "tree_tube",
    "RRTTree",
    # tube_diagnosis
    "NoSafeTube",
    "diagnose_no_tube",
    # verifier
    "verify_plan",
    "verify_curve",
    "RECEIVED_EPS",
    "VerificationReport",
    "Claim",
    # fleet
    "plan_fleet",
    "FleetPlan",
    "FleetMember",
    "FleetPlanningError",
    "reserved_obstacles",
    # fleet_verifier
    "verify_fleet",
    "FleetReport",
    "pair_gaps",
    # motion_limits
    "DerivativeBounds",
    "derivative_bounds",
    "WELL_DEFINED_EPS",
    "TrajectoryInfeasibleError",
    "stop_and_go_times",
    # bezier_lp (lazy)
    "BezierLP",
    "MinimumTime",
    # time_search (lazy)
    "synthesize_trajectory",
    "TrajectoryResult",
    "allocation_weights",
    "segment_usage",
    "TubeLike",
    "exact_time_scale",
    # axis_problems (lazy)
    "AxisProblems",
    "EqualityProjector",
    "axis_problems",
    "clear_shape_cache",
    "equality_projector",
    # tube_search (lazy)
    "plan_trajectory",
    "PlanSearch",
    "candidate_seed",
    # pipeline (lazy)
    "plan_mission",
    "bounds_for",
]


__getattr__, __dir__ = lazy_exports(__name__, globals(), _LAZY, __all__)
