"""Independent check of a fleet's separation: the tubes of any two vehicles, apart by their summed margins.

:func:`verify_fleet` takes the plans alone (their tube boxes p_i +- r_i (3.7) and margins
p_safe) and re-checks, with nothing of the planner, for every pair of vehicles i < j and every
box B of i and B' of j::

    max over the axes of  max(lo(B) - hi(B'), lo(B') - hi(B))  >=  m_i + m_j + c - tol

i.e. B + m_i B_inf and B' + (m_j + c) B_inf share no interior point (touching faces are
allowed, the convention of (3.2) for obstacles; a flat tube box counts as the box it is, not as
its empty interior): vehicle i stays in its boxes + m_i B, vehicle j in its boxes + m_j B, so
the vehicles (centres of mass) stay ``c`` apart in the infinity norm.
``tol`` (:data:`POSITION_TOL`, as the single-vehicle verifier) is for rounding only.

The separation is static (time-independent): the tubes are kept apart as sets, whenever each
vehicle is where (see :mod:`~quadsafe_ros.planning.fleet`). Each plan's own claims are the
single-vehicle verifier's (:func:`~quadsafe_ros.planning.verifier.verify_plan`); this module
checks only what is between vehicles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.plan_file import Plan
from quadsafe_ros.planning.verifier import POSITION_TOL, Claim
from quadsafe_ros.values import Array, finite_number

__all__ = ["FleetReport", "pair_gaps", "verify_fleet"]


@dataclass
class FleetReport:
    """One claim per pair of vehicles (``separation cf1-cf2``), each with the smallest gap and the one needed."""

    claims: list[Claim] = field(default_factory=list)
    gaps: dict[tuple[str, str], float] = field(default_factory=dict)
    needed: dict[tuple[str, str], float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.claims)

    @property
    def failed(self) -> list[Claim]:
        return [c for c in self.claims if not c.ok]

    def __str__(self) -> str:
        if not self.claims:
            return "fleet separation: one vehicle, nothing to check"
        bad = self.failed
        head = f"fleet separation: {len(self.claims) - len(bad)}/{len(self.claims)} pairs apart"
        return head + ("" if not bad else ": " + "; ".join(f"{c.name}: {c.detail}" for c in bad))


def pair_gaps(lo_a: Array, hi_a: Array, lo_b: Array, hi_b: Array) -> Array:
    """(Na, Nb) separations of boxes: for each pair the largest axis gap max(lo_a - hi_b, lo_b - hi_a)
    (negative when the interiors overlap by that much on every axis)."""
    la, ha = np.asarray(lo_a, float)[:, None, :], np.asarray(hi_a, float)[:, None, :]
    lb, hb = np.asarray(lo_b, float)[None, :, :], np.asarray(hi_b, float)[None, :, :]
    return np.asarray(np.max(np.maximum(la - hb, lb - ha), axis=-1))


def verify_fleet(plans: Sequence[tuple[str, Plan]], clearance: float = 0.0) -> FleetReport:
    """Check that every two vehicles' tubes are apart by m_i + m_j + ``clearance`` (module docstring)."""
    c = finite_number("clearance", clearance, nonneg=True)
    names = [n for n, _ in plans]
    if len(set(names)) != len(names):
        raise ParameterError("plans", f"vehicle names must be unique, got {names}")
    rep = FleetReport()
    for i, (ni, pi) in enumerate(plans):
        lo_i, hi_i = pi.tube_bounds()
        for nj, pj in plans[i + 1 :]:
            lo_j, hi_j = pj.tube_bounds()
            need = float(pi.margin) + float(pj.margin) + c
            gaps = pair_gaps(lo_i, hi_i, lo_j, hi_j)
            k = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
            worst = float(gaps[k])
            ok = bool(np.isfinite(worst) and worst >= need - POSITION_TOL)
            detail = (
                f"closest boxes {ni}[{int(k[0])}] and {nj}[{int(k[1])}] are {worst:.4f} m apart, "
                f"needed m_{ni} + m_{nj} + clearance = {pi.margin:.4f} + {pj.margin:.4f} + {c:g} = {need:.4f} m"
            )
            rep.claims.append(Claim(f"separation {ni}-{nj}", ok, detail))
            rep.gaps[(ni, nj)] = worst
            rep.needed[(ni, nj)] = need
    return rep
