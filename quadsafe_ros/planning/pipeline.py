"""The planning pipeline: scenario -> certified bounds -> safe tube -> trajectory -> :class:`Plan`.

1. Bounds: the gains' uniform bounds L_p, L_v, L_f (Corollary 3), tuned first with
   :func:`~quadsafe_ros.bounds.autotune.autotune` (4.63) when no gains are given.
2. Margin p_safe = L_p (3.1)-(3.4), checked against the scenario (:func:`check_margin`).
3. Safe tubes by the modified RRT (Algorithm 1): ``planner.tubes`` candidates ranked by the
   exact minimum time of a curve through them
   (:func:`~quadsafe_ros.planning.tube_search.plan_trajectory`).
4. Piecewise Bezier trajectory by Algorithm 2 and the shorter-time search on the best
   (:func:`~quadsafe_ros.planning.time_search.synthesize_trajectory`), with the
   derivative bounds v_max - L_v, (4.34), Corollary 3's well-definedness and the optional
   jerk/snap limits.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsafe_ros.bounds.uniform_bounds import UniformBounds
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.gains_file import GainsFile, gains_document
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.files.scenario import Scenario, ScenarioError, check_margin, portable_source

if TYPE_CHECKING:
    from quadsafe_ros.bounds.autotune import TuneResult

__all__ = ["bounds_for", "plan_mission"]


def bounds_for(
    scenario: Scenario, tune_result_or_gains: TuneResult | GainsFile | UniformBounds | None = None
) -> tuple[UniformBounds, dict[str, Any], float]:
    """(UniformBounds, GAINS.json document, tuning seconds) for the scenario.

    ``tune_result_or_gains`` may be None (tune now, 4.63), a
    :class:`~quadsafe_ros.bounds.autotune.TuneResult`, a :class:`~quadsafe_ros.files.gains_file.GainsFile`
    or a :class:`~quadsafe_ros.bounds.uniform_bounds.UniformBounds`. The bounds must have been
    computed for the scenario's vehicle, a_max and initial-set parameters; otherwise
    they certify another problem and a :class:`QuadsafeError` names the mismatch.
    """
    # scipy.optimize (about 0.7 s to import) only when tuning is asked for
    from quadsafe_ros.bounds.autotune import TuneResult, autotune

    t0 = time.perf_counter()
    src = tune_result_or_gains
    if src is None:
        src = autotune(scenario.vehicle, scenario.limits, scenario.initial_set, scenario.tuning)
    tune_s = time.perf_counter() - t0 if tune_result_or_gains is None else 0.0
    if isinstance(src, (TuneResult, GainsFile)):
        b = src.bounds
        doc = gains_document(
            b,
            method=src.method,
            seed=src.seed,
            wall_time_s=src.wall_time_s,
            evaluations=src.evaluations,
            weights=src.weights,
        )
    elif isinstance(src, UniformBounds):
        b = src
        doc = gains_document(b, method="given", seed=None, wall_time_s=None)
    else:
        raise ParameterError(
            "gains", f"must be a TuneResult, GainsFile or UniformBounds (or None to tune), got {type(src).__name__}"
        )
    v = scenario.vehicle
    if not (np.isclose(b.vehicle.mass, v.mass, rtol=1e-9, atol=0) and np.allclose(b.vehicle.J, v.J, rtol=1e-9, atol=0)):
        raise QuadsafeError(
            f"gains: tuned for a vehicle of mass {b.vehicle.mass} kg and inertia {b.vehicle.J.tolist()}, "
            f"but the scenario's vehicle has {v.mass} kg and {v.J.tolist()}"
        )
    if not np.allclose(b.a_max, scenario.limits.a_max, rtol=1e-12, atol=0):
        raise QuadsafeError(
            f"gains: tuned for a_max {list(b.a_max)}, the scenario has limits.a_max {list(scenario.limits.a_max)}"
        )
    c, sc = b.initial_set, scenario.initial_set
    if not np.allclose((c.psi_bar, c.alpha_psi, c.V1_bar), (sc.psi_bar, sc.alpha_psi, sc.V1_bar), rtol=1e-12, atol=0):
        raise QuadsafeError(
            f"gains: tuned for the initial set (psi_bar, alpha_psi, V1_bar) = ({c.psi_bar}, {c.alpha_psi}, {c.V1_bar}), "
            f"the scenario has ({sc.psi_bar}, {sc.alpha_psi}, {sc.V1_bar})"
        )
    return b, doc, tune_s


def plan_mission(
    scenario: Scenario,
    tune_result_or_gains: TuneResult | GainsFile | UniformBounds | None = None,
    *,
    time_search: bool = True,
    margin: float | None = None,
    **synthesis_options: Any,
) -> Plan:
    """Plan the reach-avoid mission of ``scenario``: tune (if needed), tube, trajectory.

    ``margin`` defaults to the certified L_p (the thesis's p_safe); a larger one is
    allowed (a smaller one would void the certificate and is refused).
    ``synthesis_options`` go to :func:`~quadsafe_ros.planning.time_search.synthesize_trajectory`.
    Raises :class:`~quadsafe_ros.planning.tube_diagnosis.NoSafeTube` (a
    :class:`~quadsafe_ros.planning.safe_tube.NoPathFound` saying what to relax),
    :class:`~quadsafe_ros.planning.bezier_lp.TrajectoryInfeasibleError` or
    :class:`~quadsafe_ros.files.scenario.ScenarioError` naming the cause.
    """
    from quadsafe_ros.planning.bezier_lp import WELL_DEFINED_EPS, TrajectoryInfeasibleError, derivative_bounds
    from quadsafe_ros.planning.tube_search import plan_trajectory

    bounds, gains_doc, tune_s = bounds_for(scenario, tune_result_or_gains)
    p_safe = bounds.L_p if margin is None else float(margin)
    if not p_safe >= bounds.L_p:
        raise QuadsafeError(f"margin: {p_safe} m is below the certified L_p = {bounds.L_p} m (3.1)-(3.4)")
    check_margin(scenario, p_safe)
    eps = float(synthesis_options.pop("eps", WELL_DEFINED_EPS))
    try:
        dbounds = derivative_bounds(
            scenario.limits, bounds.L_v, bounds.L_f, scenario.vehicle.mass, scenario.vehicle.gravity, eps
        )
    except ParameterError as exc:  # the scenario's limits against the bounds: name the file
        raise ScenarioError(scenario.source, exc.field, exc.problem) from None
    except TrajectoryInfeasibleError as exc:
        raise TrajectoryInfeasibleError(f"{scenario.source}: {exc}") from None

    cpu0 = time.process_time()
    found = plan_trajectory(scenario, p_safe, dbounds, time_search=time_search, **synthesis_options)
    plan_cpu = time.process_time() - cpu0
    tube, res = found.tube, found.result
    tube_s, traj_s = found.tube_s, found.rank_s + found.trajectory_s

    traj = res.trajectory
    return Plan(
        scenario_source=portable_source(scenario.source),
        scenario=scenario.to_dict(),
        margin=p_safe,
        tube_centers=np.asarray(tube.waypoints, dtype=float),
        tube_radii=np.asarray(tube.radii, dtype=float),
        control_points=np.asarray(traj.control_points),
        durations=np.asarray(traj.durations),
        gains=gains_doc,
        psi=traj.psi,
        final_rest_order=res.final_rest_order,
        well_defined_eps=eps,
        T_growth=res.T_growth,
        T_scale=res.T_scale,
        T_search=res.T_search,
        growth_steps=res.growth_steps,
        allocation=res.allocation,
        search_log=list(res.search_log),
        derivative_bounds=dbounds.to_dict(),
        timing={
            "tune_s": tune_s,
            "tube_s": tube_s,
            "trajectory_s": traj_s,
            "trajectory_growth_s": res.time_growth_s,
            "trajectory_search_s": res.time_search_s,
            "tube_ranking_s": found.rank_s,
            "planning_cpu_s": plan_cpu,
            "lp_compile_cpu_s": found.compile_cpu_s,
            "lp_solve_cpu_s": found.solve_cpu_s,
        },
        planner={
            "solver": res.solver,
            "lp_solves": found.solves,
            "lp_compiles": found.compiles,
            "vertices_explored": int(tube.vertices_explored),
            "tube_boxes": int(tube.n_boxes),
            "segments": traj.segment_count,
            "control_points_per_segment": traj.degree + 1,
            "candidate_tubes": found.candidates,
            "chosen_tube": found.chosen,
            "rrt_seed": found.candidates[found.chosen]["seed"],
            **({"time_budget": found.budget_note} if found.budget_note else {}),
        },
    )
