"""Why no safe tube was found, and what to relax (margin, domain, obstacles near the start or target).

When every candidate RRT of :func:`~quadsafe_ros.planning.tube_search.plan_trajectory` uses up
``planner.max_vertices`` without reaching the shrunk target (3.4), :func:`diagnose_no_tube` runs a
few bounded checks and returns a :class:`NoSafeTube` whose message names the causes found:

- the start's safe box R(p_0) (Algorithm 1) is degenerate: an obstacle inflated by the margin
  (3.2) touches the start, or the start sits on the shrunk domain's face (3.1);
- the shrunk target X~_t (3.4) is mostly covered by inflated obstacles (sampled on a grid);
- an inflated obstacle spans the whole shrunk domain across two axes with the start and the
  target on either side: a wall (its gap to the domain's faces is below the margin);
- a second tree with half the margin reaches the target (the margin is what closes the way:
  gains with a smaller L_p, ``quadsafe tune``, or a larger domain or target);
- a second tree with four times the vertices reaches it (raise ``planner.max_vertices``).

Every check is bounded (at most DIAGNOSIS_VERTICES vertices, DIAGNOSIS_WALL_S seconds per
tree), so a hostile scenario gets an answer, never a hang.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from quadsafe_ros.files.scenario import Scenario
from quadsafe_ros.parameters import MAX_VERTICES_LIMIT
from quadsafe_ros.planning.safe_tube import NoPathFound, grow_tree, safe_radius

__all__ = ["DIAGNOSIS_VERTICES", "DIAGNOSIS_WALL_S", "NoSafeTube", "diagnose_no_tube"]

DIAGNOSIS_VERTICES = 20_000
"""Most vertices of a diagnostic tree."""
DIAGNOSIS_WALL_S = 2.0
"""Longest a diagnostic tree may grow (wall seconds)."""


class NoSafeTube(NoPathFound):
    """No candidate RRT reached the shrunk target; ``hints`` say what to relax, most likely first."""

    def __init__(self, base: NoPathFound, hints: list[str], tried: int) -> None:
        super().__init__(
            base.closest_distance, base.closest_vertex, base.vertices_explored, base.margin, base.source, base.reason
        )
        self.hints = list(hints)
        self.tried = int(tried)
        v = ", ".join(f"{x:.4g}" for x in self.closest_vertex)
        what = "; ".join(self.hints) if self.hints else "check that the target is reachable from the start"
        self.args = (
            f"{base.source}: no safe tube: {tried} RRT{'s' if tried != 1 else ''} of up to "
            f"{base.vertices_explored} vertices found no path to the target shrunk by the margin "
            f"{base.margin:.6g} m{base.reason}; closest approach {base.closest_distance:.4g} m at [{v}]. "
            f"What to relax: {what}.",
        )

    def __str__(self) -> str:
        return str(self.args[0])

    def __reduce__(self):  # type: ignore[no-untyped-def]
        base = NoPathFound(
            self.closest_distance, self.closest_vertex, self.vertices_explored, self.margin, self.source, self.reason
        )
        return (type(self), (base, self.hints, self.tried))


def _reaches(scenario: Scenario, margin: float, max_vertices: int) -> bool:
    cfg = replace(scenario.planner, max_vertices=min(max_vertices, DIAGNOSIS_VERTICES, MAX_VERTICES_LIMIT))
    try:
        grow_tree(scenario, margin, cfg, deadline=time.perf_counter() + DIAGNOSIS_WALL_S)
    except NoPathFound:
        return False
    except Exception:  # a margin the scenario refuses, etc.: no evidence either way
        return False
    return True


def diagnose_no_tube(
    scenario: Scenario, margin: float, failures: list[NoPathFound], budget: float | None = None
) -> NoSafeTube:
    """A :class:`NoSafeTube` for ``failures`` (one per candidate tree) with the hints of the module docstring."""
    base = min(failures, key=lambda f: f.closest_distance)
    hints: list[str] = []
    m = float(margin)
    if budget is not None:
        hints.append(f"planner.time_budget_s ({budget:g} s) ran out before a tree reached the target: raise it")
        return NoSafeTube(base, hints, len(failures))
    dom = scenario.domain.shrink(m)
    tgt = scenario.target.shrink(m)
    olo, ohi = scenario.obstacle_bounds()
    olo, ohi = olo - m, ohi + m
    if dom is not None:
        p0 = scenario.start_arr
        r0 = safe_radius(p0, dom.lo, dom.hi, olo, ohi, scenario.planner.alpha)
        if float(np.min(r0)) <= 1e-9:
            axis = "xyz"[int(np.argmin(r0))]
            near = [
                f"obstacles[{i}]"
                for i in range(olo.shape[0])
                if np.all(p0 >= olo[i] - 1e-9) and np.all(p0 <= ohi[i] + 1e-9)
            ]
            who = ", ".join(near) if near else "the shrunk domain's face"
            hints.append(
                f"the start {p0.tolist()} has no room along {axis}: it touches {who} once inflated by the margin; "
                "move the start or that obstacle, or lower the margin"
            )
    if tgt is not None and olo.shape[0]:
        axes = [np.linspace(lo, hi, 9) for lo, hi in zip(tgt.lo, tgt.hi, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        inside = (grid[:, None, :] > olo[None]) & (grid[:, None, :] < ohi[None])
        blocked = np.all(inside, axis=2)
        covered = float(np.mean(np.any(blocked, axis=1)))
        if covered >= 0.5:
            who = sorted({int(k) for k in np.nonzero(np.any(blocked, axis=0))[0]})
            names = ", ".join(f"obstacles[{k}]" for k in who[:5])
            hints.append(
                f"{covered:.0%} of the target shrunk by the margin lies inside {names} inflated by it: "
                "enlarge the target, move those obstacles, or lower the margin"
            )
    if dom is not None and tgt is not None and olo.shape[0]:
        p0, tc = scenario.start_arr, 0.5 * (tgt.lo + tgt.hi)
        for i in range(olo.shape[0]):
            spans = (olo[i] <= dom.lo) & (ohi[i] >= dom.hi)
            for k in range(3):
                others = [a for a in range(3) if a != k]
                between = (p0[k] <= olo[i, k] and tc[k] >= ohi[i, k]) or (tc[k] <= olo[i, k] and p0[k] >= ohi[i, k])
                if bool(np.all(spans[others])) and between:
                    hints.append(
                        f"obstacles[{i}] inflated by the margin spans the whole domain across "
                        f"{'xyz'[others[0]]} and {'xyz'[others[1]]}, a wall between the start and the target: "
                        "leave a gap wider than twice the margin, enlarge the domain, or lower the margin"
                    )
    if m > 0 and _reaches(scenario, 0.5 * m, scenario.planner.max_vertices):
        hints.append(
            f"with half the margin ({0.5 * m:.4g} m) a tree reaches the target: the margin closes the way "
            "(gains with a smaller L_p from `quadsafe tune`, a larger domain, or obstacles further apart)"
        )
    if _reaches(scenario, m, 4 * scenario.planner.max_vertices):
        hints.append(
            f"with 4 x planner.max_vertices ({4 * scenario.planner.max_vertices}) a tree reaches the target: "
            "raise planner.max_vertices"
        )
    return NoSafeTube(base, hints, len(failures))
